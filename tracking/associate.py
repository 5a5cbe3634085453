"""Association of per-frame blobs into one disc track per camera, gated by a pixel Kalman filter.

Each camera is tracked in the image with a constant-acceleration Kalman filter (filterpy) on
``(u, v)``. Search mode (no lock): coarse whole-frame search; every blob of disc-like shape
starts or extends a hypothesis; a hypothesis with 3 consecutive gated hits that moves at least
``MIN_SPEED_PX`` per frame is confirmed (the fastest, if several).
Locked mode: detection runs at full resolution only in a region of interest around the
prediction; a blob is accepted if its Mahalanobis distance ``d^2 = r^T S^-1 r`` is inside the
gate (chi-square, 2 dof) and its size agrees with the track's. A lock is dropped after
``max_misses`` frames without an accepted blob (the disc left the view): a gap.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field

import numpy as np
from filterpy.kalman import KalmanFilter

from .detect import BackgroundModel, Blob, coarse_candidates, measure_blobs
from .motion import transition_ca

GATE_CHI2 = 16.0  # 2-dof chi-square at p = 3.4e-4
MIN_SPEED_PX = 0.75  # px / frame a candidate must move to be confirmed as the disc


@functools.lru_cache(maxsize=64)
def _transition(dt: float, q_px: float) -> tuple[np.ndarray, np.ndarray]:
    """Constant-acceleration ``F`` and white-jerk ``Q`` over ``dt`` (s) for state u v du dv ddu ddv
    (:func:`tracking.motion.transition_ca` with 2 axes; cached: at a fixed frame rate every step
    has the same ``dt``; read-only arrays)."""
    F, Q1 = transition_ca(np.array([dt]), axes=2)
    F, Q = F[0], Q1[0] * q_px
    F.setflags(write=False)
    Q.setflags(write=False)
    return F, Q


@dataclass
class Detection:
    """One accepted disc detection: camera frame index, time (s) and the blob (px)."""

    frame: int
    t: float
    blob: Blob


class _Hypothesis:
    """A pixel-space constant-acceleration Kalman filter with its accepted detections."""

    def __init__(self, det: Detection, *, sigma_px: float, q_px: float) -> None:
        kf = KalmanFilter(dim_x=6, dim_z=2)
        # state u v du dv ddu ddv
        kf.x = np.array([det.blob.u, det.blob.v, 0.0, 0.0, 0.0, 0.0])
        big = max(det.blob.major, 10.0)
        kf.P = np.diag([sigma_px**2, sigma_px**2, (300 * big) ** 2, (300 * big) ** 2,
                        (3000 * big) ** 2, (3000 * big) ** 2])
        kf.H = np.zeros((2, 6))
        kf.H[0, 0] = kf.H[1, 1] = 1.0
        kf.R = np.eye(2) * sigma_px**2
        self.kf, self.q_px = kf, q_px
        self.dets = [det]
        self.t = det.t
        self.misses = 0
        self.majors = [det.blob.major]

    def predict(self, t: float) -> None:
        dt = t - self.t
        if dt <= 0:
            return
        self.kf.F, self.kf.Q = _transition(dt, self.q_px)
        self.kf.predict()
        self.t = t

    @property
    def major(self) -> float:
        """Median of the last 9 accepted major axes, px (nan if any is nan)."""
        recent = self.majors[-9:]
        if any(m != m for m in recent):
            return float("nan")
        s, n = sorted(recent), len(recent)
        return float(s[n // 2] if n % 2 else 0.5 * (s[n // 2 - 1] + s[n // 2]))

    def innovation(self, blob: Blob) -> float:
        r = np.array([blob.u, blob.v]) - self.kf.x[:2]
        S = self.kf.P[:2, :2] + self.kf.R
        return float(r @ np.linalg.solve(S, r))

    def gate_radius(self) -> float:
        S = self.kf.P[:2, :2] + self.kf.R
        return math.sqrt(GATE_CHI2 * float(np.max(np.linalg.eigvalsh(S))))

    def accept(self, det: Detection) -> None:
        self.kf.update(np.array([det.blob.u, det.blob.v]))
        self.dets.append(det)
        self.majors.append(det.blob.major)
        self.misses = 0

    def speed(self) -> float:
        """Mean image displacement per frame over the accepted detections, px."""
        a, b = self.dets[0], self.dets[-1]
        frames = max(1, b.frame - a.frame)
        return math.hypot(b.blob.u - a.blob.u, b.blob.v - a.blob.v) / frames

    def size_ok(self, blob: Blob) -> bool:
        """The blob's major axis is within a factor e^0.45 of the track's recent median.

        A degenerate (zero or non-finite) size on either side never matches, and never raises.
        """
        ref, major = self.major, blob.major
        if not (math.isfinite(ref) and math.isfinite(major) and ref > 0 and major > 0):
            return False
        return abs(math.log(major / ref)) < 0.45


@dataclass
class CameraTrack:
    """Result of tracking the disc in one camera's video."""

    camera: str
    detections: list[Detection] = field(default_factory=list)
    frames_read: int = 0
    gaps: list[dict] = field(default_factory=list)
    rejected_blobs: int = 0


