"""Time offsets of unsynchronised cameras from the disc's own image tracks.

A rig camera's ``time_offset`` is the flight time of its frame 0 (frame time ``time_offset +
pts``). Only differences between cameras are observable from the footage: a reference camera
keeps its offset and every other camera ``B`` gets the offset ``o_B`` that makes its track agree
best with the reference ``A`` under the rig's geometry.

Agreement is the epipolar constraint. With normalised (undistorted) image points ``x_A`` of a
detection of A at flight time ``t`` and ``x_B(t)`` of B's track interpolated to the same time
(frame time ``t - o_B``, along B's track, not across gaps), and the
essential matrix ``E = [t_AB]_x R_AB`` of the pair (``x_B = R_AB x_A + t_AB``), the Sampson
distance

    d = x_B^T E x_A / sqrt((E x_A)_1^2 + (E x_A)_2^2 + (E^T x_B)_1^2 + (E^T x_B)_2^2)

is the distance of the pair from agreeing, in normalised units (times the focal length: px).
The disc moves along the epipolar lines only where its motion lies in the plane through both
camera centres; everywhere else a wrong offset shows as a distance.

1. Coarse: every offset on a grid of 1/4 frame over ``±max_offset`` s around the rig's (B's
   track interpolated linearly), cost the mean of ``min(d_px^2, c^2)`` (``c = 3 px``) over the
   detections of A that have a partner in B, among the offsets that pair at least half as many
   as the best-paired one (so an offset that pairs only the disc at rest cannot win).
2. Fine: minimise the mean ``d^2`` over a fixed set of A's detections -- those paired over the
   whole bracket ±1 frame around the coarse optimum and within ``c`` there -- against B's
   smoothed track (Brent); its standard deviation is the larger of the linearised
   ``s / sqrt(sum (dd/do)^2)`` (``s`` the RMS distance) and a parametric bootstrap's.
3. With the poses' covariances (``calibrate pose`` reports them) their effect joins the standard
   deviation. It matters: along a flight roughly parallel to the baseline the offset's signal
   is ~0.05 px per ms at 720p, and a rotation of 1e-4 rad (0.006 deg) of one camera can move
   the offset by ~0.5 ms. (Estimating the poses' corrections together with the offset from the
   disc's track was tried: on rendered 720p footage it was 3x less accurate than holding the
   surveyed poses, with a stated uncertainty too small to cover it.)
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import cv2
import numpy as np
from scipy.interpolate import CubicSpline
from scipy.optimize import minimize_scalar
from scipy.signal import savgol_filter

from ..back_end import centroid_shifts
from ..camera import Camera
from ..rig import Rig

#: Truncation of the coarse cost, px.
COARSE_CAP_PX = 3.0
#: Fewest paired detections an estimate accepts.
MIN_PAIRS = 20
#: Savitzky-Golay window of the smoothed tracks, frames (odd).
SMOOTH_FRAMES = 11
#: Replicates of the parametric bootstrap of the offset's standard deviation, and its seed.
BOOTSTRAP_RUNS = 16
BOOTSTRAP_SEED = 20240


@dataclass(frozen=True)
class ImageTrack:
    """One camera's detections: frame times (k,) s (``pts``, not flight time) and normalised points (k, 2)."""

    camera: str
    tau: np.ndarray
    xy: np.ndarray

    def runs(self, fps: float) -> list[np.ndarray]:
        """Index arrays of runs of >= 8 detections without a gap of more than 1.5 frames."""
        cut = np.flatnonzero(np.diff(self.tau) > 1.5 / fps) + 1
        return [idx for idx in np.split(np.arange(len(self.tau)), cut) if len(idx) >= 8]

    def linear(self, fps: float) -> list[tuple[Any, float, float]]:
        """Piecewise-linear interpolants ``(xy(tau), lo, hi)`` of the runs (for the coarse scan)."""
        def interp(idx: np.ndarray):
            tau, xy = self.tau[idx], self.xy[idx]
            return lambda t: np.column_stack([np.interp(t, tau, xy[:, 0]), np.interp(t, tau, xy[:, 1])])

        return [(interp(idx), float(self.tau[idx[0]]), float(self.tau[idx[-1]])) for idx in self.runs(fps)]

    def smooth(self, fps: float) -> list[tuple[Any, float, float]]:
        """Smoothed tracks over the runs (for the fine step): a Savitzky-Golay filter (cubic,
        :data:`SMOOTH_FRAMES` frames) of x, y, then a cubic spline through the filtered points.

        Smoothed, not interpolated: an interpolant through noisy detections moves with the
        noise as the offset slides between frames.
        """
        out = []
        for idx in self.runs(fps):
            win = min(SMOOTH_FRAMES, len(idx) - (1 - len(idx) % 2))
            xy = savgol_filter(self.xy[idx], win, 3, axis=0) if win > 3 else self.xy[idx]
            out.append((CubicSpline(self.tau[idx], xy, axis=0), float(self.tau[idx[0]]),
                        float(self.tau[idx[-1]])))
        return out

    def noise(self, fps: float) -> float:
        """Detection noise per coordinate, normalised units: ``1.4826 MAD(second differences) / sqrt(6)``."""
        d2 = [np.diff(self.xy[idx], n=2, axis=0).ravel() for idx in self.runs(fps)]
        d2 = np.concatenate(d2) if d2 else np.zeros(0)
        if not len(d2):
            return float("nan")
        return float(1.4826 * np.median(np.abs(d2 - np.median(d2))) / math.sqrt(6.0))


