"""One disc hypothesis in one camera's image: a pixel-space constant-acceleration Kalman
filter (filterpy) on ``(u, v)`` with its accepted detections, and the tests that confirm it as
a flying disc or keep it (:mod:`tracking.associate`).

Pixel convention: OpenCV, pixel ``(u, v)`` is the centre of column ``u``, row ``v``; times in s.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np
from filterpy.kalman import KalmanFilter

from .detect import Blob
from .motion import transition_ca

GATE_CHI2 = 16.0  # 2-dof chi-square at p = 3.4e-4
CONFIRM_HITS = 5  # detections of a hypothesis before it is confirmed
FLYING_WINDOW = 2 * CONFIRM_HITS  # locked detections over which the lock must still fly
MIN_SPEED_PX = 0.75  # px / frame a candidate must move to be confirmed as the disc
MAX_TURN_COS = 0.5  # cos(60 deg): a confirmed hypothesis turns less than this between steps
SIZE_TOL = 0.45  # |log(major / track's major)| accepted
KEY_DETECTIONS = 5  # detections whose median own colour is the colour key
CHROMA_TOL = 24.0  # DN: a blob's chroma this far from the disc's learned chroma is not the disc


@functools.lru_cache(maxsize=64)
def transition(dt: float, q_px: float) -> tuple[np.ndarray, np.ndarray]:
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
    """One accepted disc detection: camera frame index, time (s), the blob (px) and the
    tracklet (confirmation) it belongs to."""

    frame: int
    t: float
    blob: Blob
    tracklet: int = 0


def median(values: list[float]) -> float:
    """The median of a short list of floats (the mean of the two middle ones for an even count)."""
    s, n = sorted(values), len(values)
    return float(s[n // 2] if n % 2 else 0.5 * (s[n // 2 - 1] + s[n // 2]))


class Hypothesis:
    """A pixel-space constant-acceleration Kalman filter with its accepted detections."""

    def __init__(self, det: Detection, *, sigma_px: float, q_px: float) -> None:
        kf = KalmanFilter(dim_x=6, dim_z=2)
        # state u v du dv ddu ddv
        kf.x = np.array([det.blob.u, det.blob.v, 0.0, 0.0, 0.0, 0.0])
        big = max(det.blob.major, 10.0)
        self.sigma0 = sigma_px
        sigma = self._sigma(det.blob.major)
        kf.P = np.diag([sigma**2, sigma**2, (300 * big) ** 2, (300 * big) ** 2,
                        (3000 * big) ** 2, (3000 * big) ** 2])
        kf.H = np.zeros((2, 6))
        kf.H[0, 0] = kf.H[1, 1] = 1.0
        kf.R = np.eye(2) * sigma**2
        self.kf, self.q_px = kf, q_px
        self.dets = [det]
        self.t = det.t
        self.misses = 0
        self.majors = [det.blob.major]
        self.manoeuvres: list[int] = []  # frames (about) of wide-gate updates

    @classmethod
    def through(cls, dets: list[Detection], *, step: int, sigma_px: float, q_px: float
                ) -> Hypothesis:
        """A filter run through ``dets`` in the order given, in the time ``step * t`` (s):
        ``step`` -1 with ``dets`` latest first follows them backwards in time (the
        constant-acceleration model with white jerk reversed in time is the same model), +1
        with them in time order forwards. Its detections carry the times ``step * t``."""
        run = [Detection(d.frame, step * d.t, d.blob) for d in dets]
        h = cls(run[0], sigma_px=sigma_px, q_px=q_px)
        for d in run[1:]:
            h.predict(d.t)
            h.accept(d)
        return h

    def _sigma(self, major: float) -> float:
        return max(self.sigma0, 0.03 * major) if math.isfinite(major) else self.sigma0

    def predict(self, t: float) -> None:
        dt = t - self.t
        if dt <= 0:
            return
        self.kf.F, self.kf.Q = transition(dt, self.q_px)
        self.kf.predict()
        self.t = t

    @property
    def major(self) -> float:
        """Median of the last 9 accepted major axes, px (nan if any is nan)."""
        recent = self.majors[-9:]
        if any(m != m for m in recent):
            return float("nan")
        return median(recent)

    def innovation(self, blob: Blob) -> float:
        r = np.array([blob.u, blob.v]) - self.kf.x[:2]
        S = self.kf.P[:2, :2] + self.kf.R
        return float(r @ np.linalg.solve(S, r))

    def gate_radius(self) -> float:
        S = self.kf.P[:2, :2] + self.kf.R
        return math.sqrt(GATE_CHI2 * float(np.max(np.linalg.eigvalsh(S))))

    def still_flying(self, min_rel_speed: float) -> bool:
        """Over the last :data:`FLYING_WINDOW` detections: fast for its size (a quarter of the
        confirmation's :func:`min_relative_speed`, ~2.6 of its lengths per second: a disc
        flying along the line of sight of a camera far behind or ahead of it moves that slowly
        in its image, a hand at rest slower) with at most two manoeuvres."""
        recent = self.dets[-FLYING_WINDOW:]
        if len(recent) < FLYING_WINDOW:
            return True
        a, b = recent[0], recent[-1]
        speed = math.hypot(b.blob.u - a.blob.u, b.blob.v - a.blob.v) / max(b.t - a.t, 1e-9)
        fast = speed >= 0.25 * min_rel_speed * self.major if self.major > 0 else True
        return fast and sum(1 for f in self.manoeuvres if f >= a.frame) <= 2

    def manoeuvre(self) -> None:
        """Forget the velocity and acceleration estimates' confidence (``P``'s motion block
        widened) before an update far outside the gate."""
        self.manoeuvres.append(self.dets[-1].frame + 1)
        big = max(self.major, 10.0) if math.isfinite(self.major) else 10.0
        self.kf.P[2:, :] = 0.0
        self.kf.P[:, 2:] = 0.0
        self.kf.P[2:, 2:] = np.diag([(30 * big) ** 2] * 2 + [(300 * big) ** 2] * 2)

    def accept(self, det: Detection) -> None:
        self.kf.R = np.eye(2) * self._sigma(self.major) ** 2
        self.kf.update(np.array([det.blob.u, det.blob.v]))
        self.dets.append(det)
        self.majors.append(det.blob.major)
        self.misses = 0

    def speed(self) -> float:
        """Slowest image displacement per frame between consecutive detections, px: a flying
        disc moves in every frame, a ghost or a limb that stops does not."""
        return min(math.hypot(b.blob.u - a.blob.u, b.blob.v - a.blob.v) / max(1, b.frame - a.frame)
                   for a, b in zip(self.dets[:-1], self.dets[1:], strict=True))

    def viable(self, min_rel_speed: float) -> bool:
        """Whether this hypothesis can still be confirmed (:meth:`speed`, :meth:`straight` are
        over every step, so one failing step fails them for good): its last step moved at least
        :data:`MIN_SPEED_PX` per frame and turned by less than 60 degrees from the one before,
        and from three detections on it is at least half as fast for its size as the
        confirmation asks."""
        if len(self.dets) < 2:
            return True
        a, b = self.dets[-2], self.dets[-1]
        step = (b.blob.u - a.blob.u, b.blob.v - a.blob.v)
        if math.hypot(*step) / max(1, b.frame - a.frame) < MIN_SPEED_PX:
            return False
        if len(self.dets) < 3:
            return True
        z = self.dets[-3]
        prev = (a.blob.u - z.blob.u, a.blob.v - z.blob.v)
        if not prev[0] * step[0] + prev[1] * step[1] > MAX_TURN_COS * math.hypot(*prev) * math.hypot(*step):
            return False
        return self.relative_speed() >= 0.5 * min_rel_speed

    def relative_speed(self) -> float:
        """Mean image speed over the detections in blob lengths (median major) per second."""
        a, b = self.dets[0], self.dets[-1]
        if not (b.t > a.t and self.major > 0):
            return 0.0
        return math.hypot(b.blob.u - a.blob.u, b.blob.v - a.blob.v) / (b.t - a.t) / self.major

    def straight(self) -> bool:
        """Each displacement between consecutive detections turns by less than 60 degrees
        from the one before: a flight goes one way, a flickering speck or a swinging limb
        turns back."""
        steps = [(b.blob.u - a.blob.u, b.blob.v - a.blob.v)
                 for a, b in zip(self.dets[:-1], self.dets[1:], strict=True)]
        return all(p[0] * q[0] + p[1] * q[1] > MAX_TURN_COS * math.hypot(*p) * math.hypot(*q)
                   for p, q in zip(steps[:-1], steps[1:], strict=True))

    def score(self) -> float:
        """Median contrast (DN) x sqrt(median coverage area, px^2) of the detections."""
        c = median([d.blob.contrast for d in self.dets if math.isfinite(d.blob.contrast)] or [1.0])
        return c * math.sqrt(max(median([d.blob.area for d in self.dets]), 0.0))

    def size_ok(self, blob: Blob, *, tol: float = SIZE_TOL) -> bool:
        """The blob's major axis is within a factor ``e^tol`` of the track's recent median,
        and its area within ``e^(2 tol)`` of theirs (a thin edge nearby is not the disc seen
        open).

        A degenerate (zero or non-finite) size on either side never matches, and never raises.
        """
        ref, major = self.major, blob.major
        if not (math.isfinite(ref) and math.isfinite(major) and ref > 0 and major > 0):
            return False
        area = median([d.blob.area for d in self.dets[-9:]])
        if not (area > 0 and blob.area > 0):
            return False
        return abs(math.log(major / ref)) < tol and abs(math.log(blob.area / area)) < 2 * tol

    def chroma(self) -> tuple[float, float, float, float] | None:
        """The colour key ``(Y, U, V, CHROMA_TOL)``, DN: per channel the median of the last
        :data:`KEY_DETECTIONS` detections' ``key_colour`` (their most coloured pixels: the
        disc's own colour, not its edge's mix with the background); None without colour."""
        recent = [d.blob.key_colour for d in self.dets[-KEY_DETECTIONS:] if len(d.blob.key_colour) == 3]
        if not recent:
            return None
        return (*(median([c[k] for c in recent]) for k in range(3)), CHROMA_TOL)

    def colour_ok(self, blob: Blob) -> bool:
        """The blob's chroma is within :data:`CHROMA_TOL` of the median of the last 3
        detections' (a disc's colour changes slowly as it turns and the light changes; a
        person's shirt beside it is another colour at once). True without colour."""
        recent = [d.blob.colour for d in self.dets[-3:] if len(d.blob.colour) == 3]
        if len(blob.colour) < 3 or not recent:
            return True
        cu, cv = median([c[1] for c in recent]), median([c[2] for c in recent])
        return math.hypot(blob.colour[1] - cu, blob.colour[2] - cv) < CHROMA_TOL
