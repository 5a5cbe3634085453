"""Fusion of pixel measurements into a smoothed 3D track: UKF update, linear CA predict, RTS.

State ``s = (x, y, z, vx, vy, vz, ax, ay, az)`` (world, m, m/s, m/s^2). Process model: constant
acceleration driven by white jerk of spectral density ``q`` (m^2/s^5) per axis,

    s_{k+1} = F(dt) s_k + w,  F = [[I, dt I, dt^2/2 I], [0, I, dt I], [0, 0, I]],
    Q(dt) = q [[dt^5/20, dt^4/8, dt^3/6], [dt^4/8, dt^3/3, dt^2/2], [dt^3/6, dt^2/2, dt]] (x) I,

so missing frames (a longer ``dt``) widen the covariance. Measurement update: the unscented
transform of the position marginal through :meth:`Camera.project` (every camera seeing the disc
at that time stacked; for a single camera also the apparent major axis), noise
``R = diag((s_{c,a} sigma_px)^2 ..., sigma_size^2)`` with ``s_{c,a}`` the error scale of camera
``c``'s coordinate ``a`` (:meth:`NoiseModel.scales`); since ``h`` depends on position only, the state
cross-covariance is ``P[:, :3] P33^-1 P_pos,z``. Mono, stereo and unsynchronised cameras use this
one path. Outliers: an innovation with ``d^2 = y^T S^-1 y`` above the chi-square gate
(p = 1e-4) is dropped (per camera if the stacked group fails); the gate's ``S`` is widened by
``GATE_FLOOR_PX^2 I`` (:meth:`TrackSmoother.gate`). ``END_AFTER`` fully rejected times in a row
end the track; where the forward pass ends it, the same gated filter runs backward in time and
its kept set is taken if it follows the same flight further (:meth:`TrackSmoother.backward_gate`).

Detection errors are correlated from frame to frame (the background texture and codec blocks
under the disc change slowly), so each measured quantity carries, besides white noise, a
first-order Gauss-Markov error ``b`` (one per camera axis): state-augmented,
``b_{k+1} = phi b_k + w``, ``phi = exp(-dt/tau)``, ``var w = (s_{c,a} sigma_b)^2 (1 - phi^2)``
(stationary std ``s_{c,a} sigma_b``); the measurement is ``z = h(x) + b + white``. Ignoring this
correlation would make the smoother average errors that do not average out, i.e. overconfident.

Where the rig's calibration is off, each camera coordinate also carries a rig error ``r`` (a
second Gauss-Markov state per camera coordinate, stationary std ``sigma_rig`` px in every camera,
correlation time ``tau_rig`` of 10 frames to 10 clip lengths: it changes only as the disc
crosses the image), ``z = h(x) + b + r + white``; the state then has ``9 + 4 n_cameras``
entries (:meth:`TrackSmoother.state_size`). Its unobserved part (the cameras' disagreement shows
only across the epipolar lines) stays in the smoothed covariance, correlated over the clip.

Noise estimation: ``sigma_px``, ``q``, ``sigma_b``, ``tau`` (at most 3 frame intervals), the size's
and the scales ``s_{c,a}`` (``s_{0,u} = 1``) maximise the innovation
log-likelihood ``sum_k -1/2 (y_k^T S_k^-1 y_k + log det 2 pi S_k)`` over log parameters, each
within a physical range (:mod:`tracking.noise_fit`: quasi-Newton with forward-difference
gradients, each evaluation a compiled filter pass; Nelder-Mead from where it stops if it does not
converge); with two or more cameras the rig error is added where the data need it. Smoothing:
:func:`filterpy.kalman.rts_smoother` (its ``Fs[k]``, ``Qs[k]`` map step ``k`` to ``k+1``) after the
compiled forward pass.

Modules of its parts: the noise model :mod:`tracking.noise_model`, the rough start
:mod:`tracking.smoother_start`, the gate :mod:`tracking.smoother_gate` (the smoother's bases).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from filterpy.kalman import MerweScaledSigmaPoints, rts_smoother
from scipy.stats import chi2

from . import fast_batch, fast_filter, fast_points, noise_fit
from .camera import Camera
from .motion import transition_ca
from .noise_model import NoiseModel
from .smoother_gate import BACKWARD_AGREE, END_AFTER, GATE_FLOOR_PX, GATE_P, Gating
from .smoother_start import NoConsistentViewsError, RoughStart
from .triangulate import Observation, measurement_function, measurement_vector, refine_point

__all__ = ["BACKWARD_AGREE", "END_AFTER", "GATE_FLOOR_PX", "GATE_P", "NoConsistentViewsError",
           "NoiseModel", "SmoothResult", "TrackSmoother", "group_observations", "reprojection_errors"]

_NO_TERMS = np.empty(0)  # fast_filter.forward's per-time terms not wanted


@dataclass
class SmoothResult:
    t: np.ndarray
    states: np.ndarray
    covs: np.ndarray
    noise: NoiseModel
    used: list[list[bool]]
    loglik: float
    raw_t: np.ndarray = field(default_factory=lambda: np.empty(0))
    raw_positions: np.ndarray = field(default_factory=lambda: np.empty((0, 3)))
    raw_cov: np.ndarray = field(default_factory=lambda: np.empty((0, 3, 3)))
    raw_group: np.ndarray = field(default_factory=lambda: np.empty(0, int))


def group_observations(obs: list[Observation], *, tol: float = 1e-6) -> list[list[Observation]]:
    """Group observations taken at the same time (within ``tol`` s), sorted by time."""
    obs = sorted(obs, key=lambda o: (o.t, o.camera))
    groups: list[list[Observation]] = []
    for o in obs:
        if groups and abs(o.t - groups[-1][0].t) <= tol and all(p.camera != o.camera for p in groups[-1]):
            groups[-1].append(o)
        else:
            groups.append([o])
    return groups


class TrackSmoother(RoughStart, Gating):
    """Pixel-measurement fusion for one clip.

    Parameters
    ----------
    cameras : list of Camera
    groups : list of list of Observation
        Measurements grouped by time (see :func:`group_observations`).
    diameter : float
        Disc diameter, m.
    use_size : bool
        Use the apparent major axis (depth from size; needed with a single camera).
    """

    def __init__(self, cameras: list[Camera], groups: list[list[Observation]], *, diameter: float,
                 use_size: bool) -> None:
        if not groups:
            raise ValueError("no measurements to smooth")
        self.cameras, self.groups, self.diameter, self.use_size = cameras, groups, diameter, use_size
        self.t = np.array([g[0].t for g in groups])
        self._points = MerweScaledSigmaPoints(3, alpha=1.0, beta=2.0, kappa=0.0)
        self._h = [[measurement_function(cameras, [o], use_size=use_size, diameter=diameter)
                    for o in g] for g in groups]
        self._z = [[measurement_vector([o], use_size=use_size) for o in g] for g in groups]
        # correlated-error states: (u, v) per camera; rig-error states (the same layout) follow
        # them in passes whose noise has a rig error (NoiseModel.has_rig)
        nc = len(cameras)
        self.nb = 2 * nc
        self.n = 9 + self.nb
        self._bidx = [[self._bias_index(o, self._z[k][i][1]) for i, o in enumerate(g)]
                      for k, g in enumerate(groups)]
        # per-step transition pieces (times are fixed): F(dt) and Q(dt) for q = 1
        dts = np.diff(self.t)
        self._Fca, self._Q1 = transition_ca(dts)
        self._dts = dts
        # sigma points of the 3-D position marginal: x +- sqrt(n + lambda) columns of chol(P33)
        # (filterpy's MerweScaledSigmaPoints layout and weights, alpha = 1, kappa = 0)
        self._spread = np.sqrt(self._points.alpha**2 * (3 + self._points.kappa))
        self._compiled_inputs()
        self.x0, self.P0 = self._initial_state()
        self.passes = 0  # compiled forward passes run so far (noise search and gating)
        self._reversed: TrackSmoother | None = None  # built on first use (time_reversed)

    def _compiled_inputs(self) -> None:
        """Flat arrays of the measurements for :func:`fast_filter.forward` (same data as ``_z``/``_h``)."""
        if len(self.cameras) > 16:
            raise ValueError(f"at most 16 cameras are supported, got {len(self.cameras)}")
        obs = [o for g in self.groups for o in g]
        size = [self.use_size and bool(np.isfinite(o.major)) for o in obs]
        self._gstart = np.cumsum([0] + [len(g) for g in self.groups]).astype(np.int64)
        self._obs_cam = np.array([o.camera for o in obs], dtype=np.int64)
        self._obs_z = np.array([[o.u, o.v, o.major if s else np.nan] for o, s in zip(obs, size, strict=True)],
                               dtype=np.float64).reshape(-1, 3)
        self._obs_dir = np.array([o.direction for o in obs], dtype=np.float64).reshape(-1, 2)
        self._obs_size = np.array(size, dtype=np.bool_)
        self._cam = fast_filter.camera_arrays(self.cameras)
        self._Fs, self._Qs1 = self._Fca, self._Q1
        # gate threshold by innovation dimension m (index m; up to 3 per camera)
        self._chi2 = np.concatenate([[np.inf], chi2.ppf(1 - GATE_P, np.arange(1, 3 * 16 + 1))])

    def _bias_index(self, o: Observation, is_size: np.ndarray) -> np.ndarray:
        return np.asarray([9 + 2 * o.camera, 9 + 2 * o.camera + 1])

    def frame_interval(self) -> float:
        """Median interval between measurement times, s (0.01 for a single time)."""
        return float(np.median(np.diff(self.t))) if len(self.t) > 1 else 0.01

    # ------------------------------------------------------------------ filter
    def _noise_vectors(self, noise: NoiseModel) -> tuple[np.ndarray, np.ndarray]:
        """Per error state (correlated: coordinate i % 2 of camera i // 2; then the rig's, if any):
        stationary std; and the white std of each centre coordinate (same order), then of the
        size (last entry)."""
        scale = noise.scales(len(self.cameras))
        sb = noise.sigma_bias * scale
        if noise.has_rig:
            sb = np.append(sb, np.full(self.nb, noise.sigma_rig))
        return sb, np.append(noise.sigma_px * scale, noise.sigma_size)

    def state_size(self, noise: NoiseModel) -> int:
        """Filter state length for ``noise``: 9 motion, ``2 n_cameras`` correlated-error, and as
        many rig-error states if ``noise.has_rig``."""
        return self.n + (self.nb if noise.has_rig else 0)

    def _start(self, rig: bool) -> tuple[np.ndarray, np.ndarray]:
        """Initial state and covariance, with rig error states if ``rig`` (error states at 0;
        their stationary variances are set by the passes)."""
        n = self.n + (self.nb if rig else 0)
        x0, P0 = np.zeros(n), np.zeros((n, n))
        x0[:self.n], P0[:self.n, :self.n] = self.x0, self.P0
        return x0, P0

    def _FQ(self, k: int, noise: NoiseModel, sb: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Transition and process noise from sample k-1 to k (``sb``: :meth:`_noise_vectors`)."""
        dt = self._dts[k - 1]
        n = self.state_size(noise)
        F = np.eye(n)
        Q = np.zeros((n, n))
        F[:9, :9] = self._Fca[k - 1]
        Q[:9, :9] = noise.q * self._Q1[k - 1]
        phi = np.full(n - 9, np.exp(-dt / noise.tau))
        if noise.has_rig:
            phi[self.nb:] = np.exp(-dt / noise.tau_rig)
        F[9:, 9:] = np.diag(phi)
        Q[9:, 9:] = np.diag(sb**2 * (1 - phi * phi))
        return F, Q

    def _rows(self, k: int, idx: list[int]) -> np.ndarray:
        """Index of each measured value of observations ``idx`` of time ``k`` into the per
        coordinate vectors of :meth:`NoiseModel.scales` (``2 c``: u, ``2 c + 1``: v), extended by
        the size (``-1``)."""
        out = []
        for i in idx:
            c = self.groups[k][i].camera
            out += [2 * c, 2 * c + 1] + [-1] * (len(self._z[k][i][0]) - 2)
        return np.asarray(out, dtype=np.int64)

    def _innovation(self, x: np.ndarray, P: np.ndarray, k: int, idx: list[int], white: np.ndarray):
        """Innovation y, its covariance S and the state cross-covariance for observations idx.

        ``h`` of a centre coordinate is the projection plus its correlated error state and, in
        a layout with rig error states (``x`` longer than :attr:`n`), its rig error state.
        """
        z = np.concatenate([self._z[k][i][0] for i in idx])
        is_size = np.concatenate([self._z[k][i][1] for i in idx])
        bidx = np.concatenate([self._bidx[k][i] for i in idx])
        has_b = ~is_size
        if len(x) > self.n:  # the rig error states, one per centre coordinate after the others
            bidx = np.concatenate([bidx, bidx + self.nb])
            has_b = np.concatenate([has_b, has_b])
        hs = [self._h[k][i] for i in idx]
        P33 = 0.5 * (P[:3, :3] + P[:3, :3].T)
        L = np.linalg.cholesky(P33) * self._spread
        sig = np.vstack([x[:3], x[:3] + L.T, x[:3] - L.T])
        Z = np.hstack([hh(sig) for hh in hs])
        Wm, Wc = self._points.Wm, self._points.Wc
        zhat = Wm @ Z
        rows_b = np.tile(np.arange(len(z)), len(has_b) // len(z))[has_b]  # row of each error state
        np.add.at(zhat, rows_b, x[bidx])
        dZ = Z - Wm @ Z
        Szz = (Wc[:, None] * dZ).T @ dZ  # unscented covariance of h(position)
        Cpz = (Wc[:, None] * (sig - x[:3])).T @ dZ  # (3, m)
        A = np.linalg.solve(P33, Cpz).T  # statistical linearisation of h, (m, 3)
        m = len(z)
        H = np.zeros((m, len(x)))
        H[:, :3] = A
        H[rows_b, bidx] += 1.0
        PHt = P @ H.T
        S = H @ PHt - A @ P33 @ A.T + Szz
        w = white[self._rows(k, idx)]
        S[np.diag_indices(m)] += w * w
        return z - zhat, S, PHt

    def run(self, noise: NoiseModel, *, gate: bool = True, fixed: list[list[bool]] | None = None):
        """One forward pass. Returns (loglik, posteriors Xs, Ps, used-flags per observation)."""
        n = len(self.groups)
        x, P = self._start(noise.has_rig)
        Xs, Ps = np.zeros((n, len(x))), np.zeros((n, len(x), len(x)))
        sb, white = self._noise_vectors(noise)
        P[9:, 9:] = np.diag(sb**2)
        ll = 0.0
        used: list[list[bool]] = []
        ended, run_rejected = False, 0
        for k, g in enumerate(self.groups):
            if k > 0:
                F, Q = self._FQ(k, noise, sb)
                x, P = F @ x, F @ P @ F.T + Q
            if fixed is not None:
                keep = list(fixed[k])
            elif ended:
                keep = [False] * len(g)
            elif gate:
                keep = self._gate(x, P, k, white)
                # END_AFTER measurement times in a row all rejected: the disc stopped following
                # the flight model (landing) or the detections switched to another object; the
                # track ends at the last kept measurement and the rest is dropped
                run_rejected = 0 if any(keep) else run_rejected + 1
                ended = run_rejected >= END_AFTER
            else:
                keep = [True] * len(g)
            idx = [i for i, kk in enumerate(keep) if kk]
            if idx:
                y, S, PHt = self._innovation(x, P, k, idx, white)
                if not np.all(np.isfinite(y)) or not np.all(np.isfinite(S)):
                    keep = [False] * len(g)
                else:
                    sign, logdet = np.linalg.slogdet(S)
                    if sign <= 0:
                        return -np.inf, Xs, Ps, used + [keep] * (n - k)
                    Sinv = np.linalg.inv(S)
                    ll += -0.5 * (y @ Sinv @ y + logdet + len(y) * np.log(2 * np.pi))
                    K = PHt @ Sinv
                    x = x + K @ y
                    P = P - K @ S @ K.T
                    P = 0.5 * (P + P.T)
            Xs[k], Ps[k] = x, P
            used.append(keep)
        return ll, Xs, Ps, used

    def run_fast(self, noise: NoiseModel, *, gate: bool = True, fixed: list[list[bool]] | None = None,
                 states: bool = True):
        """:meth:`run` compiled (:func:`fast_filter.forward`): the same filter, same returns.

        With ``states=False`` only the log-likelihood and the used flags are meaningful (the
        per-step posteriors are not stored; for the likelihood search).
        """
        mode = 2 if fixed is not None else 0 if gate else 1
        return self._run_flat(noise, mode, self._flatten(fixed), states)

    def _flatten(self, fixed: list[list[bool]] | None) -> np.ndarray:
        """Kept flags per observation (group order) as one bool array (all False if None)."""
        if fixed is None:
            return np.zeros(len(self._obs_cam), np.bool_)
        return np.fromiter((u for f in fixed for u in f), dtype=np.bool_, count=len(self._obs_cam))

    def _run_flat(self, noise: NoiseModel, mode: int, flat: np.ndarray, states: bool):
        c = self._cam
        self.passes += 1
        sigma_size = noise.sigma_size if self.use_size else np.nan
        x0, P0 = self._start(noise.has_rig)
        ll, Xs, Ps, used, _ = fast_filter.forward(
            x0, P0, self._Fs, self._Qs1, self._dts, float(noise.q), float(noise.tau),
            float(noise.sigma_bias), float(noise.sigma_px), float(sigma_size),
            noise.scales(len(self.cameras)), float(noise.sigma_rig), float(noise.tau_rig),
            self._gstart,
            self._obs_cam, self._obs_z, self._obs_dir, self._obs_size, float(self.diameter),
            c["R"], c["t"], c["intr"], c["dist"], c["Rown"], c["centre"], self._points.Wm,
            self._points.Wc, float(self._spread), mode, flat, self._chi2, GATE_FLOOR_PX, END_AFTER,
            states, _NO_TERMS)
        ul = used.tolist()
        return ll, Xs, Ps, [ul[a:b] for a, b in zip(self._gstart[:-1], self._gstart[1:], strict=True)]

    # ------------------------------------------------------------------ noise estimation
    def _pack(self, noise: NoiseModel) -> np.ndarray:
        """Log noise parameters: ``sigma_px, q, sigma_bias, tau[, sigma_size]``, then the scale of
        each image coordinate of each camera after camera 0's u (:meth:`NoiseModel.scales`),
        then, with a rig error, ``sigma_rig, tau_rig`` (:meth:`rig_indices`)."""
        th = [noise.sigma_px, noise.q, noise.sigma_bias, noise.tau]
        if self.use_size:
            th += [noise.sigma_size]
        th += list(noise.scales(len(self.cameras))[1:])
        if noise.has_rig:
            th += [noise.sigma_rig, noise.tau_rig]
        return np.log(th)

    def scale_indices(self) -> list[int]:
        """Positions of the axis scales in :meth:`_pack`'s vector."""
        a = 5 if self.use_size else 4
        return list(range(a, a + 2 * len(self.cameras) - 1))

    def rig_indices(self) -> list[int]:
        """Positions of ``sigma_rig, tau_rig`` in :meth:`_pack`'s vector of a rig error model."""
        a = self.scale_indices()[-1] + 1
        return [a, a + 1]

    def _unpack(self, theta: np.ndarray) -> NoiseModel:
        e = np.exp(theta)
        rig = len(theta) > self.rig_indices()[0]
        return NoiseModel(e[0], e[1], e[2], e[3], e[4] if self.use_size else float("nan"),
                          tuple(float(v) for v in e[self.scale_indices()]),
                          *(e[self.rig_indices()] if rig else ()))

    def estimate_noise(self, *, initial: NoiseModel | None = None, max_rounds: int = 2
                       ) -> tuple[NoiseModel, list[list[bool]]]:
        """Maximum-likelihood noise (innovation likelihood) with outliers gated out, and the kept
        flags (:func:`noise_fit.estimate_noise`)."""
        return noise_fit.estimate_noise(self, initial=initial, max_rounds=max_rounds)

    def _loglik_many(self, thetas: np.ndarray, flat: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Log-likelihoods (k,) and their per-time terms (k, groups) of the fixed-kept-set pass
        at each row of log parameters ``thetas`` (:meth:`_pack` order; one compiled call,
        :func:`fast_batch.forward_many`)."""
        e = np.exp(thetas)
        params = np.ones((len(thetas), 7 + 2 * len(self.cameras)))
        # forward_many's column order: q, tau, sigma_bias, sigma_px, sigma_size, sigma_rig,
        # tau_rig, then NoiseModel.scales (column 7, camera 0's u, is 1)
        params[:, 0], params[:, 1], params[:, 2], params[:, 3] = e[:, 1], e[:, 3], e[:, 2], e[:, 0]
        params[:, 4] = e[:, 4] if self.use_size else np.nan
        params[:, 8:] = e[:, self.scale_indices()]
        rig = thetas.shape[1] > self.rig_indices()[0]
        params[:, 5:7] = e[:, self.rig_indices()] if rig else (0.0, np.inf)
        x0, P0 = self._start(rig)
        c = self._cam
        return fast_batch.forward_many(
            params, x0, P0, self._Fs, self._Qs1, self._dts, self._gstart, self._obs_cam,
            self._obs_z, self._obs_dir, self._obs_size, float(self.diameter), c["R"], c["t"],
            c["intr"], c["dist"], c["Rown"], c["centre"], self._points.Wm, self._points.Wc,
            float(self._spread), flat, self._chi2, END_AFTER)

    # ------------------------------------------------------------------ smoothing
    def smooth(self, noise: NoiseModel, used: list[list[bool]]) -> SmoothResult:
        """Forward filter with the given kept set, then RTS smoothing; plus raw 3D points.

        The forward pass is the compiled one (:meth:`run_fast`, the same filter as :meth:`run`).
        Raw points: per-time weighted least squares on the kept measurements, each with its
        marginal noise (white and correlated parts: ``sigma_px^2 + sigma_bias^2``); their errors
        are correlated in time as :meth:`NoiseModel.raw_correlation` states. Gauss-Newton from the
        smoothed position (close to the weighted least-squares point, so few iterations; the
        converged point does not depend on the start), compiled (:func:`fast_points.raw_points`,
        the same computation as :meth:`raw_point`); from the DLT / size start where the smoothed
        one is not finite.
        """
        ll, Xs, Ps, used = self.run_fast(noise, gate=False, fixed=used)
        n = len(self.groups)
        sb, _ = self._noise_vectors(noise)
        FQ = [self._FQ(k, noise, sb) for k in range(1, n)]
        ns = self.state_size(noise)
        Fs = [f for f, _ in FQ] + [np.eye(ns)]
        Qs = [q for _, q in FQ] + [np.zeros((ns, ns))]
        xs, Pss, _, _ = rts_smoother(Xs, Ps, Fs, Qs)
        res = SmoothResult(t=self.t.copy(), states=xs[:, :9], covs=Pss[:, :9, :9], noise=noise,
                           used=used, loglik=ll)
        c = self._cam
        sig_size = noise.total_size() if self.use_size else 1.0
        X0s = np.ascontiguousarray(xs[:, :3])
        P_c, C_c, _, ok = fast_points.raw_points(
            X0s, self._gstart, self._flatten(used), self._obs_cam, self._obs_z, self._obs_dir,
            self._obs_size, noise.total_px(len(self.cameras)), sig_size, float(self.diameter), c["R"], c["t"],
            c["intr"], c["dist"], c["Rown"], c["centre"], 5)
        rt, rp, rc, rg = [], [], [], []
        for k in range(n):
            if ok[k]:
                X, C = P_c[k], C_c[k]
            elif not np.all(np.isfinite(X0s[k])):
                got = self.raw_point(k, used[k], noise, None)
                if got is None:
                    continue
                X, C = got
            else:
                continue
            rt.append(self.t[k])
            rp.append(X)
            rc.append(C)
            rg.append(k)
        if rt:
            res.raw_t, res.raw_positions = np.asarray(rt), np.asarray(rp)
            res.raw_cov, res.raw_group = np.asarray(rc), np.asarray(rg, int)
        return res

    def raw_point(self, k: int, used_k: list[bool], noise: NoiseModel, X0: np.ndarray | None
                  ) -> tuple[np.ndarray, np.ndarray] | None:
        """Raw 3D point (world, m) and its covariance at time ``k`` from the kept measurements.

        Gauss-Newton (:func:`refine_point`) from ``X0`` (from the DLT / size start if None or not
        finite); None if fewer than 3 measured values are kept or the result is not finite.
        """
        idx = [i for i, u in enumerate(used_k) if u]
        obs = [self.groups[k][i] for i in idx]
        if not obs:
            return None
        z = np.concatenate([self._z[k][i][0] for i in idx])
        if len(z) < 3:
            return None
        sig = np.append(noise.total_px(len(self.cameras)),
                        noise.total_size() if self.use_size else 1.0)[self._rows(k, idx)]
        hs = [self._h[k][i] for i in idx]
        if X0 is None or not np.all(np.isfinite(X0)):
            X0 = self._quick_point(obs)
            if X0 is None or not np.all(np.isfinite(X0)):
                return None
        try:
            X, C, _ = refine_point(lambda X, hs=hs: np.hstack([hh(X) for hh in hs]), z, sig, X0)
        except np.linalg.LinAlgError:
            return None
        if np.all(np.isfinite(X)) and np.all(np.isfinite(C)):
            return X, C
        return None


def reprojection_errors(cameras: list[Camera], groups: list[list[Observation]], positions: np.ndarray,
                        used: list[list[bool]]) -> np.ndarray:
    """Per-time RMS pixel distance between kept measurements and the projected track, px."""
    out = np.full(len(groups), np.nan)
    for k, g in enumerate(groups):
        d = [np.hypot(*(cameras[o.camera].project(positions[k])[0] - [o.u, o.v]))
             for o, u in zip(g, used[k], strict=True) if u]
        if d:
            out[k] = float(np.sqrt(np.mean(np.square(d))))
    return out
