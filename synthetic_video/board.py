"""Render a calibration clip: a board waved in front of one camera, with its truth.

The board (:class:`tracking.calibrate.Board`, printed with a white margin of one square) is held
still at a sequence of poses and moved quickly between them, as a person does: the held frames
are sharp, the moving ones motion-blurred. Poses cover the image (the board's centre visits the
cells of a 3 x 3 grid in random order) and a range of tilts (0 to ``max_tilt_deg`` about a random
axis in the board's plane). Geometry is exact for the camera's ``K`` and ``dist`` (the project's
camera model, see :mod:`synthetic_video.planar`); frames are averaged over the exposure, blurred
by a Gaussian defocus, given sensor noise and encoded as H.264 (libx264).

Outputs of :func:`render_board` (one folder, written atomically):

``board.mp4``
    The clip, frame ``k`` at ``k / fps`` s.
``camera.json``
    Rig file with the one true camera (``video: board.mp4``): the truth for ``K`` and ``dist``.
``board_truth.csv``
    Per frame: ``frame, t`` (s), ``rx ry rz`` (Rodrigues vector) and ``tx ty tz`` (m) of the
    board -> camera pose at the frame centre (``x_cam = R x_board + t``), ``blur_px`` (largest
    image motion of a corner during the exposure, px), ``in_view`` (1 if every corner is inside
    the image).
``corners.csv``
    ``frame, id, u, v``: true corner pixels at the frame centre (distorted, OpenCV convention).
``board.json``
    The board spec and the render settings.
"""

from __future__ import annotations

import csv
import json
import math
import os
import sys
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
from scipy.spatial.transform import Rotation, Slerp
from tqdm import tqdm

from dynamics.cliutil import atomic_output_dir, check_output_dir
from tracking.calibrate.boards import Board
from tracking.camera import Camera
from tracking.rig import Rig, save_rig

from .encode import VideoWriter
from .planar import SampleRays, box_of, outline_points, render_plane
from .scene import SensorNoise

BLACK_DN, WHITE_DN = 35.0, 205.0  # printed black and white under the room's light, DN
_BLUR_STEP_PX = 1.0  # largest corner displacement between two blur samples, px
_MAX_BLUR_SAMPLES = 18


@dataclass(frozen=True)
class BoardRender:
    """What :func:`render_board` wrote (see the module docstring for the files).

    Attributes
    ----------
    out : Path
    camera : Camera
        The true camera (``video = "board.mp4"``).
    board : Board
    video : Path
    rvecs, tvecs : (n, 3) ndarray
        Board -> camera pose per frame (Rodrigues vector; m).
    blur_px : (n,) ndarray
        Largest corner motion during each frame's exposure, px.
    in_view : (n,) bool ndarray
        Every corner inside the image.
    corners : (n, m, 2) ndarray
        True corner pixels at each frame centre.
    """

    out: Path
    camera: Camera
    board: Board
    video: Path
    rvecs: np.ndarray
    tvecs: np.ndarray
    blur_px: np.ndarray
    in_view: np.ndarray
    corners: np.ndarray


