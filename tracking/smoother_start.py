"""The smoother's rough start (:class:`RoughStart`): a quadratic in time fitted to the first
consistent raw 3D points, the diffuse prior the filter starts from.

Each point is the DLT of the cameras seeing the disc at one time (or, with one camera, the range
from the apparent size), refined on the full camera model; points that reproject worse than
:data:`START_RMS_PX` are skipped while others meet it, and the quadratic's iterative outlier
rejection keeps the consistent ones.
"""

from __future__ import annotations

import numpy as np

from . import fast_points
from .triangulate import (
    Observation,
    measurement_function,
    measurement_vector,
    mono_from_size,
    refine_point,
    triangulate_dlt,
)

START_RMS_PX = 3.0  # largest reprojection RMS of a point of the rough start (px), if any meet it


class NoConsistentViewsError(ValueError):
    """No time where two cameras' measurements agree on a point (and no single camera's size)."""


class RoughStart:
    """The rough start of :class:`tracking.smoother.TrackSmoother` (a mixin: it uses the
    smoother's ``cameras, groups, t, n, use_size, diameter``, its compiled inputs ``_gstart,
    _obs_*, _cam`` and :meth:`frame_interval`)."""

    def _quick_point(self, g: list[Observation], *, max_rms_px: float = np.inf) -> np.ndarray | None:
        """DLT (>= 2 cameras) or pinhole range from size (1 camera), refined on the full model.

        Returns None if the refined point reprojects worse than ``max_rms_px`` (inconsistent views).
        """
        X0 = self._start_point(g)
        if X0 is None:
            return None
        h = measurement_function(self.cameras, g, use_size=self.use_size, diameter=self.diameter)
        z, _ = measurement_vector(g, use_size=self.use_size)
        try:
            X, _, chi = refine_point(h, z, np.ones_like(z), X0, iterations=8)
        except np.linalg.LinAlgError:
            return None
        if not np.all(np.isfinite(X)) or np.sqrt(chi / len(z)) > max_rms_px:
            return None
        return X

    def _start_point(self, g: list[Observation]) -> np.ndarray | None:
        """The DLT (>= 2 cameras) or size-range (1 camera) start of :meth:`_quick_point`."""
        o = g[0]
        if len(g) >= 2:
            return triangulate_dlt(self.cameras, g)
        if self.use_size and np.isfinite(o.major) and o.major > 0:
            return mono_from_size(self.cameras[o.camera], o, self.diameter)
        return None

    def _quick_points(self, *, max_rms_px: float, count: int, chunk: int = 32
                      ) -> tuple[list[float], list[np.ndarray]]:
        """:meth:`_quick_point` of the groups in time order until ``count`` succeed: (times, points).

        The refinement is compiled (:func:`fast_points.raw_points` with unit weights and 8
        iterations, the computation of :func:`refine_point`), a chunk of groups at a time.
        """
        ts: list[float] = []
        ps: list[np.ndarray] = []
        ng = len(self.groups)
        every = np.ones(len(self._obs_cam), np.bool_)
        c = self._cam
        for a in range(0, ng, chunk):
            X0s = np.full((ng, 3), np.nan)
            for k in range(a, min(a + chunk, ng)):
                X0 = self._start_point(self.groups[k])
                if X0 is not None:
                    X0s[k] = X0
            X, _, chi, ok = fast_points.raw_points(
                X0s, self._gstart, every, self._obs_cam, self._obs_z, self._obs_dir, self._obs_size,
                np.ones(2 * len(self.cameras)), 1.0, float(self.diameter), c["R"], c["t"], c["intr"],
                c["dist"], c["Rown"], c["centre"], 8)
            for k in range(a, min(a + chunk, ng)):
                m = 2 * len(self.groups[k]) + int(np.sum(self._obs_size[self._gstart[k]:self._gstart[k + 1]]))
                if ok[k] and np.sqrt(chi[k] / m) <= max_rms_px:
                    ts.append(self.groups[k][0].t)
                    ps.append(X[k])
                    if len(ts) >= count:
                        return ts, ps
        return ts, ps

    def _initial_state(self) -> tuple[np.ndarray, np.ndarray]:
        """Rough start: a quadratic fitted to the first consistent raw points (outliers removed)."""
        for max_rms in (START_RMS_PX, np.inf):
            # np.inf: no point reprojects within START_RMS_PX (a rig far off); start from
            # every point, the quadratic's outlier rejection below keeps the consistent ones
            ts, ps = self._quick_points(max_rms_px=max_rms, count=15)
            if len(ts) < 5 and len(self.cameras) > 1:
                # unsynchronised cameras: pair each observation with the nearest-in-time one
                # of another camera (within 1.5 frame intervals) for this rough start only
                ts, ps = self._paired_start(max_rms_px=max_rms)
            if len(ts) >= 5:
                break
        if len(ts) < 1:
            raise NoConsistentViewsError(
                "3D recovery needs two cameras seeing the disc at the same time "
                "(consistently), or one camera with the disc's apparent size")
        ts, ps = np.asarray(ts) - self.t[0], np.asarray(ps)
        x0 = np.zeros(self.n)
        if len(ts) >= 5:
            keep = np.ones(len(ts), bool)
            A = np.column_stack([np.ones_like(ts), ts, ts * ts / 2])
            for _ in range(3):  # iteratively drop points far from the fit (another object)
                coef, *_ = np.linalg.lstsq(A[keep], ps[keep], rcond=None)
                r = np.linalg.norm(A @ coef - ps, axis=1)
                new = r <= max(3.0 * np.median(r[keep]), 0.02)
                if new.sum() < 4 or np.array_equal(new, keep):
                    break
                keep = new
            x0[0:3], x0[3:6], x0[6:9] = coef[0], coef[1], coef[2]
            spread = float(np.sqrt(np.mean(r[keep] ** 2))) + 0.05
        else:
            x0[0:3] = ps[0]
            spread = 0.5
        # diffuse prior around the rough start (the data dominate after a few frames)
        P0 = np.zeros((self.n, self.n))
        P0[:9, :9] = np.diag([(3 * spread) ** 2] * 3 + [5.0**2] * 3 + [20.0**2] * 3)
        return x0, P0

    def _paired_start(self, *, max_rms_px: float) -> tuple[list[float], list[np.ndarray]]:
        obs = [o for g in self.groups for o in g]
        dt = self.frame_interval()
        tol = 1.5 * max(dt, 1e-6) * len(self.cameras)
        ts, ps = [], []
        for i, o in enumerate(obs):
            others = [p for p in obs[i + 1:i + 8] if p.camera != o.camera and abs(p.t - o.t) <= tol]
            if not others:
                continue
            q = min(others, key=lambda p: abs(p.t - o.t))
            X = self._quick_point([o, q], max_rms_px=max_rms_px)
            if X is not None:
                ts.append(0.5 * (o.t + q.t))
                ps.append(X)
            if len(ts) >= 15:
                break
        return ts, ps