def image_tracks(rig: Rig, measurements: Sequence[Any], *, shifts: np.ndarray | None = None
                 ) -> dict[str, ImageTrack]:
    """Per-camera :class:`ImageTrack` from 2D measurements (``t`` flight time under ``rig``, ``u``, ``v``).

    The frame time of a measurement is ``t - camera.time_offset``; repeated frames keep the first.
    Centres with an ellipse (``major, minor, angle``) are moved to the image of the disc's centre
    first (:func:`tracking.back_end.centroid_shifts`: the perspective shift of the centroid,
    hundredths of a pixel, but the same sign all through a clip, where the offset's own signal
    is ~0.05 px per ms). ``shifts`` (k, 2), px, aligned with ``measurements``, gives those
    shifts where the caller has them (``track`` does).
    """
    if shifts is None:
        measurements = [m for m in measurements if m.camera in rig.names]
        shifts = centroid_shifts(measurements, rig)
    else:
        mine = [i for i, m in enumerate(measurements) if m.camera in rig.names]
        measurements, shifts = [measurements[i] for i in mine], np.asarray(shifts)[mine]
    out = {}
    for cam in rig:
        rows = sorted((m.t - cam.time_offset, m.u - du, m.v - dv)
                      for m, (du, dv) in zip(measurements, shifts, strict=True) if m.camera == cam.name)
        if not rows:
            continue
        tau = np.array([r[0] for r in rows])
        keep = np.concatenate([[True], np.diff(tau) > 1e-9])
        uv = np.array([[r[1], r[2]] for r in rows])[keep]
        out[cam.name] = ImageTrack(cam.name, tau[keep], cam.normalised(uv))
    return out


def essential(a: Camera, b: Camera) -> np.ndarray:
    """Essential matrix ``E`` with ``x_B^T E x_A = 0`` for normalised points of one world point."""
    R = b.R @ a.R.T
    t = b.t - R @ a.t
    tx = np.array([[0.0, -t[2], t[1]], [t[2], 0.0, -t[0]], [-t[1], t[0], 0.0]])
    return tx @ R


def sampson(E: np.ndarray, xa: np.ndarray, xb: np.ndarray) -> np.ndarray:
    """Signed Sampson distances (n,) of normalised point pairs (n, 2), normalised units."""
    ha = np.column_stack([xa, np.ones(len(xa))])
    hb = np.column_stack([xb, np.ones(len(xb))])
    ea = ha @ E.T  # E x_A
    eb = hb @ E  # E^T x_B
    num = np.sum(hb * ea, axis=1)
    den = np.sqrt(ea[:, 0] ** 2 + ea[:, 1] ** 2 + eb[:, 0] ** 2 + eb[:, 1] ** 2)
    return num / np.maximum(den, 1e-15)


