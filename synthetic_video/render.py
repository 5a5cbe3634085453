"""Render camera footage of one simulated flight: :func:`render_throw`.

Outputs (one folder, written to a temporary sibling and renamed into place when complete):

``camN.mp4``
    H.264 (libx264, yuv420p) video per camera; frame ``k`` at container time ``k / fps`` s,
    i.e. flight time ``time_offset + k / fps``.
``rig.json``
    The rig (OpenCV conventions) with each camera's ``video`` field.
``truth.csv``
    One row per camera and frame, columns :data:`TRUTH_COLUMNS`: ``camera, frame, t`` (s of
    flight of the disc's capture: frame centre, plus the rolling-shutter delay of the disc's
    row), the 12 dynamics columns ``x y z vx vy vz phi theta gamma dphi dtheta dgamma`` (lab
    frame, SI, radians) at ``t``, and pixel truth: ``u, v`` the projection of the disc centre
    (distorted pixels, OpenCV convention: pixel centres at integers, u right, v down),
    ``major, minor`` the full axis lengths (px) of the rim's ellipse and ``angle`` (degrees)
    in :func:`cv2.fitEllipse` conventions -- ``((u_e, v_e), (minor, major), angle)`` is the
    RotatedRect fitEllipse returns for the projected rim, so ``angle`` is the direction of the
    minor axis from +u towards +v in [0, 180) (major axis at ``angle - 90``) -- and
    ``visible`` (1 if the centre is in front of the camera and inside the image, else 0);
    then ``held`` (1 while the disc is in the thrower's hand, before release, else 0),
    ``occluded`` (fraction 0-1 of the disc's exposure-averaged projected area hidden by
    people or the thrower), ``jitter_u, jitter_v`` (px, the image shift of that frame from
    camera jitter; ``u, v`` already include it: they are where the disc's centre appears in
    that frame) and ``gain`` (brightness gain of the light and auto-exposure at the disc's
    capture, 1 = nominal). The clean scene has no thrower, occluder, jitter or gain:
    ``0, 0, 0, 0, 1``. In the field scene rows before release (``t < 0``) carry the held
    disc's state (:mod:`synthetic_video.thrower`).
``markers.csv``
    With ``markers``: the surveyed field markers each camera sees and their true pixels
    (:mod:`synthetic_video.markers`; a ``points.csv`` for ``calibrate pose``).
``render.rrd``
    Rerun recording: true 3D path and disc, camera frusta, videos, true 2D centres, plots,
    with a blueprint.

After landing the disc rests flat on the ground at its landing point (it stays in the shot).

Scenes: ``scene="clean"`` (default) is the uniform sunlit field of
:func:`~synthetic_video.render_background`; ``scene="field"`` with ``field=FieldScene(...)``
adds the real world's failure classes (``docs/scenes.md``). With a thrower the clip starts
``field.hold`` s before release and ``rig.json``'s ``time_offset`` says so (frame 0 at
``time_offset - hold``); ``rig.json`` is the nominal rig (no jitter).
"""

from __future__ import annotations

import csv
import math
import os
import sys
import time
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from dynamics import Disc
from dynamics.cliutil import atomic_output_dir
from dynamics.state import STATE_NAMES
from tracking.camera import Camera
from tracking.rig import Rig, save_rig

from .disc_image import DiscPainter, pixel_truth
from .encode import VideoWriter
from .field import FieldScene
from .field_render import render_field_camera
from .markers import DEFAULT_MARKERS, FieldMarker, paint_markers, write_markers_csv
from .scene import SensorNoise, Walkers, render_background
from .thrower import HeldFlight, Thrower
from .timing import FlightSampler, n_frames, subframe_offsets

TRUTH_COLUMNS: tuple[str, ...] = ("camera", "frame", "t", *STATE_NAMES,
                                  "u", "v", "major", "minor", "angle", "visible",
                                  "held", "occluded", "jitter_u", "jitter_v", "gain")
#: Scene names of :func:`render_throw`.
SCENES: tuple[str, ...] = ("clean", "field")

_BLUR_STEP_PX = 0.3  # largest disc displacement between blur samples, px
_MAX_BLUR_SAMPLES = 48


