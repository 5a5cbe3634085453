"""One camera's frames of the ``field`` scene: layers, depth order, occlusion, shake, light.

Per frame, on a canvas ``margin`` px larger than the image on every side (so a shaken frame
never shows an edge):

1. the static field (:func:`~synthetic_video.scene.background_layers`), its tree band swayed;
2. people and the thrower's limbs farther from the camera than the disc;
3. the disc, averaged over the exposure (:meth:`~synthetic_video.DiscPainter.composite`);
4. people and limbs nearer than the disc -- the disc's ``occluded`` fraction is its
   coverage-weighted area under them (their anti-aliased mask);
5. the frame is the canvas shifted by the camera jitter (bilinear, 1/32 px grid);
6. times the light gain (per band of 8 rows under a rolling shutter);
7. plus sensor noise, then H.264.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from .disc_image import DiscPainter
from .encode import VideoWriter
from .field import FieldScene, Foliage
from .scene import SensorNoise, Sprite, Walkers, background_layers, draw_sprite
from .thrower import Thrower

_GAIN_ROWS = 8  # rows per gain band under a rolling shutter
_FIGURE_LIGHT = 0.75  # people's brightness per unit of floodlight on the grass (night)


def canvas_camera(camera: Any, margin: int) -> Any:
    """``camera`` with its image grown by ``margin`` px on every side (principal point moved)."""
    if margin == 0:
        return camera
    K = camera.K.copy()
    K[0, 2] += margin
    K[1, 2] += margin
    return camera.with_(K=K, image_size=(camera.width + 2 * margin, camera.height + 2 * margin))


def _overlaps(a: tuple[int, int, int, int] | None, b: tuple[int, int, int, int]) -> bool:
    return a is not None and a[0] < b[2] and b[0] < a[2] and a[1] < b[3] and b[1] < a[3]


def render_field_camera(path: Path, plan: Any, diameter: float, *, scene: FieldScene,
                        thrower: Thrower | None, walkers: list[Walkers], shake: np.ndarray,
                        noise: float, seed: int, index: int, rolling_shutter: float, crf: int,
                        preset: str, bitrate: float | None, bar: Any,
                        timings: dict[str, float]) -> np.ndarray:
    """Stream one camera's field-scene frames into ``path``.

    Parameters
    ----------
    plan : render._Plan
        The camera, frame times and the disc's states (capture and blur samples).
    shake : ndarray (nf, 2)
        Image shift of each frame, px (:meth:`FieldScene.shake`).
    walkers : list of Walkers
        Everyone walking (far distractors and people crossing).

    Returns
    -------
    ndarray (nf,)
        Fraction 0-1 of the disc's (exposure-averaged) area hidden by people or the thrower.
    """
    cam = plan.camera
    t0 = time.perf_counter()
    margin = scene.jitter_margin()
    canvas_cam = canvas_camera(cam, margin)
    size = canvas_cam.image_size
    look = scene.look()
    bg, trees, frac = background_layers(canvas_cam, seed=seed, look=look)
    foliage = Foliage(trees, frac, scene, cam.K[0, 0], seed=seed)
    buf = bg.copy()
    w, h = cam.image_size
    frame = np.empty((h, w, 3), dtype=np.uint8)
    lit = np.empty_like(frame)
    scratch = np.empty_like(frame)
    sensor = SensorNoise(noise, cam.image_size, seed=seed * 1000 + index)
    body, rim = scene.disc_colours()
    painter = DiscPainter(canvas_cam, diameter, body_rgb=body, rim_rgb=rim)
    centre = canvas_cam.center
    band_rows = np.arange(0, h, _GAIN_ROWS)
    row_delay = (rolling_shutter * ((np.minimum(band_rows + 0.5 * _GAIN_ROWS, h) - 0.5) / max(h - 1, 1) - 0.5)
                 if rolling_shutter > 0 else np.zeros(1))
    nf = len(plan.frame_times)
    occluded = np.zeros(nf)
    dirty: list[tuple[int, int, int, int]] = []
    t1 = time.perf_counter()
    timings["background"] += t1 - t0
    with VideoWriter(path, cam.image_size, cam.fps, crf=crf, preset=preset, bitrate=bitrate,
                     sited_chroma=True) as writer:
        for k in range(nf):
            tk = float(plan.frame_times[k])
            for x0, y0, x1, y1 in dirty:
                buf[y0:y1, x0:x1] = bg[y0:y1, x0:x1]
            dirty = []
            foliage.apply(buf, bg, tk)
            disc_depth = float(np.linalg.norm(plan.states[k, 0:3] - centre))
            sprites: list[Sprite] = [s for wk in walkers for s in wk.sprites(canvas_cam, tk, size)]
            if thrower is not None:
                sprites += thrower.sprites(canvas_cam, tk, disc_depth, size)
            if look.pools:  # people at night are lit like the grass they stand on
                sprites = [s.lit(float(_FIGURE_LIGHT * look.light(*s.ground))) if s.ground else s
                           for s in sprites]
            sprites.sort(key=lambda s: -s.depth)
            front = [s for s in sprites if s.depth <= disc_depth]
            for s in sprites:
                if s.depth > disc_depth:
                    draw_sprite(buf, s.prims)
            done = painter.composite(buf, plan.samples[k])
            if done is not None:
                box, pix, cover = done
                x0, y0, x1, y1 = box
                buf[y0:y1, x0:x1] = pix
                dirty.append(box)
                hidden = [s for s in front if _overlaps(s.box, box)]
                if hidden and cover.sum() > 0:
                    mask = np.zeros((y1 - y0, x1 - x0), dtype=np.uint8)
                    for s in hidden:
                        draw_sprite(mask, s.prims, offset=(x0, y0), value=255)
                    occluded[k] = float((cover * mask).sum() / (255.0 * cover.sum()))
            for s in front:
                draw_sprite(buf, s.prims)
            dirty += [s.box for s in sprites if s.box is not None]
            # ---- the camera: shake (canvas -> image), light gain, sensor noise
            du, dv = shake[k]
            if margin:
                M = np.array([[1.0, 0.0, margin - du], [0.0, 1.0, margin - dv]])
                cv2.warpAffine(buf, M, (w, h), dst=frame, flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP,
                               borderMode=cv2.BORDER_REPLICATE)
                img = frame
            else:
                img = buf
            gains = scene.gain(tk + row_delay, exposure=cam.exposure, seed=seed, camera=index)
            if len(gains) == 1:
                if gains[0] != 1.0:
                    cv2.convertScaleAbs(img, dst=lit, alpha=float(gains[0]))
                    img = lit
            else:
                for r0, g in zip(band_rows, gains, strict=True):
                    cv2.convertScaleAbs(img[r0:r0 + _GAIN_ROWS], dst=lit[r0:r0 + _GAIN_ROWS], alpha=float(g))
                img = lit
            writer.write(sensor.apply(img, scratch))
            bar.update(1)
    timings["frames"] += time.perf_counter() - t1
    return occluded