@dataclass(frozen=True)
class PairOffset:
    """Offset of camera ``camera`` against ``reference``.

    Attributes
    ----------
    camera, reference : str
    time_offset : float
        The camera's new ``time_offset``, s (the reference's own is unchanged).
    std : float
        Its standard deviation, s: ``std_data`` and ``std_poses`` in quadrature.
    shift : float
        Change from the rig's value, s.
    pairs : int
        Detection pairs used by the fine step.
    rms_px : float
        RMS Sampson distance at the optimum, px.
    curve : (m, 2) ndarray
        Coarse scan: offset (s) and cost (px^2) per grid point (nan where too few pairs).
    epipolar : (n, 2) ndarray
        At the optimum: flight time (s) of each paired detection of the reference and its
        Sampson distance (px).
    std_data : float
        The part from the detections' scatter, s.
    std_poses : float
        The part from the poses' uncertainty, s (``nan`` without pose covariances).
    sensitivity_px_s : float
        RMS over the pairs of the Sampson distance's derivative in the offset, px/s: how far a
        change of the offset moves the pairs across the epipolar lines (an error of ``b`` px
        common to the pairs moves the offset by up to ``b / sensitivity_px_s`` s).
    """

    camera: str
    reference: str
    time_offset: float
    std: float
    shift: float
    pairs: int
    rms_px: float
    curve: np.ndarray = field(repr=False)
    epipolar: np.ndarray = field(repr=False, default_factory=lambda: np.zeros((0, 2)))
    std_data: float = float("nan")
    std_poses: float = float("nan")
    sensitivity_px_s: float = float("nan")


def _pairs(a: ImageTrack, a_off: float, segs: list, b_off: float) -> tuple[np.ndarray, np.ndarray]:
    """Indices of A's detections with a partner in B at the same flight time, and B's points there."""
    tb = a.tau + a_off - b_off
    idx, pts = [], []
    for spline, lo, hi in segs:
        k = np.flatnonzero((tb >= lo) & (tb <= hi))
        if len(k):
            idx.append(k)
            pts.append(spline(tb[k]))
    if not idx:
        return np.zeros(0, dtype=int), np.zeros((0, 2))
    return np.concatenate(idx), np.concatenate(pts)


def estimate_offset(rig: Rig, tracks: dict[str, ImageTrack], camera: str, *, reference: str,
                    max_offset: float = 2.0, pose_cov: dict[str, np.ndarray] | None = None
                    ) -> PairOffset:
    """Time offset of ``camera`` against ``reference`` (see the module docstring).

    ``pose_cov`` maps camera names to the 6 x 6 covariance of their ``(rvec, t)`` (from
    ``calibrate pose``); their effect on the offset joins its standard deviation
    (:func:`_pose_std`).

    Raises
    ------
    ValueError
        A camera has no detections, or too few detections pair up at any offset.
    """
    for name in (camera, reference):
        if name not in tracks:
            raise ValueError(f"camera {name!r} has no disc detections; cannot estimate its time offset")
    ca, cb = rig[reference], rig[camera]
    a, b = tracks[reference], tracks[camera]
    lin = b.linear(cb.fps)
    if not lin:
        raise ValueError(f"camera {camera!r}: too few consecutive detections (need runs of >= 8 frames)")
    E = essential(ca, cb)
    f = 0.5 * (cb.K[0, 0] + cb.K[1, 1])  # normalised -> px (camera B's focal length)
    step = 0.25 / cb.fps
    grid = cb.time_offset + np.arange(-max_offset, max_offset + step / 2, step)
    cap2 = COARSE_CAP_PX**2
    costs = np.full(len(grid), np.nan)
    counts = np.zeros(len(grid), dtype=int)
    for i, o in enumerate(grid):
        k, xb = _pairs(a, ca.time_offset, lin, o)
        counts[i] = len(k)
        if len(k):
            costs[i] = np.mean(np.minimum((f * sampson(E, a.xy[k], xb)) ** 2, cap2))
    enough = counts >= max(MIN_PAIRS, 0.5 * counts.max())
    if not enough.any():
        raise ValueError(f"cameras {reference!r} and {camera!r}: fewer than {MIN_PAIRS} detections "
                         f"overlap in time at any offset within ±{max_offset:g} s; check that both "
                         "videos show the throw, or widen --max-offset")
    costs[~enough] = np.nan
    o0 = float(grid[int(np.nanargmin(costs))])
    # the fine step: a fixed set of A's detections, paired over the whole bracket and agreeing
    # within the cap at the coarse optimum, so the cost is smooth in the offset
    frame = 1.0 / cb.fps
    k0, xb0 = _pairs(a, ca.time_offset, lin, o0)
    keep = k0[np.abs(f * sampson(E, a.xy[k0], xb0)) < COARSE_CAP_PX]
    for o in (o0 - frame, o0 + frame):
        keep = np.intersect1d(keep, _pairs(a, ca.time_offset, lin, o)[0])
    if len(keep) < MIN_PAIRS:
        raise ValueError(f"cameras {reference!r} and {camera!r}: only {len(keep)} detections agree at "
                         f"the best offset within ±{max_offset:g} s (need {MIN_PAIRS}); check the "
                         "rig's poses")
    sub = ImageTrack(reference, a.tau[keep], a.xy[keep])
    segs = b.smooth(cb.fps)
    o, r, slope = _fine(sub, ca.time_offset, segs, E, f, o0, frame)
    ok = np.isfinite(r) & np.isfinite(slope)
    rms = float(np.sqrt(np.mean(r[ok] ** 2)))
    std_lin = rms / math.sqrt(max(float(np.sum(slope[ok] ** 2)), 1e-30))
    std_data = max(std_lin, _bootstrap_std(a, b, sub, ca, cb, E, f, o))
    std_poses = _pose_std(sub, ca, cb, segs, f, o, slope, pose_cov or {})
    std = math.hypot(std_data, std_poses) if math.isfinite(std_poses) else std_data
    return PairOffset(camera=camera, reference=reference, time_offset=o, std=std,
                      shift=o - cb.time_offset, pairs=int(ok.sum()), rms_px=rms,
                      curve=np.column_stack([grid, costs]),
                      epipolar=np.column_stack([sub.tau[ok] + ca.time_offset, r[ok]]),
                      std_data=std_data, std_poses=std_poses,
                      sensitivity_px_s=float(np.sqrt(np.mean(slope[ok] ** 2))))