@dataclass(frozen=True)
class RenderResult:
    """What :func:`render_throw` wrote.

    Attributes
    ----------
    out : Path
        The output folder.
    rig : Rig
        The rig with ``video`` fields, ``base_dir = out``.
    videos : dict of str -> Path
        MP4 per camera name.
    truth_csv : Path
    rrd : Path or None
    n_frames : dict of str -> int
        Frames per camera.
    visible_frames : dict of str -> int
        Frames per camera where the disc centre is in the image.
    blur_samples : dict of str -> int
        Sub-frame samples per frame (1 = no blur).
    landing_time : float
        s (``nan`` if the disc did not land within the clip).
    timings : dict of str -> float
        Wall-clock seconds: ``simulate``, ``background`` (scene textures), ``frames`` (the
        per-frame render + encode loops of all cameras), ``rrd``.
    warnings : tuple of str
    hold : float
        s of the clip before release (0 without a thrower).
    """

    out: Path
    rig: Rig
    videos: dict[str, Path]
    truth_csv: Path
    rrd: Path | None
    n_frames: dict[str, int]
    visible_frames: dict[str, int]
    blur_samples: dict[str, int]
    landing_time: float
    timings: dict[str, float] = field(default_factory=dict)
    warnings: tuple[str, ...] = field(default_factory=tuple)
    hold: float = 0.0


@dataclass
class _Plan:
    camera: Camera
    frame_times: np.ndarray  # (nf,) frame centres, s
    capture_times: np.ndarray  # (nf,) disc capture times (rolling shutter), s
    sample_times: np.ndarray  # (nf, n_sub) blur sample times, s
    states: np.ndarray | None = None  # (nf, 12) at capture times
    samples: np.ndarray | None = None  # (nf, n_sub, 12)


def _check_out(out: Path, overwrite: bool) -> None:
    if out.exists() and not out.is_dir():
        raise ValueError(f"output {out} exists and is not a folder")
    if out.is_dir() and any(out.iterdir()) and not overwrite:
        raise ValueError(f"output folder {out} exists and is not empty (use overwrite / --overwrite)")


def _plan(camera: Camera, sampler: Any, coarse_t: np.ndarray, coarse_p: np.ndarray,
          *, duration: float, blur: bool, rolling_shutter: float) -> _Plan:
    nf = n_frames(camera.fps, duration)
    tf = camera.frame_times(nf)
    uvc = camera.project(coarse_p)
    h = camera.height
    tc = tf.copy()
    if rolling_shutter > 0:
        vc = uvc[:, 1]
        ok = np.isfinite(vc)
        if ok.sum() >= 2:
            for _ in range(3):  # fixed point: the disc's row decides when it is captured
                v = np.interp(tc, coarse_t[ok], vc[ok])
                tc = tf + rolling_shutter * (np.clip(v, 0, h - 1) / (h - 1) - 0.5)
    n_sub = 1
    if blur and camera.exposure > 0:
        du = np.gradient(uvc, coarse_t, axis=0)
        speed = np.linalg.norm(du, axis=1)
        inside = camera.in_view(np.where(np.isfinite(uvc), uvc, -1.0), margin=-50)
        vmax = float(np.nanmax(np.where(inside, speed, 0.0))) if inside.any() else 0.0
        n_sub = int(np.clip(math.ceil(vmax * camera.exposure / _BLUR_STEP_PX) + 1, 2, _MAX_BLUR_SAMPLES))
    st = tc[:, None] + subframe_offsets(camera.exposure, n_sub)[None, :]
    return _Plan(camera, tf, tc, st)


def _validate(rig: Any, duration: float, noise: float, distractors: int, rolling_shutter: float,
              crf: int, scene: Any, field_scene: Any, bitrate: Any) -> None:
    if scene not in SCENES:
        raise ValueError(f"scene must be one of {', '.join(SCENES)}, got {scene!r}")
    if field_scene is not None:
        if scene != "field":
            raise ValueError("field= describes the field scene: pass scene='field' with it")
        if not isinstance(field_scene, FieldScene):
            raise ValueError(f"field must be a FieldScene, got {type(field_scene).__name__}")
    if bitrate is not None and not (math.isfinite(float(bitrate)) and float(bitrate) > 0):
        raise ValueError(f"bitrate must be > 0 kbit/s, got {bitrate}")
    if not isinstance(rig, Rig):
        raise ValueError(f"rig must be a tracking.Rig, got {type(rig).__name__}")
    if not (math.isfinite(duration) and duration > 0):
        raise ValueError(f"duration must be > 0 s, got {duration}")
    if not (math.isfinite(noise) and noise >= 0):
        raise ValueError(f"noise must be >= 0 DN, got {noise}")
    if int(distractors) != distractors or distractors < 0:
        raise ValueError(f"distractors must be a whole number >= 0, got {distractors}")
    if not (math.isfinite(rolling_shutter) and rolling_shutter >= 0):
        raise ValueError(f"rolling_shutter must be >= 0 s, got {rolling_shutter}")
    for cam in rig:
        if rolling_shutter > 1.0 / cam.fps:
            raise ValueError(f"rolling_shutter {rolling_shutter} s exceeds camera {cam.name!r}'s "
                             f"frame period 1/fps = {1.0 / cam.fps:g} s")
        if cam.width % 2 or cam.height % 2:
            raise ValueError(f"camera {cam.name!r}: H.264 needs an even image size, got "
                             f"{cam.width}x{cam.height}")
    if not 0 <= int(crf) <= 51:
        raise ValueError(f"crf must be in 0..51, got {crf}")