class DiscAssociator:
    """Feed frames in time order; collects the disc's detections for one camera.

    Parameters
    ----------
    camera_name : str
    size_range : (float, float)
        Plausible full major axis of the disc, px (from the rig and a range of distances).
    sigma_px, q_px : float
        Pixel noise (px) and white-jerk spectral density (px^2/s^5) of the gating filter.
    max_misses : int
        Frames without a gated blob after which the lock is dropped.
    """

    def __init__(self, camera_name: str, *, size_range: tuple[float, float] = (4.0, 1e9),
                 sigma_px: float = 1.0, q_px: float = 1e7, max_misses: int = 6) -> None:
        self.result = CameraTrack(camera=camera_name)
        self.size_range = size_range
        self.sigma_px, self.q_px, self.max_misses = sigma_px, q_px, max_misses
        self.locked: _Hypothesis | None = None
        self.tentative: list[_Hypothesis] = []
        self._last_frame: tuple[int, float] | None = None
        self._gap_start: tuple[int, float] | None = None

    # ------------------------------------------------------------------ per frame
    def process(self, index: int, t: float, image: np.ndarray, bg: BackgroundModel) -> None:
        """Detect and associate in one frame (``t`` flight time, s)."""
        self.result.frames_read += 1
        if self.locked is not None:
            self._process_locked(index, t, image, bg)
        else:
            self._process_search(index, t, image, bg)
        self._last_frame = (index, t)

    def _blobs(self, image: np.ndarray, bg: BackgroundModel, box) -> list[Blob]:
        lo, hi = self.size_range
        blobs = measure_blobs(image, bg, box, min_major=lo, max_major=hi)
        good = [b for b in blobs if not b.touches_border]
        self.result.rejected_blobs += len(blobs) - len(good)
        return good

    def _process_locked(self, index: int, t: float, image: np.ndarray, bg: BackgroundModel) -> None:
        h = self.locked
        h.predict(t)
        u, v = h.kf.x[:2]
        half = h.gate_radius() + 0.75 * h.major + 6.0
        box = (u - half, v - half, u + half, v + half)
        best, best_d2 = None, GATE_CHI2
        for b in self._blobs(image, bg, box):
            d2 = h.innovation(b)
            if d2 < best_d2 and h.size_ok(b):
                best, best_d2 = b, d2
            else:
                self.result.rejected_blobs += 1
        if best is not None:
            if h.misses and self._gap_start is not None:
                self._close_gap(index, t)
            h.accept(Detection(index, t, best))
            self.result.detections.append(h.dets[-1])
            return
        if h.misses == 0:
            self._gap_start = self._last_frame or (index, t)
        h.misses += 1
        if h.misses >= self.max_misses:
            self.locked = None  # lost; gap stays open until re-acquisition or end
            self.tentative = []

    def _process_search(self, index: int, t: float, image: np.ndarray, bg: BackgroundModel) -> None:
        blobs: list[Blob] = []
        for box in coarse_candidates(image, bg):
            blobs.extend(self._blobs(image, bg, box))
        used: set[int] = set()
        for h in self.tentative:
            h.predict(t)
            cand = [(h.innovation(b), i) for i, b in enumerate(blobs)
                    if i not in used and h.size_ok(b)]
            cand = [c for c in cand if c[0] < GATE_CHI2 or len(h.dets) == 1]
            if len(h.dets) == 1:  # second point: any plausible displacement (< 3 majors / frame)
                cand = [c for c in cand if math.hypot(blobs[c[1]].u - h.kf.x[0],
                                                      blobs[c[1]].v - h.kf.x[1]) < 3 * h.major + 10]
            if cand:
                _, i = min(cand)
                used.add(i)
                h.accept(Detection(index, t, blobs[i]))
            else:
                h.misses += 1
        self.tentative = [h for h in self.tentative if h.misses == 0]
        for i, b in enumerate(blobs):
            if i not in used and len(self.tentative) < 8:
                self.tentative.append(_Hypothesis(Detection(index, t, b), sigma_px=self.sigma_px,
                                                  q_px=self.q_px))
        # a flying disc moves: a blob that stays put (a person's limb, a flag, a ghost of the
        # background) is not confirmed; among the moving ones the fastest wins
        confirmed = [h for h in self.tentative if len(h.dets) >= 3 and h.speed() >= MIN_SPEED_PX]
        if confirmed:
            h = max(confirmed, key=lambda h: h.speed())
            self.locked, self.tentative = h, []
            if self._gap_start is not None:
                self._close_gap(h.dets[0].frame, h.dets[0].t)
            self.result.detections.extend(h.dets)

    def _close_gap(self, index: int, t: float) -> None:
        f0, t0 = self._gap_start
        if index - f0 > 1:
            self.result.gaps.append({"camera": self.result.camera, "from_frame": int(f0),
                                     "to_frame": int(index), "from_t": float(t0), "to_t": float(t),
                                     "missing_frames": int(index - f0 - 1)})
        self._gap_start = None

    def finish(self) -> CameraTrack:
        """Close an open gap at the end of the clip and return the camera's track."""
        if self._gap_start is not None and self._last_frame is not None:
            f0, t0 = self._gap_start
            f1, t1 = self._last_frame
            if f1 > f0:
                self.result.gaps.append({"camera": self.result.camera, "from_frame": int(f0),
                                         "to_frame": None, "from_t": float(t0), "to_t": None,
                                         "missing_frames": int(f1 - f0), "at_end": True})
        elif not self.result.detections and self._last_frame is not None:
            pass
        self.result.detections.sort(key=lambda d: d.frame)
        return self.result