def _pose_std(sub: ImageTrack, ca: Camera, cb: Camera, segs: list, f: float, o: float,
              slope: np.ndarray, pose_cov: dict[str, np.ndarray]) -> float:
    """The offset's standard deviation from the poses' uncertainty, s (``nan`` without covariances).

    The offset minimises ``sum d_i^2``; a change ``delta`` of a camera's ``(rvec, t)`` moves it by
    ``g . delta`` with ``g = -sum (dd_i/do)(dd_i/d delta) / sum (dd_i/do)^2`` (Gauss-Newton, the
    derivatives by central differences), so ``var = sum_c g_c^T P_c g_c`` over the cameras
    with a covariance ``P_c``.
    """
    covs = [(i, np.asarray(pose_cov[c.name], dtype=np.float64)) for i, c in enumerate((ca, cb))
            if c.name in pose_cov]
    if not covs:
        return float("nan")
    k, xb = _pairs(sub, ca.time_offset, segs, o)
    ok = np.isfinite(slope[k])
    k, xb, s = k[ok], xb[ok], slope[k][ok]

    def dist(pair: tuple[Camera, Camera]) -> np.ndarray:
        return f * sampson(essential(*pair), sub.xy[k], xb)

    var = 0.0
    for i, P in covs:
        g = np.zeros(6)
        for j in range(6):
            h = 1e-6 if j < 3 else 1e-5
            step = np.zeros(6)
            step[j] = h
            up = [ca, cb]
            dn = [ca, cb]
            up[i], dn[i] = _moved(up[i], step), _moved(dn[i], -step)
            dd = (dist(tuple(up)) - dist(tuple(dn))) / (2 * h)
            g[j] = -float(np.sum(s * dd)) / float(np.sum(s * s))
        var += float(g @ P @ g)
    return math.sqrt(max(var, 0.0))


def _bootstrap_std(a: ImageTrack, b: ImageTrack, sub: ImageTrack, ca: Camera, cb: Camera,
                   E: np.ndarray, f: float, o: float) -> float:
    """Parametric bootstrap of the fine estimate: its standard deviation, s.

    Both tracks are replaced by their smoothed tracks plus fresh Gaussian noise of each camera's
    measured level (:meth:`ImageTrack.noise`) and the offset is estimated again
    (:data:`BOOTSTRAP_RUNS` times). The linearised standard deviation misses that B's noise
    reaches the pairs through B's smoothed track, correlated along it (~2x too small). On
    synthetic tracks the bootstrap is still ~25 % small (z-score RMS 1.3 over 20 noise seeds).
    """
    rng = np.random.default_rng(BOOTSTRAP_SEED)
    smooth_a = _evaluate(a.smooth(ca.fps), sub.tau)
    smooth_b = _evaluate(b.smooth(cb.fps), b.tau)
    sa, sb = a.noise(ca.fps), b.noise(cb.fps)
    if not (np.isfinite(sa) and np.isfinite(sb)):
        return 0.0
    fa = np.isfinite(smooth_a[:, 0])
    fb = np.isfinite(smooth_b[:, 0])
    out = []
    for _ in range(BOOTSTRAP_RUNS):
        xa = np.where(fa[:, None], smooth_a, sub.xy) + rng.normal(0.0, sa, sub.xy.shape)
        xb = np.where(fb[:, None], smooth_b, b.xy) + rng.normal(0.0, sb, b.xy.shape)
        segs = ImageTrack(b.camera, b.tau, xb).smooth(cb.fps)
        out.append(_fine(ImageTrack(a.camera, sub.tau, xa), ca.time_offset, segs, E, f, o,
                         1.0 / cb.fps)[0])
    return float(np.std(out, ddof=1))


