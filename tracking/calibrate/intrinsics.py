"""Camera intrinsics (``K``, ``dist``) from a clip of a calibration board.

Steps (:func:`calibrate_intrinsics`):

1. Detect the board in every ``step``-th frame (:meth:`Board.detect`) and measure each view's
   sharpness (:meth:`Board.edge_width`, the 10-90 % width of the squares' edges, px).
2. Reject blurred views: wider than ``blur_tolerance`` times the 25th percentile of the widths
   (the camera's own sharpness, which the held board reaches).
3. Choose up to ``max_views`` views that cover the image and the range of tilts: farthest-point
   sampling in (board centre u/W, v/H; board normal n_x, n_y; log apparent size), the normals
   from a first calibration on views spread over the clip.
4. :func:`cv2.calibrateCameraExtended` (OpenCV's model ``k1 k2 p1 p2 k3``; ``k3`` fixed at 0
   unless ``k3=True``) or, with ``fisheye=True``, started from :func:`cv2.fisheye.calibrate`
   (:mod:`tracking.calibrate.fisheye`, ``k3`` free); views whose RMS residual exceeds
   ``max(3 x median, 0.5 px)`` are dropped once and the calibration repeated.
5. Uncertainty: the covariance of ``fx fy cx cy k1 k2 p1 p2 k3`` from the Gauss-Newton normal
   matrix of all residuals (intrinsics and every view's pose), scaled by the residual variance
   (:mod:`tracking.calibrate.covariance`).
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from ..camera import Camera
from ..video import iter_frames, probe_video
from .boards import Board
from .covariance import INTRINSIC_NAMES, intrinsic_covariance

#: Fewest sharp board views a calibration accepts.
MIN_VIEWS = 8
#: A view is an outlier above 3x the median view RMS residual, and never below this, px.
OUTLIER_FLOOR_PX = 0.5


@dataclass
class BoardView:
    """The board seen in one frame.

    Attributes
    ----------
    frame : int
        Frame index in the clip.
    t : float
        Frame time in the clip, s.
    ids : (k,) int
        Corner ids (rows of :attr:`Board.corners`).
    uv : (k, 2) float
        Detected corner pixels (distorted, OpenCV convention).
    edge_width : float
        Sharpness, px (:meth:`Board.edge_width`).
    rvec, tvec : (3,) float or None
        Board -> camera pose from the calibration (Rodrigues vector; m).
    rms_px : float
        RMS reprojection residual of this view after calibration, px.
    """

    frame: int
    t: float
    ids: np.ndarray
    uv: np.ndarray
    edge_width: float
    rvec: np.ndarray | None = None
    tvec: np.ndarray | None = None
    rms_px: float = float("nan")

    def residuals(self, board: Board, camera: Camera) -> np.ndarray:
        """Detected minus reprojected corner pixels (k, 2), px."""
        proj, _ = cv2.projectPoints(board.corners[self.ids], self.rvec, self.tvec, camera.K, camera.dist)
        return self.uv - proj.reshape(-1, 2)


@dataclass
class IntrinsicsResult:
    """Outcome of :func:`calibrate_intrinsics`.

    Attributes
    ----------
    camera : Camera
        The calibrated camera (``R`` identity, ``t`` zero; ``fps`` of the clip).
    board : Board
    views : list of BoardView
        The views the calibration used (with their poses and residuals).
    rms_px : float
        RMS reprojection residual over all used corners, px.
    std : dict
        Standard deviation of each intrinsic (``fx fy cx cy`` px, ``k1 k2 p1 p2 k3``); a fixed
        parameter has 0.
    covariance : (9, 9) ndarray
        Covariance of ``fx fy cx cy k1 k2 p1 p2 k3``.
    detected : list of BoardView
        Every view the board was found in (used or not), with its sharpness.
    report : dict
        Frames read, views found, rejected (blurred, outliers), coverage, tilts, settings.
    """

    camera: Camera
    board: Board
    views: list[BoardView]
    rms_px: float
    std: dict[str, float]
    covariance: np.ndarray
    detected: list[BoardView] = field(default_factory=list)
    report: dict[str, Any] = field(default_factory=dict)


def detect_views(video: str | os.PathLike, board: Board, *, step: int = 1,
                 on_frame: Callable[[int], None] | None = None) -> tuple[list[BoardView], int]:
    """Detect the board in every ``step``-th frame; returns the views and the frames read."""
    views: list[BoardView] = []
    n = 0
    for fr in iter_frames(video):
        n += 1
        if on_frame is not None:
            on_frame(fr.index)
        if fr.index % step:
            continue
        found = board.detect(fr.image)
        if found is None:
            continue
        ids, uv = found
        views.append(BoardView(frame=fr.index, t=fr.t, ids=ids, uv=uv,
                               edge_width=board.edge_width(fr.image, ids, uv)))
    return views, n


def sharp_views(views: list[BoardView], *, tolerance: float) -> tuple[list[BoardView], float]:
    """Views no wider than ``tolerance`` x the 25th percentile edge width; returns them and the limit (px)."""
    widths = np.array([v.edge_width for v in views])
    ok = np.isfinite(widths)
    if not ok.any():
        return [], float("nan")
    limit = float(tolerance * np.percentile(widths[ok], 25))
    return [v for v, w in zip(views, widths, strict=True) if np.isfinite(w) and w <= limit], limit


def _calibrate(views: list[BoardView], board: Board, size: tuple[int, int], *, k3: bool,
               fisheye: bool) -> tuple[np.ndarray, np.ndarray, float, dict[str, float]]:
    """Calibrate on ``views`` (poses stored in them); returns K, dist (5,), the RMS (px), extras."""
    obj = [board.corners[v.ids].astype(np.float32).reshape(-1, 1, 3) for v in views]
    img = [v.uv.astype(np.float32).reshape(-1, 1, 2) for v in views]
    extra: dict[str, float] = {}
    if fisheye:
        from .fisheye import calibrate_fisheye

        K, dist, rvecs, tvecs, extra = calibrate_fisheye(obj, img, size)
    else:
        crit = (cv2.TERM_CRITERIA_COUNT + cv2.TERM_CRITERIA_EPS, 200, 1e-12)
        _, K, dist, rvecs, tvecs = cv2.calibrateCamera(obj, img, size, None, None,
                                                       flags=0 if k3 else cv2.CALIB_FIX_K3,
                                                       criteria=crit)
    dist = np.asarray(dist, dtype=np.float64).reshape(-1)[:5]
    sq = 0.0
    n = 0
    cam = Camera("calib", size, K=K, dist=dist)
    for v, r, t in zip(views, rvecs, tvecs, strict=True):
        v.rvec = np.asarray(r, dtype=np.float64).reshape(3)
        v.tvec = np.asarray(t, dtype=np.float64).reshape(3)
        res = v.residuals(board, cam)
        v.rms_px = float(np.sqrt(np.mean(np.sum(res**2, axis=1))))
        sq += float(np.sum(res**2))
        n += len(res)
    return np.asarray(K, dtype=np.float64), dist, math.sqrt(sq / max(n, 1)), extra


def _features(view: BoardView, size: tuple[int, int]) -> np.ndarray:
    """Where the view is (centre u/W, v/H), how it is tilted (normal x, y), how big (log size)."""
    w, h = size
    c = view.uv.mean(axis=0)
    R = cv2.Rodrigues(view.rvec)[0]
    normal = R[:, 2]
    spread = float(np.sqrt(np.prod(np.ptp(view.uv, axis=0)))) / max(w, h)
    return np.array([c[0] / w, c[1] / h, normal[0], normal[1], 0.5 * math.log(max(spread, 1e-3))])


def select_views(views: list[BoardView], size: tuple[int, int], *, max_views: int) -> list[BoardView]:
    """Up to ``max_views`` views by farthest-point sampling of :func:`_features` (poses needed)."""
    if len(views) <= max_views:
        return list(views)
    feats = np.array([_features(v, size) for v in views])
    chosen = [int(np.argmax([len(v.ids) for v in views]))]
    dist = np.linalg.norm(feats - feats[chosen[0]], axis=1)
    while len(chosen) < max_views:
        k = int(np.argmax(dist))
        chosen.append(k)
        dist = np.minimum(dist, np.linalg.norm(feats - feats[k], axis=1))
    return [views[k] for k in sorted(chosen)]


def coverage(views: list[BoardView], size: tuple[int, int], *, cells: tuple[int, int] = (8, 6)) -> float:
    """Fraction of the image's ``cells`` grid (columns, rows) that holds a used corner."""
    w, h = size
    hit = np.zeros(cells[::-1], dtype=bool)
    for v in views:
        i = np.clip((v.uv[:, 0] / w * cells[0]).astype(int), 0, cells[0] - 1)
        j = np.clip((v.uv[:, 1] / h * cells[1]).astype(int), 0, cells[1] - 1)
        hit[j, i] = True
    return float(hit.mean())