def render_throw(
    throw_or_trajectory: Any,
    rig: Rig,
    out: str | os.PathLike,
    *,
    duration: float = 3.0,
    coefficients: Any = "seed",
    noise: float = 2.0,
    blur: bool = True,
    seed: int = 0,
    overwrite: bool = False,
    progress: bool = False,
    distractors: int = 0,
    rolling_shutter: float = 0.0,
    crf: int = 18,
    preset: str = "ultrafast",
    disc: Disc | None = None,
    write_rrd: bool = True,
    scene: str = "clean",
    field: FieldScene | None = None,
    bitrate: float | None = None,
    markers: Any = None,
) -> RenderResult:
    """Film a simulated flight with every camera of ``rig``.

    Parameters
    ----------
    throw_or_trajectory : InitialState, array-like of 12, mapping, or Trajectory
        The throw (state at t = 0 s, lab frame, SI; simulated at exactly the camera sample
        times) or a precomputed trajectory (cubic-spline interpolated).
    rig : Rig
        Cameras (their fps, exposure, time_offset decide when frames are taken).
    out : path-like
        Output folder (see the module docstring for its contents).
    duration : float
        Clip length, s: each camera records ``round(duration * fps)`` frames from its
        ``time_offset``.
    coefficients : str or Coefficients
        Aerodynamic coefficients for a throw (literature-set name or object).
    noise : float
        Gaussian sensor noise, DN (standard deviation per RGB channel, 0-255 scale).
    blur : bool
        Average the disc over the exposure (sub-frame samples every <= 0.3 px of motion).
    seed : int
        Seeds the field texture, distractors and noise (deterministic output).
    overwrite : bool
        Replace a non-empty ``out``.
    progress : bool
        tqdm progress bar on stderr.
    distractors : int
        Number of people walking across the far field.
    rolling_shutter : float
        Readout time from the first to the last row, s (0 = global shutter; <= 1/fps).
    crf, preset
        libx264 quality (0-51) and speed preset.
    disc : Disc, optional
        Disc (its ``diameter`` sets the drawn size) and environment for the simulation.
    write_rrd : bool
        Write ``render.rrd``.
    scene : {"clean", "field"}
        ``clean``: the uniform sunlit field. ``field``: the real-world scene ``field`` describes.
    field : FieldScene, optional
        Knobs of the field scene (default ``FieldScene()``); only with ``scene="field"``.
        With its thrower the clip is ``field.hold + duration`` s long, from ``-hold`` s.
    bitrate : float, optional
        Cap on each video's bitrate, kbit/s (a phone's encoder; default: no cap).
    markers : sequence of FieldMarker, or True, optional
        Flat survey targets on the ground, painted into the scene, with ``markers.csv``
        (``True``: :data:`synthetic_video.markers.DEFAULT_MARKERS`).

    Returns
    -------
    RenderResult

    Raises
    ------
    ValueError
        Bad inputs (nothing is written).
    """
    duration, noise, rolling_shutter = float(duration), float(noise), float(rolling_shutter)
    _validate(rig, duration, noise, distractors, rolling_shutter, crf, scene, field, bitrate)
    markers = tuple(DEFAULT_MARKERS if markers is True else markers or ())
    if not all(isinstance(m, FieldMarker) for m in markers):
        raise ValueError("markers must be FieldMarker objects (or True for the default layout)")
    if markers and scene != "clean":
        raise ValueError("markers are painted into the clean scene only: pass scene='clean' with them")
    out = Path(out)
    _check_out(out, overwrite)
    disc_obj = disc if disc is not None else Disc()
    sampler: Any = FlightSampler(throw_or_trajectory, coefficients=coefficients, disc=disc_obj)
    t_start = time.perf_counter()
    field_scene = (field if field is not None else FieldScene()) if scene == "field" else None
    thrower, hold = None, 0.0
    if field_scene is not None and field_scene.thrower:
        thrower = Thrower(sampler.states([0.0])[0], style=field_scene.style,
                          diameter=disc_obj.diameter)
        sampler = HeldFlight(sampler, thrower)
        hold = float(field_scene.hold)
        rig = Rig(tuple(c.with_(time_offset=c.time_offset - hold) for c in rig))
        duration += hold
    # ---- when does each camera look: a coarse pass (2 ms grid) sizes blur and rolling shutter
    t_lo = min(0.0, min(c.time_offset for c in rig) - 0.01)
    t_hi = max(c.time_offset + duration + 0.01 for c in rig)
    coarse_t = np.arange(t_lo, t_hi + 0.002, 0.002)
    coarse_p = sampler.positions(coarse_t)
    plans = [_plan(c, sampler, coarse_t, coarse_p, duration=duration, blur=blur,
                   rolling_shutter=rolling_shutter) for c in rig]
    # ---- one continuous trajectory at every needed time of every camera
    all_t = np.concatenate([np.concatenate([p.capture_times, p.sample_times.ravel()]) for p in plans])
    all_s = sampler.states(all_t)
    i = 0
    for p in plans:
        nf, ns = p.sample_times.shape
        p.states = all_s[i:i + nf]
        p.samples = all_s[i + nf:i + nf + nf * ns].reshape(nf, ns, 12)
        i += nf + nf * ns
    timings = {"simulate": time.perf_counter() - t_start, "background": 0.0, "frames": 0.0, "rrd": 0.0}

    with atomic_output_dir(out, overwrite=overwrite) as tmp:
        result = _write_all(tmp, out, rig, plans, sampler, (coarse_t, coarse_p), disc_obj.diameter,
                            noise=noise,
                            seed=seed, progress=progress, distractors=int(distractors), crf=crf,
                            preset=preset, write_rrd=write_rrd, timings=timings,
                            field_scene=field_scene, thrower=thrower, hold=hold, bitrate=bitrate,
                            rolling_shutter=rolling_shutter, markers=markers)
    for w in result.warnings:
        warnings.warn(w, stacklevel=2)
    return result


