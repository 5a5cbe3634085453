"""Kalman/RTS smoothing of the disc's attitude from ellipse shapes, with its noise from the data.

State (``n = 6 + 6 C`` for ``C`` cameras)::

    a = (phi, theta, dphi, dtheta, ddphi, ddtheta)    attitude (rad), rates, accelerations
    e = (e_{c,r}, e_{c,t}) per camera                    fast correlated shape error (below)
    e' = (e'_{c,r}, e'_{c,t}) per camera                 slow correlated shape error (below)
    b' per camera, then kappa per camera                 the imaging parameters (static)

Motion: constant angular acceleration driven by white angular jerk of spectral density ``q``
(rad^2/s^5), the position smoother's model in two axes (:func:`tracking.motion.transition_ca`).
Each camera's imaging parameters, its blur ``b'`` and squash ``kappa``
(:mod:`tracking.attitude_shape`), have the priors :data:`IMAGING_PRIOR` and are constant over
the clip (how the detector weights the disc's rim also changes slowly with the background
behind it and its pixel phase, by +-5 % over 0.1-0.3 s on rendered footage: that is the slow
shape error below, a stationary process, not a drifting squash, which let the attitude wander
with it). With two or more cameras the ellipses' directions fix the attitude and the imaging
parameters follow; a single camera holds them.

Measurement of detection ``j`` (camera ``c``, time ``k``): its shape vector
``w_j = h_j(a, b'_c, kappa_c) + s_j E_j (e_c + e'_c) + v_j`` with ``h_j`` the shape predicted
from the attitude,
``E_j = [r_j t_j]`` the radial and tangential unit vectors of ``w`` (its size and its direction
``2 psi``), ``s_j`` the detection's size scale (the camera's median major axis over this
one's: boundary errors shrink with the ellipse's size), white noise
``v_j ~ N(0, (1 - f_s)(1 - f) sigma_c^2 s_j^2 E_j diag(1, g^2) E_j^T)``, the fast correlated
error ``e_c`` a first-order Gauss-Markov process of stationary covariance
``(1 - f_s) f sigma_c^2 diag(1, g^2)`` and time constant ``tau`` (at most
:data:`TAU_MAX_FRAMES` frames: the codec and the pixel phase; on rendered footage the errors'
lag-1 correlation is 0.2-0.8), and the slow one ``e'_c`` another of stationary covariance
``sigma_c^2 diag(f_s, f_st g^2)`` and time constant ``tau_s`` in :data:`SLOW_TAU_S` (how the
detector weights the rim band as the background behind the disc changes: the minor axes carry
errors of a few per cent that wander over 0.1-0.3 s). The slow share has its own value per
component, ``f_s`` radial (how open the ellipse is) and ``f_st`` tangential (its direction):
on rendered footage with the disc 5-18 deg open the radial errors keep a lag-8 correlation of
0.4-0.5 where the tangential ones have none, and one share for both made the pitch's sigma
(mostly from the directions) 2-3x too wide. The white and fast shares above are of the
rest of each component's variance (``1 - f_s`` or ``1 - f_st``). ``sigma_c`` per camera, the
anisotropy ``g`` (tangential over radial), ``f``, ``tau``, ``f_s``, ``f_st``, ``tau_s`` and ``q``
maximise the innovation likelihood (:func:`tracking.noise_search.minimise`, the position
smoother's search).

``h`` is nonlinear (and has two branches for one camera, :mod:`tracking.attitude`): it is
linearised about a reference attitude, the filter and RTS smoother run on that linear model, and
the reference is moved to the smoothed attitude and the whole repeated (an iterated extended
Kalman smoother, i.e. Gauss-Newton on the track's posterior; :meth:`AttitudeFilter.relinearise`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import attitude_fast, noise_search
from .motion import transition_ca
from .noise_fit import GTOL, LL_TOL, tau_bounds

#: Priors (mean, standard deviation) of each camera's imaging parameters: the blur ``b'`` (px^2;
#: an imaging chain's blur of 0.3-0.9 px standard deviation, rendered H.264 footage 0.3-0.5) and
#: the squash ``kappa`` (rendered footage 0.93-1.05). Only a single camera leans on them; with
#: two the data fix them.
IMAGING_PRIOR = ((0.4, 0.4), (1.0, 0.05))
#: Prior standard deviations of the starting attitude (rad), its rates (rad/s) and accelerations.
START_SIGMA = (0.3, 3.0, 30.0)
#: Bounds of the searched log parameters.
LOG_SIGMA = (np.log(1e-5), np.log(1.0))
LOG_ANISOTROPY = (np.log(0.2), np.log(5.0))
LOGIT_FRACTION = (-9.0, float(np.log(49.0)))   # f in [1.2e-4, 0.98]
LOG_Q = (np.log(1e-6), np.log(1e8))
#: Longest correlation time of the fast shape errors, frame intervals (see the module docstring).
TAU_MAX_FRAMES = 4.0
#: Range of the slow shape errors' correlation time, s (capped at the clip's span).
SLOW_TAU_S = (0.05, 0.5)
#: (parameter, side) of bounds that are no sign of trouble (:meth:`AttitudeFilter.at_bounds`).
QUIET_BOUNDS = {("tau_s", "lower"), ("tau_s", "upper"), ("fraction", "lower"), ("fraction", "upper"),
                ("slow_fraction", "lower"), ("slow_fraction_tangential", "lower"),
                ("slow_tau_s", "lower"), ("q_rad2_s5", "lower")}


@dataclass(frozen=True)
class AttitudeNoise:
    """Noise of the shape measurements and of the attitude's motion.

    ``sigma`` per camera: total std of a shape-vector component along ``w`` (radial) at the
    camera's median ellipse size (dimensionless); ``anisotropy`` tangential over radial;
    ``slow_fraction`` the slow correlated share ``f_s`` of the radial component's variance,
    ``slow_fraction_tangential`` (``f_st``) that of the tangential one, ``slow_tau`` their time
    constant (s); ``fraction`` the fast correlated share ``f`` of the rest, ``tau`` its time
    constant (s); ``q`` the angular jerk's spectral density (rad^2/s^5).
    """

    sigma: tuple[float, ...]
    anisotropy: float = 1.0
    fraction: float = 0.3
    tau: float = 0.02
    q: float = 100.0
    slow_fraction: float = 0.1
    slow_tau: float = 0.15
    slow_fraction_tangential: float = 0.1

    def slow_shares(self) -> np.ndarray:
        """The slow shares ``(f_s, f_st)`` of the radial and tangential components."""
        return np.array([self.slow_fraction, self.slow_fraction_tangential])

    def correlation(self) -> dict[str, float]:
        """``{"fraction", "tau_s", "slow_fraction", "slow_tau_s"}``: the temporal correlation of
        the raw attitudes' errors (each is a weighted fit of shapes whose errors share it; as
        :meth:`tracking.smoother.NoiseModel.raw_correlation`), the fractions as shares of the
        total variance (:class:`inference.correlated.ErrorCorrelation`). One correlation serves
        both angles, so the slow share is the larger of the two components' (the fit holds its
        slow shares at least at this one)."""
        fs = float(min(max(self.slow_fraction, self.slow_fraction_tangential), 0.98))
        return {"fraction": float(min((1.0 - fs) * self.fraction, 0.999 - fs)),
                "tau_s": float(self.tau), "slow_fraction": fs, "slow_tau_s": float(self.slow_tau)}


class AttitudeFilter:
    """Linearised Kalman filter and RTS smoother of the attitude over one clip.

    Parameters
    ----------
    t : (K,) float
        Sample times, s, increasing (the position track's).
    k : (J,) int
        Sample index of each detection, non-decreasing.
    camera : (J,) int
        Camera index of each detection.
    n_cameras : int
    scale : (J,) float
        Size scale ``s_j`` of each detection.
    start : (6,) float
        Attitude, rates and accelerations at ``t[0]`` the filter starts from.
    imaging : (C, 2) float
        The cameras' imaging parameters ``(b', kappa)`` the filter starts from.
    free : bool
        Estimate them (priors of width :data:`IMAGING_PRIOR`); False: hold them at ``imaging``.
        A single camera cannot tell them from how open the disc is (all change the minor axis
        alone), so it holds them.
    """

    def __init__(self, t: np.ndarray, k: np.ndarray, camera: np.ndarray, n_cameras: int,
                 scale: np.ndarray, start: np.ndarray, imaging: np.ndarray, *, free: bool) -> None:
        self.t = np.asarray(t, dtype=np.float64)
        self.k = np.asarray(k, dtype=int)
        self.camera = np.asarray(camera, dtype=int)
        self.nc = int(n_cameras)
        self.scale = np.asarray(scale, dtype=np.float64)
        self.n = 6 + 6 * self.nc
        self.ib = 6 + 2 * self.camera               # first fast correlated-error state per detection
        self.islow = self.ib + 2 * self.nc          # and its slow one
        self.istatic = 6 + 4 * self.nc              # the imaging parameters: b' ..., kappa ...
        self.iblur = self.istatic + self.camera      # blur state per detection (squash: + nc)
        self.gstart = np.searchsorted(self.k, np.arange(len(self.t) + 1))
        self.F6, self.Q6 = transition_ca(np.diff(self.t), axes=2)
        self.x0 = np.zeros(self.n)
        self.x0[:6] = start
        self.x0[self.istatic:] = np.asarray(imaging, dtype=np.float64).T.reshape(-1)
        self.free = bool(free)
        self.use = np.ones(len(self.k), dtype=bool)

    def frame_interval(self) -> float:
        """Median interval between samples, s."""
        return float(np.median(np.diff(self.t))) if len(self.t) > 1 else 0.01

    # ------------------------------------------------------------------ linear model
    def imaging(self, x: np.ndarray) -> np.ndarray:
        """The imaging parameters ``(b', kappa)`` (..., C, 2) of states ``x`` (..., n) (or of
        their variances, from covariance diagonals)."""
        x = np.asarray(x)
        return np.swapaxes(x[..., self.istatic:].reshape(*x.shape[:-1], 2, self.nc), -1, -2)

    def set_linearisation(self, z: np.ndarray, H_angles: np.ndarray, H_imaging: np.ndarray,
                          basis: np.ndarray) -> None:
        """The affine measurement ``z_j = H_j x + noise`` about the current reference.

        ``z`` (J, 2) is ``w_j - h_j(ref) + dh/d(angles) ref_angles + dh/d(imaging) ref_imaging``;
        ``H_angles`` (J, 2, 2) and ``H_imaging`` (J, 2, 2) the derivatives; ``basis`` (J, 2, 2)
        the columns ``r_j, t_j`` of ``E_j``.
        """
        J = len(self.k)
        H = np.zeros((J, 2, self.n))
        H[:, :, 0:2] = H_angles
        rows = np.arange(J)
        H[rows, :, self.iblur] = H_imaging[:, :, 0]
        H[rows, :, self.iblur + self.nc] = H_imaging[:, :, 1]
        H[rows, :, self.ib] = self.scale[:, None] * basis[:, :, 0]
        H[rows, :, self.ib + 1] = self.scale[:, None] * basis[:, :, 1]
        H[rows, :, self.islow] = self.scale[:, None] * basis[:, :, 0]
        H[rows, :, self.islow + 1] = self.scale[:, None] * basis[:, :, 1]
        self.z, self.H, self.basis = np.asarray(z, dtype=np.float64), H, basis

    # ------------------------------------------------------------------ parameters
    def pack(self, noise: AttitudeNoise) -> np.ndarray:
        """Log parameters ``(log sigma_c..., log g, logit f, log tau, log q, logit f_s,
        log tau_s, logit f_st)``."""
        f, fs, fst = (min(max(x, 1e-4), 0.98) for x in
                      (noise.fraction, noise.slow_fraction, noise.slow_fraction_tangential))
        out = [*np.log(noise.sigma), np.log(noise.anisotropy), np.log(f / (1 - f)),
               np.log(noise.tau), np.log(noise.q), np.log(fs / (1 - fs)), np.log(noise.slow_tau),
               np.log(fst / (1 - fst))]
        return np.array(out)

    def unpack(self, theta: np.ndarray) -> AttitudeNoise:
        theta = np.asarray(theta, dtype=np.float64)
        c = self.nc
        return AttitudeNoise(tuple(np.exp(theta[:c])), float(np.exp(theta[c])),
                             float(1.0 / (1.0 + np.exp(-theta[c + 1]))), float(np.exp(theta[c + 2])),
                             float(np.exp(theta[c + 3])), float(1.0 / (1.0 + np.exp(-theta[c + 4]))),
                             float(np.exp(theta[c + 5])), float(1.0 / (1.0 + np.exp(-theta[c + 6]))))

    def names(self) -> list[str]:
        """Names of the log parameters (:meth:`pack`'s order), camera ``c`` as ``sigma_shape[c]``."""
        return ([f"sigma_shape[{c}]" for c in range(self.nc)]
                + ["anisotropy", "fraction", "tau_s", "q_rad2_s5", "slow_fraction", "slow_tau_s",
                   "slow_fraction_tangential"])

    def at_bounds(self, noise: AttitudeNoise, *, tol: float = 1e-2) -> list[dict[str, float | str]]:
        """The parameters of ``noise`` on a bound that signals trouble (within ``tol`` in log, as
        :func:`tracking.noise_fit.at_bounds` for the positions): ``{"parameter", "value",
        "bound", "side"}`` (``side`` ``"lower"`` or ``"upper"``). Not named (:data:`QUIET_BOUNDS`):
        the fast time constant at either end, the slow one at its lower end (where it meets the
        fast range), a correlated share at its lower end (that error is absent) and the fast one
        at its upper end (no white noise beside it), the angular jerk at its lower end (a steady
        attitude), and the slow time constant of absent slow shares. Named: the slow time
        constant at its upper end (an error slower than the range, nearly a bias of the clip),
        a slow share at its upper end, the per-camera sigmas and the anisotropy at either. The
        slow time constant at an upper end that is the clip's span (shorter than
        :data:`SLOW_TAU_S`'s) is not named: an error constant over the clip is what the model
        then holds."""
        lo, hi = self.bounds()
        th = self.pack(noise)
        quiet = QUIET_BOUNDS | ({("slow_tau_s", "lower"), ("slow_tau_s", "upper")}
                                if noise.slow_shares().max() < 1e-3 else set())
        if hi[self.names().index("slow_tau_s")] < np.log(SLOW_TAU_S[1]) - tol:
            quiet = quiet | {("slow_tau_s", "upper")}  # capped by the clip's span
        out: list[dict[str, float | str]] = []
        for name, x, a, b in zip(self.names(), th, lo, hi, strict=True):
            for side, edge in (("lower", a), ("upper", b)):
                if abs(x - edge) <= tol and b - a > tol and (name, side) not in quiet:
                    out.append({"parameter": name, "value": self._natural(name, x),
                                "bound": self._natural(name, edge), "side": side})
        return out

    @staticmethod
    def _natural(name: str, x: float) -> float:
        """A searched log (or logit, for the shares) parameter in its natural units."""
        return float(1.0 / (1.0 + np.exp(-x)) if name.endswith("fraction") else np.exp(x))

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        c = self.nc
        lo_tau, _ = tau_bounds(self)
        dt = self.frame_interval()
        span = max(float(self.t[-1] - self.t[0]), 2 * dt)
        hi_tau = float(np.log(min(span, TAU_MAX_FRAMES * dt)))
        hi_slow = min(SLOW_TAU_S[1], span)
        lo_slow = float(np.log(min(SLOW_TAU_S[0], hi_slow)))
        lo = [LOG_SIGMA[0]] * c + [LOG_ANISOTROPY[0], LOGIT_FRACTION[0], lo_tau, LOG_Q[0],
                                   LOGIT_FRACTION[0], lo_slow, LOGIT_FRACTION[0]]
        hi = [LOG_SIGMA[1]] * c + [LOG_ANISOTROPY[1], LOGIT_FRACTION[1], hi_tau, LOG_Q[1],
                                   LOGIT_FRACTION[1], float(np.log(hi_slow)), LOGIT_FRACTION[1]]
        return np.array(lo), np.array(hi)

    # ------------------------------------------------------------------ filter
    def _p0(self) -> np.ndarray:
        """Start variances: attitude, rates, accelerations (:data:`START_SIGMA`), the imaging
        parameters' priors (0 where held); those of the correlated errors are set by the pass."""
        p0 = np.zeros(self.n)
        p0[:6] = np.repeat(START_SIGMA, 2) ** 2
        if self.free:
            p0[self.istatic:] = np.repeat([IMAGING_PRIOR[0][1], IMAGING_PRIOR[1][1]], self.nc) ** 2
        return p0

    def forward(self, thetas: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Log-likelihoods (B,) and per-sample terms (B, K) of filter passes for rows of log
        parameters ``thetas`` (B, p) (:func:`tracking.attitude_fast.forward_many`)."""
        return attitude_fast.forward_many(
            np.ascontiguousarray(np.atleast_2d(thetas), dtype=np.float64), self.t, self.F6, self.Q6,
            self.gstart, self.use, self.camera, self.scale, self.z, self.H, self.basis, self.x0,
            self._p0(), self.nc)

    def smooth(self, noise: AttitudeNoise) -> tuple[np.ndarray, np.ndarray, float]:
        """RTS-smoothed states (K, n), covariances (K, n, n) and the log-likelihood."""
        theta = self.pack(noise)
        K, n, nc = len(self.t), self.n, self.nc
        Xs, Ps, terms = np.zeros((K, n)), np.zeros((K, n, n)), np.zeros(K)
        ll = attitude_fast.forward(theta, self.t, self.F6, self.Q6, self.gstart, self.use,
                                   self.camera, self.scale, self.z, self.H, self.basis, self.x0,
                                   self._p0(), nc, terms, True, Xs, Ps)
        # RTS (Rauch-Tung-Striebel) backwards over the states that vary (held imaging ones do not)
        m = n if self.free else self.istatic
        ie = np.arange(6, 6 + 2 * nc)
        islow = ie + 2 * nc
        var = np.repeat(np.asarray(noise.sigma) ** 2, 2)
        var[1::2] *= noise.anisotropy**2
        fs = np.tile(noise.slow_shares(), nc)
        var_e = var * (1.0 - fs) * noise.fraction
        var_s = var * fs
        xs, Pss = Xs.copy(), Ps.copy()
        F = np.eye(m)
        Q = np.zeros((m, m))
        for k in range(K - 2, -1, -1):
            dt = self.t[k + 1] - self.t[k]
            phi = float(np.exp(-dt / noise.tau))
            phis = float(np.exp(-dt / noise.slow_tau))
            F[:6, :6] = self.F6[k]
            F[ie, ie] = phi
            F[islow, islow] = phis
            Q[:6, :6] = noise.q * self.Q6[k]
            Q[ie, ie] = (1.0 - phi**2) * var_e
            Q[islow, islow] = (1.0 - phis**2) * var_s
            Pk = Ps[k, :m, :m]
            FP = F @ Pk
            Pp = FP @ F.T + Q
            C = np.linalg.solve(Pp, FP).T                            # P_k F^T Pp^-1
            xs[k, :m] = Xs[k, :m] + C @ (xs[k + 1, :m] - F @ Xs[k, :m])
            Pl = Pk + C @ (Pss[k + 1, :m, :m] - Pp) @ C.T
            Pss[k, :m, :m] = 0.5 * (Pl + Pl.T)
        return xs, Pss, float(ll)

    def estimate_noise(self, noise: AttitudeNoise, *, hinv: np.ndarray | None = None
                       ) -> tuple[AttitudeNoise, np.ndarray | None]:
        """Maximum-likelihood noise from ``noise`` (and an inverse-Hessian estimate)."""
        lo, hi = self.bounds()

        def nll(ths: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            ll, terms = self.forward(ths)
            return -ll, -terms

        res = noise_search.minimise(nll, np.clip(self.pack(noise), lo, hi), lo, hi, tol=LL_TOL,
                                    gtol=GTOL, curvature="outer" if hinv is None else "fd",
                                    hinv0=hinv)
        return self.unpack(res.x), res.hinv