def tilt_deg(view: BoardView) -> float:
    """Angle between the board's normal and the optical axis, degrees."""
    n = cv2.Rodrigues(view.rvec)[0][:, 2]
    return float(np.degrees(np.arccos(min(1.0, abs(n[2])))))


def calibrate_intrinsics(
    video: str | os.PathLike,
    board: Board | str,
    *,
    name: str = "cam0",
    fisheye: bool = False,
    k3: bool = False,
    max_views: int = 40,
    step: int = 1,
    blur_tolerance: float = 1.2,
    on_frame: Callable[[int], None] | None = None,
) -> IntrinsicsResult:
    """Calibrate ``K`` and ``dist`` of the camera that filmed ``video`` (see the module docstring).

    Parameters
    ----------
    video : path-like
        A clip of the board moved in front of the camera (same video mode as the throw:
        resolution and zoom decide the intrinsics).
    board : Board or str
        The board or its spec string.
    name : str
        Camera name in the result.
    fisheye : bool
        Start from OpenCV's fisheye model (wide lenses); ``k3`` is then estimated.
    k3 : bool
        Estimate ``k3`` (default: fixed at 0, as for most phone lenses).
    max_views : int
        Most views used.
    step : int
        Look at every ``step``-th frame.
    blur_tolerance : float
        Largest edge width accepted, as a multiple of the 25th percentile.
    on_frame : callable, optional
        Called with each frame index read (progress bars).

    Returns
    -------
    IntrinsicsResult

    Raises
    ------
    ValueError
        No board found, or too few sharp views (the message says what to film).
    """
    board = board if isinstance(board, Board) else Board.parse(board)
    if int(max_views) < MIN_VIEWS:
        raise ValueError(f"max_views must be >= {MIN_VIEWS}, got {max_views}")
    if int(step) < 1:
        raise ValueError(f"step must be >= 1, got {step}")
    if not blur_tolerance >= 1.0:
        raise ValueError(f"blur_tolerance must be >= 1, got {blur_tolerance}")
    info = probe_video(video)
    size = (info.width, info.height)
    views, n_frames = detect_views(video, board, step=int(step), on_frame=on_frame)
    if not views:
        raise ValueError(f"no {board.spec} board found in {video} ({n_frames} frames read): check "
                         "the board spec (a checkerboard counts inner corners) and that the whole "
                         "board is in view")
    sharp, limit = sharp_views(views, tolerance=blur_tolerance)
    if len(sharp) < MIN_VIEWS:
        raise ValueError(f"only {len(sharp)} sharp board view(s) in {video} ({len(views)} found, "
                         f"{len(views) - len(sharp)} blurred); at least {MIN_VIEWS} are needed: hold "
                         "the board still at more places and tilts")
    # a first calibration on views spread over the clip gives every view's pose for the selection
    spread = sharp[:: max(1, len(sharp) // 20)][:20]
    K, dist, _, _ = _calibrate(spread, board, size, k3=k3, fisheye=fisheye)
    first = Camera(name, size, K=K, dist=dist)
    for v in sharp:
        ok, r, t = cv2.solvePnP(board.corners[v.ids], v.uv, first.K, first.dist)
        v.rvec, v.tvec = r.reshape(3), t.reshape(3)
    chosen = select_views(sharp, size, max_views=int(max_views))
    K, dist, rms, extra = _calibrate(chosen, board, size, k3=k3, fisheye=fisheye)
    worst = max(3.0 * float(np.median([v.rms_px for v in chosen])), OUTLIER_FLOOR_PX)
    outliers = [v for v in chosen if v.rms_px > worst]
    if outliers and len(chosen) - len(outliers) >= MIN_VIEWS:
        chosen = [v for v in chosen if v.rms_px <= worst]
        K, dist, rms, extra = _calibrate(chosen, board, size, k3=k3, fisheye=fisheye)
    else:
        outliers = []
    fps = info.fps if math.isfinite(info.fps) and info.fps > 0 else 30.0
    camera = Camera(name, size, K=K, dist=dist, fps=fps)
    free = [True] * 8 + [bool(k3 or fisheye)]
    cov = intrinsic_covariance(camera, board, chosen, free=free)
    std = {k: float(math.sqrt(max(cov[i, i], 0.0))) for i, k in enumerate(INTRINSIC_NAMES)}
    tilts = [tilt_deg(v) for v in chosen]
    report = {
        "video": str(Path(video)), "board": board.spec, "image_size": list(size), "fps": fps,
        "model": "k1 k2 p1 p2 k3 (from a fisheye fit)" if fisheye else
        ("k1 k2 p1 p2 k3" if k3 else "k1 k2 p1 p2 (k3 = 0)"), **extra,
        "frames_read": n_frames, "frames_with_board": len(views),
        "rejected_blurred": len(views) - len(sharp), "edge_width_limit_px": limit,
        "rejected_outliers": [v.frame for v in outliers],
        "views_used": len(chosen), "coverage": coverage(chosen, size),
        "tilt_deg": {"min": float(min(tilts)), "max": float(max(tilts))},
    }
    return IntrinsicsResult(camera=camera, board=board, views=chosen, rms_px=rms, std=std,
                            covariance=cov, detected=views, report=report)