def _write_all(tmp: Path, out: Path, rig: Rig, plans: list[_Plan], sampler: Any,
               path: tuple[np.ndarray, np.ndarray], diameter: float, *, noise: float, seed: int,
               progress: bool, distractors: int, crf: int, preset: str, write_rrd: bool,
               timings: dict[str, float], field_scene: FieldScene | None, thrower: Thrower | None,
               hold: float, bitrate: float | None, rolling_shutter: float,
               markers: tuple[FieldMarker, ...] = ()) -> RenderResult:
    cams = tuple(p.camera.with_(video=f"{p.camera.name}.mp4") for p in plans)
    out_rig = Rig(cams, base_dir=out.resolve())
    save_rig(out_rig, tmp / "rig.json")
    if markers:
        write_markers_csv(tmp / "markers.csv", cams, markers)
    truths = [pixel_truth(p.camera, p.states, diameter) for p in plans]
    extras = []  # per camera: held, occluded, jitter (nf, 2), gain
    for ci, (p, tr) in enumerate(zip(plans, truths, strict=True)):
        nf = len(p.frame_times)
        held = (p.capture_times < 0) if thrower is not None else np.zeros(nf, dtype=bool)
        shake, gain = np.zeros((nf, 2)), np.ones(nf)
        if field_scene is not None:
            shake = field_scene.shake(p.frame_times, seed=seed, camera=ci)
            gain = field_scene.gain(p.capture_times, exposure=p.camera.exposure, seed=seed, camera=ci)
            _shift_truth(p.camera, tr, shake)
        extras.append([held, np.zeros(nf), shake, gain])
    visible = {p.camera.name: int(tr["visible"].sum()) for p, tr in zip(plans, truths, strict=True)}
    warn: list[str] = []
    if not any(visible.values()):
        warn.append("the disc never enters any camera's view (truth.csv is still written; "
                    "check the rig's poses and the throw)")
    total = sum(len(p.frame_times) for p in plans)
    walkers = Walkers(distractors, seed=seed) if distractors else None
    with tqdm(total=total, disable=not progress, file=sys.stderr, unit="frame",
              desc="render-throw") as bar:
        for ci, p in enumerate(plans):
            video = tmp / f"{p.camera.name}.mp4"
            if field_scene is None:
                _render_camera(video, p, diameter, noise=noise, seed=seed, index=ci, walkers=walkers,
                               crf=crf, preset=preset, bitrate=bitrate, bar=bar, timings=timings,
                               markers=markers)
            else:
                extras[ci][1] = render_field_camera(
                    video, p, diameter, scene=field_scene, thrower=thrower,
                    walkers=[*([walkers] if walkers else []), *_people(field_scene, seed)],
                    shake=extras[ci][2], noise=noise, seed=seed, index=ci,
                    rolling_shutter=rolling_shutter, crf=crf, preset=preset, bitrate=bitrate,
                    bar=bar, timings=timings)
    with (tmp / "truth.csv").open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(TRUTH_COLUMNS)
        for p, tr, (held, occ, shake, gain) in zip(plans, truths, extras, strict=True):
            for k in range(len(p.capture_times)):
                w.writerow([p.camera.name, k, f"{p.capture_times[k]:.9f}",
                            *(f"{v:.10g}" for v in p.states[k]),
                            *(f"{tr[c][k]:.6f}" for c in ("u", "v", "major", "minor", "angle")),
                            int(tr["visible"][k]), int(held[k]), f"{occ[k]:.4f}",
                            f"{shake[k, 0]:.5f}", f"{shake[k, 1]:.5f}", f"{gain[k]:.6f}"])
    rrd = None
    t0 = time.perf_counter()
    if write_rrd:
        from .rrd import log_render
        log_render(tmp / "render.rrd", out_rig, {c.name: tmp / c.video for c in cams},
                   [(p.camera, p.states, p.capture_times, tr) for p, tr in zip(plans, truths, strict=True)],
                   *path, diameter)
        rrd = out / "render.rrd"
    timings["rrd"] = time.perf_counter() - t0
    return RenderResult(
        out=out, rig=out_rig, videos={c.name: out / c.video for c in cams},
        truth_csv=out / "truth.csv", rrd=rrd,
        n_frames={p.camera.name: len(p.frame_times) for p in plans}, visible_frames=visible,
        blur_samples={p.camera.name: p.sample_times.shape[1] for p in plans},
        landing_time=sampler.landing_time, timings=timings, warnings=tuple(warn), hold=hold)