def _wall(size: tuple[int, int], seed: int) -> np.ndarray:
    """A textured room wall behind the board: (H, W, 3) float32 RGB, DN (deterministic)."""
    w, h = size
    rng = np.random.default_rng([seed, 271828])
    level = np.full((h, w), 110.0, dtype=np.float32)
    for cells, amp in ((4, 30.0), (16, 14.0), (64, 6.0)):
        small = rng.random((cells * h // w + 2, cells + 2), dtype=np.float32)
        level += amp * (cv2.resize(small, (w, h), interpolation=cv2.INTER_CUBIC) - 0.5)
    tint = np.array([1.05, 1.0, 0.9], dtype=np.float32)
    return level[..., None] * tint


class _Motion:
    """Board poses over time: held at keyframes, eased (smoothstep) between them."""

    def __init__(self, camera: Camera, board: Board, *, duration: float, hold: float, move: float,
                 max_tilt_deg: float, rng: np.random.Generator) -> None:
        self.hold, self.move = hold, move
        period = hold + move
        n = max(2, int(math.ceil(duration / period)) + 1)
        x0, y0, x1, y1 = board.squares_extent
        pad = board.square  # the white margin
        self.extent = (x0 - pad, y0 - pad, x1 + pad, y1 + pad)
        self.centre = np.array([(x0 + x1) / 2, (y0 + y1) / 2, 0.0])
        self.outline = outline_points(self.extent, n=6)
        cells = rng.permutation(9)
        rots, trans = [], []
        for k in range(n):
            for _ in range(200):
                pose = self._place(camera, int(cells[k % 9]), k, max_tilt_deg, rng)
                if pose is not None:
                    break
            else:
                raise ValueError("could not place the board inside the image; use a smaller board "
                                 "or a wider camera")
            rots.append(pose[0])
            trans.append(pose[1])
        self.key_t = np.arange(n) * period
        self.rot = Rotation.from_matrix(np.array(rots))
        self.trans = np.array(trans)

    def _place(self, camera: Camera, cell: int, k: int, max_tilt: float, rng: np.random.Generator
               ) -> tuple[np.ndarray, np.ndarray] | None:
        """A held pose over ``cell`` of a 3 x 3 grid of the image (or None if it cannot fit).

        The board (with margin) spans 35-70 % of the image width at a distance along the ray
        through its target centre; tilted alternately steeply and shallowly about a random
        in-plane axis, turned a little in its plane. A board that sticks out of the image is
        slid towards the centre (up to 3 times), then moved back.
        """
        w, h = camera.image_size
        target = np.array([(cell % 3 + rng.uniform(0.2, 0.8)) / 3 * w,
                           (cell // 3 + rng.uniform(0.2, 0.8)) / 3 * h])
        span = self.extent[2] - self.extent[0]
        dist = camera.K[0, 0] * span / (rng.uniform(0.35, 0.7) * w)
        tilt = math.radians(max_tilt) * (rng.uniform(0.5, 1.0) if k % 2 else rng.uniform(0.0, 0.5))
        axis_angle = rng.uniform(0, 2 * math.pi)
        axis = np.array([math.cos(axis_angle), math.sin(axis_angle), 0.0])
        R = (Rotation.from_rotvec(tilt * axis) * Rotation.from_euler("z", rng.uniform(-20, 20),
                                                                    degrees=True)).as_matrix()
        margin = 4.0
        top = np.array([w, h]) - 1.0 - margin
        for attempt in range(6):
            ray = np.append(camera.normalised([target])[0], 1.0)
            t = dist * ray / np.linalg.norm(ray) - R @ self.centre
            uv = camera.project(self.outline @ R.T + t)
            if not np.all(np.isfinite(uv)):
                return None
            lo, hi = uv.min(axis=0), uv.max(axis=0)
            if np.all(lo >= margin) and np.all(hi <= top):
                return R, t
            if attempt < 3:  # slide: move the target by how far the outline sticks out
                target = target + np.maximum(margin - lo, 0) - np.maximum(hi - top, 0)
            else:
                dist *= 1.1
        return None

    def pose(self, times: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Rotations (n, 3, 3) and translations (n, 3), m, at ``times`` (s)."""
        times = np.asarray(times, dtype=np.float64)
        period = self.hold + self.move
        k = np.clip(np.floor(times / period).astype(int), 0, len(self.key_t) - 2)
        s = np.clip((times - k * period - self.hold) / self.move, 0.0, 1.0)
        s = s * s * (3 - 2 * s)  # smoothstep: at rest at both ends of a move
        R = np.empty((len(times), 3, 3))
        for i, (ki, si) in enumerate(zip(k, s, strict=True)):
            R[i] = Slerp([0.0, 1.0], self.rot[[ki, ki + 1]])(si).as_matrix()
        t = self.trans[k] * (1 - s)[:, None] + self.trans[k + 1] * s[:, None]
        # a held board still trembles a little: ~1 mm and ~0.05 deg
        tremor = np.sin(2 * np.pi * 3.1 * times)[:, None] * np.array([0.6e-3, 0.4e-3, 0.8e-3])
        return R, t + tremor


def render_board(
    camera: Camera,
    out: str | os.PathLike,
    *,
    board: Board | str = "checkerboard:9x6:0.04",
    duration: float = 6.0,
    hold: float = 0.6,
    move: float = 0.5,
    max_tilt_deg: float = 45.0,
    noise: float = 2.0,
    defocus: float = 0.8,
    blur: bool = True,
    supersample: int = 3,
    seed: int = 0,
    crf: int = 18,
    preset: str = "ultrafast",
    overwrite: bool = False,
    progress: bool = False,
) -> BoardRender:
    """Film a calibration board waved in front of ``camera`` (see the module docstring).

    Parameters
    ----------
    camera : Camera
        The true camera: ``image_size``, ``K``, ``dist`` (any OpenCV k1 k2 p1 p2 k3), ``fps`` and
        ``exposure`` (s; the shutter time the motion blur integrates over). Its pose is unused.
    out : path-like
        Output folder.
    board : Board or str
        The board or its spec (e.g. ``"charuco:8x6:0.04:0.03:DICT_5X5_100"``).
    duration : float
        Clip length, s.
    hold, move : float
        Time the board is held at each pose and the time of each move between poses, s.
    max_tilt_deg : float
        Largest tilt of the board from facing the camera, degrees.
    noise : float
        Sensor noise, DN (standard deviation per channel).
    defocus : float
        Gaussian defocus blur, px (standard deviation; 0 = none).
    blur : bool
        Motion blur: average over the exposure.
    supersample : int
        Anti-aliasing samples per pixel per axis.
    seed : int
        Seeds the poses, the wall and the noise.
    crf, preset
        libx264 quality and preset. For board corners ``ultrafast`` is as good as ``slow`` (at
        640x360, crf 18: corner RMS error 0.057 px against 0.065 px) and ~2x faster to encode.
    overwrite : bool
        Replace a non-empty ``out``.
    progress : bool
        tqdm bar on stderr.

    Returns
    -------
    BoardRender
    """
    board = board if isinstance(board, Board) else Board.parse(board)
    if not (math.isfinite(duration) and duration > 0):
        raise ValueError(f"duration must be > 0 s, got {duration}")
    if not (hold >= 0 and move > 0):
        raise ValueError(f"hold must be >= 0 s and move > 0 s, got {hold}, {move}")
    if not (math.isfinite(noise) and noise >= 0 and math.isfinite(defocus) and defocus >= 0):
        raise ValueError(f"noise and defocus must be >= 0, got {noise}, {defocus}")
    if camera.width % 2 or camera.height % 2:
        raise ValueError(f"H.264 needs an even image size, got {camera.width}x{camera.height}")
    out = Path(out)
    check_output_dir(out, overwrite=overwrite)
    rng = np.random.default_rng([seed, 314159])
    cam = camera.with_(R=np.eye(3), t=np.zeros(3), time_offset=0.0, video="board.mp4")
    motion = _Motion(cam, board, duration=duration, hold=hold, move=move,
                     max_tilt_deg=max_tilt_deg, rng=rng)
    nf = max(1, int(round(duration * cam.fps)))
    times = np.arange(nf) / cam.fps
    texture_u8, to_texture = board.image(pixels_per_square=64)
    texture = (BLACK_DN + (WHITE_DN - BLACK_DN) * texture_u8.astype(np.float32) / 255.0)
    rays = SampleRays(cam, supersample=supersample)
    wall = _wall(cam.image_size, seed)
    sensor = SensorNoise(noise, cam.image_size, seed=seed)
    outline = motion.outline
    rvecs, tvecs = np.zeros((nf, 3)), np.zeros((nf, 3))
    blur_px, in_view = np.zeros(nf), np.zeros(nf, dtype=bool)
    corners = np.zeros((nf, board.n_corners, 2))
    R_c, t_c = motion.pose(times)
    scratch = np.empty((cam.height, cam.width, 3), dtype=np.uint8)
    with atomic_output_dir(out, overwrite=overwrite) as tmp, \
            VideoWriter(tmp / "board.mp4", cam.image_size, cam.fps, crf=crf, preset=preset) as writer, \
            tqdm(total=nf, disable=not progress, file=sys.stderr, unit="frame",
                 desc="render board") as bar:
        for k in range(nf):
            rvecs[k] = cv2.Rodrigues(R_c[k])[0].reshape(3)
            tvecs[k] = t_c[k]
            uv = cam.project(board.corners @ R_c[k].T + t_c[k])
            corners[k] = uv
            in_view[k] = bool(np.all(np.isfinite(uv)) and np.all(cam.in_view(uv)))
            # corner motion over the exposure sizes the number of blur samples
            edge = times[k] + np.array([-0.5, 0.5]) * cam.exposure
            Re, te = motion.pose(edge)
            ends = [cam.project(board.corners @ Re[j].T + te[j]) for j in range(2)]
            blur_px[k] = float(np.nanmax(np.linalg.norm(ends[1] - ends[0], axis=1)))
            n_sub = 1 if not blur or cam.exposure <= 0 else int(np.clip(
                math.ceil(blur_px[k] / _BLUR_STEP_PX) + 1, 1, _MAX_BLUR_SAMPLES))
            if n_sub > 3:  # space-time stratified: a multiple of the s^2 sub-pixel phases
                n_sub = supersample**2 * math.ceil(n_sub / supersample**2)
            ts = times[k] + cam.exposure * ((np.arange(n_sub) + 0.5) / n_sub - 0.5) if n_sub > 1 \
                else times[k:k + 1]
            Rs, tss = motion.pose(ts)
            frame = wall.copy()
            uvs = np.concatenate([cam.project(outline @ Rs[j].T + tss[j]) for j in range(len(ts))])
            box = box_of(uvs, cam.image_size, pad=3)
            if box is not None:
                pre, cov = render_plane(rays, box, list(zip(Rs, tss, strict=True)), texture, to_texture)
                x0, y0, x1, y1 = box
                frame[y0:y1, x0:x1] = pre + (1.0 - cov)[..., None] * frame[y0:y1, x0:x1]
            if defocus > 0:
                frame = cv2.GaussianBlur(frame, (0, 0), defocus)
            img = np.clip(frame + 0.5, 0, 255).astype(np.uint8)
            writer.write(sensor.apply(img, scratch))
            bar.update(1)
        save_rig(Rig((cam,)), tmp / "camera.json")
        with (tmp / "board_truth.csv").open("w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(["frame", "t", "rx", "ry", "rz", "tx", "ty", "tz", "blur_px", "in_view"])
            for k in range(nf):
                w.writerow([k, f"{times[k]:.9f}", *(f"{v:.12g}" for v in rvecs[k]),
                            *(f"{v:.12g}" for v in tvecs[k]), f"{blur_px[k]:.4f}", int(in_view[k])])
        with (tmp / "corners.csv").open("w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(["frame", "id", "u", "v"])
            for k in range(nf):
                for i, (u, v) in enumerate(corners[k]):
                    w.writerow([k, i, f"{u:.6f}", f"{v:.6f}"])
        (tmp / "board.json").write_text(json.dumps({
            "board": board.spec, "duration": duration, "hold": hold, "move": move,
            "max_tilt_deg": max_tilt_deg, "noise": noise, "defocus": defocus, "blur": blur,
            "supersample": supersample, "seed": seed, "crf": crf, "preset": preset}, indent=2) + "\n")
    return BoardRender(out=out, camera=cam, board=board, video=out / "board.mp4", rvecs=rvecs,
                       tvecs=tvecs, blur_px=blur_px, in_view=in_view, corners=corners)