def _evaluate(segs: list, tau: np.ndarray) -> np.ndarray:
    """The splines of ``segs`` at ``tau`` (nan outside every segment)."""
    out = np.full((len(tau), 2), np.nan)
    for spline, lo, hi in segs:
        k = (tau >= lo) & (tau <= hi)
        if k.any():
            out[k] = spline(tau[k])
    return out


def _moved(camera: Camera, delta: np.ndarray) -> Camera:
    """``camera`` with ``(rvec, t)`` changed by ``delta`` (6,), rad and m."""
    return camera.with_(R=cv2.Rodrigues(camera.rvec + delta[:3])[0], t=camera.t + delta[3:])


def _fine(sub: ImageTrack, a_off: float, segs: list, E: np.ndarray, f: float, o0: float,
          frame: float) -> tuple[float, np.ndarray, np.ndarray]:
    """Least-squares offset within ``o0 ± frame``; returns it, the distances (px) and their slopes (px/s)."""

    def residuals(o: float) -> np.ndarray:
        k, xb = _pairs(sub, a_off, segs, o)
        r = np.full(len(sub.tau), np.nan)
        r[k] = f * sampson(E, sub.xy[k], xb)
        return r

    best = minimize_scalar(lambda o: float(np.nanmean(residuals(o) ** 2)),
                           bounds=(o0 - frame, o0 + frame), method="bounded", options={"xatol": 1e-7})
    o = float(best.x)
    h = 1e-5
    return o, residuals(o), (residuals(o + h) - residuals(o - h)) / (2 * h)


def estimate_time_offsets(rig: Rig, measurements: Sequence[Any], *, reference: str | None = None,
                          max_offset: float = 2.0, pose_cov: dict[str, np.ndarray] | None = None
                          ) -> tuple[Rig, list[PairOffset]]:
    """Every camera's ``time_offset`` against ``reference`` (default: the rig's first camera).

    Parameters
    ----------
    rig : Rig
        Calibrated cameras (poses and intrinsics; their ``time_offset`` is the starting guess).
    measurements : sequence
        2D disc detections with ``t`` (flight time under ``rig``), ``camera``, ``u``, ``v`` (e.g.
        :class:`tracking.Measurement`, or the rows of a ``measurements.csv``).
    reference : str, optional
        The camera whose offset is kept.
    max_offset : float
        Search half-width around each camera's current offset, s.
    pose_cov : dict, optional
        Covariance (6, 6) of each camera's ``(rvec, t)``, see :func:`estimate_offset`.

    Returns
    -------
    (Rig, list of PairOffset)
        The rig with new offsets, and one estimate per non-reference camera.
    """
    if len(rig) < 2:
        raise ValueError("time offsets need a rig of at least two cameras")
    reference = reference if reference is not None else rig.names[0]
    if reference not in rig.names:
        raise ValueError(f"reference camera {reference!r} is not in the rig ({', '.join(rig.names)})")
    if not (math.isfinite(max_offset) and max_offset > 0):
        raise ValueError(f"max_offset must be > 0 s, got {max_offset}")
    tracks = image_tracks(rig, measurements)
    results = [estimate_offset(rig, tracks, name, reference=reference, max_offset=max_offset,
                               pose_cov=pose_cov) for name in rig.names if name != reference]
    new = {r.camera: r.time_offset for r in results}
    cams = tuple(c.with_(time_offset=new.get(c.name, c.time_offset)) for c in rig)
    return Rig(cams, base_dir=rig.base_dir), results