def _shift_truth(camera: Camera, truth: dict[str, np.ndarray], shake: np.ndarray) -> None:
    """Move the pixel truth by each frame's jitter shift (px) and redo ``visible``, in place."""
    front = np.isfinite(truth["major"])
    truth["u"] = truth["u"] + shake[:, 0]
    truth["v"] = truth["v"] + shake[:, 1]
    uv = np.column_stack([truth["u"], truth["v"]])
    truth["visible"] = front & camera.in_view(np.where(np.isfinite(uv), uv, -1.0))


def _people(field_scene: FieldScene, seed: int) -> list[Walkers]:
    """The field's people crossing (a count on random lines, or explicit paths)."""
    people = field_scene.people_paths()
    if isinstance(people, int):
        if people == 0:
            return []
        return [Walkers(people, seed=seed + 7, x_range=(-4.0, 18.0), y_range=field_scene.people_y,
                        limbs=True,
                        speed=(1.0, 1.8))]
    return [Walkers.along(people, seed=seed + 7, limbs=True)] if len(people) else []


def _render_camera(path: Path, plan: _Plan, diameter: float, *, noise: float, seed: int, index: int,
                   walkers: Walkers | None, crf: int, preset: str, bitrate: float | None, bar: Any,
                   timings: dict[str, float], markers: tuple[FieldMarker, ...] = ()) -> None:
    """Stream one camera's frames into ``path``: cached background, repaint only dirty boxes."""
    cam = plan.camera
    t0 = time.perf_counter()
    bg = render_background(cam, seed=seed)
    paint_markers(bg, cam, markers)
    buf = bg.copy()
    scratch = np.empty_like(bg)
    sensor = SensorNoise(noise, cam.image_size, seed=seed * 1000 + index)
    painter = DiscPainter(cam, diameter)
    dirty: list[tuple[int, int, int, int]] = []
    t1 = time.perf_counter()
    timings["background"] += t1 - t0
    with VideoWriter(path, cam.image_size, cam.fps, crf=crf, preset=preset, bitrate=bitrate) as writer:
        for k in range(len(plan.frame_times)):
            for x0, y0, x1, y1 in dirty:
                buf[y0:y1, x0:x1] = bg[y0:y1, x0:x1]
            dirty = walkers.draw(buf, cam, float(plan.frame_times[k])) if walkers else []
            painted = painter.paint(buf, plan.samples[k])
            if painted is not None:
                (x0, y0, x1, y1), pix = painted
                buf[y0:y1, x0:x1] = pix
                dirty.append((x0, y0, x1, y1))
            writer.write(sensor.apply(buf, scratch))
            bar.update(1)
    timings["frames"] += time.perf_counter() - t1
