"""Maximum-likelihood noise of a :class:`tracking.smoother.TrackSmoother` (its ``estimate_noise``).

The innovation log-likelihood of the compiled filter pass with the kept measurements held
fixed is maximised over the log noise parameters (:meth:`TrackSmoother._pack` order:
``sigma_px, q, sigma_bias, tau[, sigma_size]``, the axis scales[, ``sigma_rig, tau_rig``]) by
:func:`tracking.noise_search.minimise` (BFGS with forward-difference gradients, its gradient
passes batched by :func:`tracking.fast_batch.forward_many`), with Nelder-Mead from where it stops
if it does not converge; outliers are gated between rounds.

Every parameter lives in a physical range (:func:`bounds`), so that a likelihood that would
rather explain the data by an unphysical model (all the error in the correlated term and none
white, a jerk of a bouncing ball, one camera axis trusted a million times more than another)
stops on a bound, where :func:`at_bounds` reports it, instead of collapsing silently.

With two or more cameras a second model adds a rig error (:class:`NoiseModel` ``sigma_rig``,
``tau_rig``): where the rig's calibration is off, the cameras' measurements disagree by an
error that changes only as the disc crosses the images, which the detector's noise (white, and
correlated over a few frames) cannot explain without distorting itself. It is kept if it
explains the data significantly better (likelihood ratio ``> RIG_LR``; a batch of passes screens
the fits) and the rig error, measured in the triangulation residuals, exceeds the detector's own
noise (``sigma_rig > RIG_MIN_RATIO`` times its RMS).
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

import numpy as np
from scipy.optimize import minimize

from . import fast_points, noise_search
from .noise_model import NoiseModel

if TYPE_CHECKING:
    from .smoother import TrackSmoother

# bound of log parameters without a physical one; stop when the predicted remaining
# log-likelihood gain is below LL_TOL and every gradient component below GTOL (per log unit):
# far below the ~0.5 log-likelihood that separates noise models statistically
LOG_BOUND = 25.0
LL_TOL, GTOL = 1e-2, 0.3
# Nelder-Mead fallback stopping tolerances (log-parameter, log-likelihood)
XATOL, FATOL = 1e-2, 2e-2
# longest correlation time of the correlated centre error, in frame intervals. The errors it
# models (codec blocks, the background under the disc, the disc's sampling on the pixel grid)
# last a few frames. A longer one is not separable from the motion in one clip: the likelihood
# then raises tau and sigma_bias to absorb the motion model's own misfit, and the smoothed
# sigma comes out up to 2x too large (rendered 1080p stereo: normalised-error std 0.46-0.92
# over 8 seeds, 0.72-1.38 with this bound over 10)
TAU_MAX_FRAMES = 3.0
# physical ranges of the noise parameters. Pixel errors of a detector: white at least 0.001 px
# (rendered footage: 0.016-0.12 px at camera 0's u; sensor noise, the pixel grid and the
# codec never vanish), at most 20 px (white or correlated); the size's alike.
SIGMA_PX_RANGE = (1e-3, 20.0)
SIGMA_BIAS_MAX = 20.0
SIGMA_SIZE_RANGE = (1e-3, 20.0)
# jerk spectral density of a flying disc, m^2/s^5: the aerodynamic acceleration (<~ 2 g) changes
# over a flight's ~1 s (rendered throws: 7-29); 1e5 lets the acceleration change by 100 m/s^2 in
# 0.1 s, more than a flying disc's (a hand's or a bounce's)
Q_RANGE = (1e-1, 1e5)
# relative error scale of one camera axis to camera 0's u (rendered: 0.065-3.0; a search passes
# through wider values on its way, and a narrower box changes where it ends)
SCALE_RANGE = (1e-3, 1e3)
# rig error: std 0.001-50 px; correlation time from 10 frame intervals (faster is the detector's)
# to 10 clip lengths (a rotation error is constant)
SIGMA_RIG_RANGE = (1e-3, 50.0)
TAU_RIG_MIN_FRAMES = 10.0
TAU_RIG_MAX_SPANS = 10.0
# a rig error model is kept when 2 (log L_rig - log L) exceeds RIG_LR (chi-square, 2 degrees of
# freedom, p = 1e-4) and sigma_rig exceeds RIG_MIN_RATIO x the detector's RMS pixel noise
RIG_LR = 18.4
RIG_MIN_RATIO = 1.0
# an axis scale above this may have been raised to ignore an axis a wrong rig gets wrong
SCALE_SUSPECT = 5.0


@dataclass
class NoiseFit:
    """Result of :func:`fit_noise`.

    ``noise`` the chosen model and ``used`` its kept flags per observation; ``base`` the model
    without a rig error (``noise`` itself if that was chosen) and its log-likelihood ``ll_base``;
    ``rig`` the rig error model tried (None with one camera) and ``ll_rig``, both on ``base``'s
    kept set; ``rig_kept`` True if ``noise`` is the rig error model; ``rig_floor`` the least
    ``sigma_rig`` allowed, px (a stated rig error, 0 for none); ``rig_size`` the rig error
    measured in the triangulation residuals and ``detector_rms`` the detector's RMS pixel noise
    it was compared with, px (nan where the likelihood ratio did not pass).
    """

    noise: NoiseModel
    used: list[list[bool]]
    base: NoiseModel
    ll_base: float
    rig: NoiseModel | None = None
    ll_rig: float = float("nan")
    rig_kept: bool = False
    rig_floor: float = 0.0
    rig_size: float = float("nan")
    detector_rms: float = float("nan")

    @property
    def rig_lr(self) -> float:
        """Likelihood-ratio statistic ``2 (log L_rig - log L_base)`` (nan if not tried)."""
        return 2.0 * (self.ll_rig - self.ll_base)


def _span(sm: TrackSmoother) -> float:
    """The clip's length, s (at least two frame intervals)."""
    return max(float(sm.t[-1] - sm.t[0]), 2 * sm.frame_interval())


def tau_bounds(sm: TrackSmoother) -> tuple[float, float]:
    """Bounds of ``log tau``: 1/2 to ``TAU_MAX_FRAMES`` frame intervals (and within the clip)."""
    dt = sm.frame_interval()
    return float(np.log(0.5 * dt)), float(np.log(min(_span(sm), TAU_MAX_FRAMES * dt)))


def tau_rig_bounds(sm: TrackSmoother) -> tuple[float, float]:
    """Bounds of ``log tau_rig``: ``TAU_RIG_MIN_FRAMES`` frame intervals to ``TAU_RIG_MAX_SPANS``
    clip lengths."""
    lo = TAU_RIG_MIN_FRAMES * sm.frame_interval()
    return float(np.log(lo)), float(np.log(max(TAU_RIG_MAX_SPANS * _span(sm), 2 * lo)))


def parameter_names(sm: TrackSmoother, noise: NoiseModel) -> list[str]:
    """Name of each entry of :meth:`TrackSmoother._pack`'s vector (axis scales as
    ``axis_scale.<camera>.<u|v>``)."""
    names = ["sigma_px", "q", "sigma_bias", "tau"] + (["sigma_size"] if sm.use_size else [])
    names += [f"axis_scale.{c.name}.{a}" for c in sm.cameras for a in "uv"][1:]
    return names + (["sigma_rig", "tau_rig"] if noise.has_rig else [])


def bounds(sm: TrackSmoother, noise: NoiseModel, *, rig_floor: float = 0.0
           ) -> tuple[np.ndarray, np.ndarray]:
    """Lower and upper bounds of the log parameters of ``noise``'s layout (:meth:`_pack` order).

    ``rig_floor`` (px) raises the least ``sigma_rig``: a rig error the user states.
    """
    names = parameter_names(sm, noise)
    lo, hi = np.full(len(names), -LOG_BOUND), np.full(len(names), LOG_BOUND)
    ranges = {"sigma_px": SIGMA_PX_RANGE, "q": Q_RANGE, "sigma_bias": (np.exp(-LOG_BOUND), SIGMA_BIAS_MAX),
              "sigma_size": SIGMA_SIZE_RANGE,
              "sigma_rig": (max(SIGMA_RIG_RANGE[0], rig_floor), SIGMA_RIG_RANGE[1])}
    for i, name in enumerate(names):
        if name.startswith("axis_scale"):
            lo[i], hi[i] = np.log(SCALE_RANGE)
        elif name in ranges:
            lo[i], hi[i] = np.log(ranges[name])
    lo[3], hi[3] = tau_bounds(sm)
    if noise.has_rig:
        lo[-1], hi[-1] = tau_rig_bounds(sm)
    return lo, hi


# parameters whose bound is part of the model's design rather than a sign of trouble: tau at
# its upper bound (the usual case), the correlated error vanishing, the rig error at its floor
# (no rig error beyond the stated one), tau_rig at either end
_QUIET = {("tau", "lower"), ("tau", "upper"), ("sigma_bias", "lower"), ("sigma_rig", "lower"),
          ("tau_rig", "lower"), ("tau_rig", "upper")}


def at_bounds(sm: TrackSmoother, noise: NoiseModel, *, rig_floor: float = 0.0, tol: float = 1e-2
              ) -> list[dict]:
    """Noise parameters that sit on a bound that signals trouble (within ``tol`` in log: a
    search that ends 1 % from a bound has been stopped by it).

    Returns ``[{"parameter", "value", "bound", "side"}]`` (``side`` ``"lower"`` or ``"upper"``).
    """
    theta = sm._pack(noise)
    lo, hi = bounds(sm, noise, rig_floor=rig_floor)
    out = []
    for name, th, a, b in zip(parameter_names(sm, noise), theta, lo, hi, strict=True):
        for side, edge in (("lower", a), ("upper", b)):
            if abs(th - edge) <= tol and (name, side) not in _QUIET:
                out.append({"parameter": name, "value": float(np.exp(th)), "bound": float(np.exp(edge)),
                            "side": side})
    return out


def estimate_noise(sm: TrackSmoother, *, initial: NoiseModel | None = None, max_rounds: int = 2
                   ) -> tuple[NoiseModel, list[list[bool]]]:
    """Maximum-likelihood noise of ``sm`` with outliers gated out and the kept flags per
    observation: :func:`fit_noise`'s ``noise`` and ``used``."""
    fit = fit_noise(sm, initial=initial, max_rounds=max_rounds)
    return fit.noise, fit.used


def fit_noise(sm: TrackSmoother, *, initial: NoiseModel | None = None, max_rounds: int = 2,
              rig_floor: float = 0.0) -> NoiseFit:
    """Maximum-likelihood noise (innovation likelihood) of ``sm`` with outliers gated out.

    Stage 1 fits white noise only (the correlated part switched off) from a rough start; stage 2
    frees every parameter. Alternates: gate with the current noise -> optimise the likelihood of
    the kept measurements -> gate again, until the kept set no longer changes. ``tau`` is kept
    within [1/2, ``TAU_MAX_FRAMES``] frame intervals (and the clip length), every parameter
    within :func:`bounds`. With two or more cameras the rig error model is fitted from the
    result and kept as the module docstring says; ``rig_floor`` > 0 (px, a rig error the user
    states) keeps it always, with ``sigma_rig >= rig_floor``.
    """
    dt_min = sm.frame_interval()
    if initial is None:
        # stage 1: white noise only (the correlated part switched off), from a rough start;
        # the outer-product curvature (free) starts it (a differenced Hessian, at this start,
        # leads the later stages into worse local optima more often on the test clips)
        noise = NoiseModel(1.0, 100.0, 1e-6, dt_min, 1.0 if sm.use_size else float("nan"))
        used = sm.gate(noise)
        white = [0, 1] + ([4] if sm.use_size else []) + sm.scale_indices()
        white_fit, _, _ = optimise(sm, noise, used, white, curvature="outer")
        # stage 2 starts by splitting the white noise into white and correlated halves
        s = np.sqrt(0.5)
        noise = NoiseModel(white_fit.sigma_px * s, white_fit.q, white_fit.sigma_px * s,
                           3 * dt_min, white_fit.sigma_size, white_fit.axis_scale)
    else:
        white_fit = noise = replace(initial, sigma_rig=0.0, tau_rig=float("inf"))
    used = sm.gate(noise)
    free = list(range(len(sm._pack(noise))))
    hinv = None
    ll_joint = -np.inf
    for _ in range(max_rounds):
        # a later round (a few measurements more or less kept) starts with the curvature
        # estimate of the previous one
        noise, ll_joint, hinv = optimise(sm, noise, used, free, hinv=hinv)
        # the white-only fit is nested (sigma_bias -> 0): if the joint search ended below
        # it, it stopped in a local optimum; restart from the white fit
        start_b = NoiseModel(white_fit.sigma_px, white_fit.q, 0.05 * white_fit.sigma_px,
                             3 * dt_min, white_fit.sigma_size, white_fit.axis_scale)
        if sm.run_fast(start_b, gate=False, fixed=used)[0] > ll_joint - 0.5:
            alt, ll_alt, alt_hinv = optimise(sm, start_b, used, free)
            if ll_alt > ll_joint:
                noise, ll_joint, hinv = alt, ll_alt, alt_hinv
        new_used = sm.gate(noise)
        if new_used == used:
            break
        used = new_used
        ll_joint = sm.run_fast(noise, gate=False, fixed=used, states=False)[0]
    fit = NoiseFit(noise=noise, used=used, base=noise, ll_base=ll_joint, rig_floor=rig_floor)
    if len(sm.cameras) >= 2:
        _fit_rig(sm, fit, max_rounds=max_rounds)
    return fit


def _fit_rig(sm: TrackSmoother, fit: NoiseFit, *, max_rounds: int) -> None:
    """Test the rig error model against ``fit.base`` on its kept set and keep it if it passes
    (or if a rig error is stated): updates ``fit`` in place.

    The test: rig error states added to the base model, ``sigma_rig`` and ``tau_rig`` fitted
    alone, from the base's axis scales and from equal ones (undoing a scale the base may have
    raised to ignore a camera axis the rig gets wrong); the better one's likelihood ratio must
    exceed ``RIG_LR``. Its size is then measured where it shows, in each time's triangulation
    residuals (:func:`rig_sigma_from_residuals`), which must exceed the detector's noise; the
    other parameters are refitted with it held.

    A screen spares the fits where they cannot pass (a pass with rig error states costs ~2x
    one without): the rig error at 0.5-8x the detector's RMS noise and ``tau_rig`` a third of
    the clip or three clips, all in one batch; the fit from the base's scales runs only if that
    grid's best likelihood ratio reaches ``RIG_LR / 2``, the one from equal scales only if an
    axis scale exceeds ``SCALE_SUSPECT`` (a right rig's are 0.065-3.0; one raised to ignore an
    axis, 6-80).
    """
    base = fit.base
    span = _span(sm)
    floor = max(fit.rig_floor, SIGMA_RIG_RANGE[0])
    det = float(np.sqrt(np.mean(base.detector_px(len(sm.cameras)) ** 2)))
    lo, hi = bounds(sm, replace(base, sigma_rig=1.0), rig_floor=fit.rig_floor)
    grid = [replace(base, sigma_rig=f * det, tau_rig=tr) for f in (0.5, 1.0, 2.0, 4.0, 8.0)
            for tr in (span / 3, 3 * span)]
    thetas = np.clip([sm._pack(g) for g in grid], lo, hi)
    ll_grid, _ = sm._loglik_many(thetas, sm._flatten(fit.used))
    best = int(np.argmax(ll_grid))
    fit.rig, fit.ll_rig = sm._unpack(thetas[best]), float(ll_grid[best])
    stated = fit.rig_floor > 0
    s0 = None
    for scales, run in ((base.axis_scale, stated or fit.rig_lr >= RIG_LR / 2),
                        ((), stated or float(np.max(base.scales(len(sm.cameras)))) > SCALE_SUSPECT)):
        if not run:
            continue
        s0 = max(2 * floor, disagreement_px(sm)) if s0 is None else s0
        start = replace(base, axis_scale=scales, sigma_rig=s0, tau_rig=span)
        got, ll, _ = optimise(sm, start, fit.used, sm.rig_indices(), curvature="outer",
                              rig_floor=fit.rig_floor, restart=True)
        if ll > fit.ll_rig:
            fit.rig, fit.ll_rig = got, ll
    if not stated and not fit.rig_lr > RIG_LR:
        return
    size = max(rig_sigma_from_residuals(sm, fit.rig, fit.used), fit.rig_floor)
    det = float(np.sqrt(np.mean(fit.rig.detector_px(len(sm.cameras)) ** 2)))
    fit.rig_size, fit.detector_rms = size, det
    if not stated and not size > RIG_MIN_RATIO * det:
        return
    # with the rig error held at its measured size: the motion's noise, the axis scales and the
    # rig error's time constant (the detector's own noise, far below the rig error where this
    # matters, is held as fitted: freed, the likelihood drives it to its floor)
    rig = replace(fit.rig, sigma_rig=max(size, SIGMA_RIG_RANGE[0]))
    freed = [1] + sm.scale_indices() + [sm.rig_indices()[1]]
    used, hinv = fit.used, None
    for _ in range(max_rounds):
        rig, _, hinv = optimise(sm, rig, used, freed, hinv=hinv, rig_floor=fit.rig_floor,
                                restart=True)
        new_used = sm.gate(rig)
        if new_used == used:
            break
        used = new_used
    fit.noise, fit.used, fit.rig_kept = rig, used, True


def rig_sigma_from_residuals(sm: TrackSmoother, noise: NoiseModel, used: list[list[bool]]) -> float:
    """The rig error (px, per centre coordinate) that makes the triangulation residuals of every
    time with redundant measurements chi-square consistent: ``mean_k chi_k / (m_k - 3) = 1`` with
    each coordinate's std ``hypot(detector_px, sigma_rig)`` (0 if the detector's noise alone
    explains them).

    Each time's least-squares point shows the part of the cameras' disagreement that crosses
    the epipolar lines; taking the error as the same size in every direction and coordinate
    carries it into the directions that do not show (a camera's error along its epipolar lines
    moves the point along the other camera's ray).
    """
    from scipy.optimize import brentq

    def excess(log_s: float) -> float:
        return residual_chi2(sm, np.hypot(noise.detector_px(len(sm.cameras)), np.exp(log_s)), used) - 1.0

    lo, hi = np.log(SIGMA_RIG_RANGE[0]), np.log(SIGMA_RIG_RANGE[1])
    if not excess(lo) > 0:
        return 0.0
    if excess(hi) > 0:
        return float(SIGMA_RIG_RANGE[1])
    return float(np.exp(brentq(excess, lo, hi, xtol=1e-3)))


def optimise(sm: TrackSmoother, noise: NoiseModel, used: list[list[bool]], free: list[int], *,
             tol: float = LL_TOL, curvature: str = "fd", hinv: np.ndarray | None = None,
             rig_floor: float = 0.0, restart: bool = False
             ) -> tuple[NoiseModel, float, np.ndarray | None]:
    """Maximise the log-likelihood over the log parameters listed in ``free`` (others held).

    :func:`noise_search.minimise` (BFGS, forward-difference gradients; starting curvature
    ``curvature``: ``"outer"`` the outer product of the per-time scores, ``"fd"`` a differenced
    Hessian; or ``hinv``, an inverse-Hessian estimate over the same ``free`` parameters as
    returned; ``restart``: see :func:`noise_search.minimise`) within :func:`bounds`, until the
    predicted remaining gain is below ``tol``; if it does not converge, Nelder-Mead from where it
    stopped. Returns the noise, its log-likelihood and the inverse-Hessian estimate.
    """
    full = sm._pack(noise)
    flat = sm._flatten(used)
    lo, hi = bounds(sm, noise, rig_floor=rig_floor)
    full = np.clip(full, lo, hi)

    def nll(ths: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        thetas = np.repeat(full[None], len(ths), axis=0)
        thetas[:, free] = ths
        sm.passes += len(ths)
        ll, terms = sm._loglik_many(thetas, flat)
        return -ll, -terms

    res = noise_search.minimise(nll, full[free], lo[free], hi[free], tol=tol, gtol=GTOL,
                                curvature=curvature, hinv0=hinv, restart=restart)
    x, f = res.x, res.f
    if not res.converged:
        # a long curved valley (or a failed line search): Nelder-Mead from there, as before
        def nll1(th: np.ndarray) -> float:
            if np.any(th < lo[free] - 1e-9) or np.any(th > hi[free] + 1e-9):
                return 1e30
            v = nll(th[None])[0][0]
            return float(v) if np.isfinite(v) else 1e30

        simplex = np.vstack([x, x + np.eye(len(free))])
        nm = minimize(nll1, x, method="Nelder-Mead",
                      options={"xatol": XATOL, "fatol": FATOL, "maxiter": 60 * len(free),
                               "initial_simplex": simplex})
        if nm.fun < f:
            x, f = nm.x, nm.fun
    theta = full.copy()
    theta[free] = x
    return sm._unpack(theta), -f, res.hinv


def _residual_chi(sm: TrackSmoother, sig_px: np.ndarray, used: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Chi-square (weights ``1 / sig_px^2`` per camera coordinate) and redundant-value count
    ``m - 3`` of each time's least-squares point of ``sm``'s ``used`` measurements (flat flags),
    from the DLT start (:func:`tracking.fast_points.raw_points`); times without redundancy or a
    point have count 0."""
    X0s = np.full((len(sm.groups), 3), np.nan)
    for k, g in enumerate(sm.groups):
        X0 = sm._start_point(g) if len(g) >= 2 else None
        if X0 is not None:
            X0s[k] = X0
    c = sm._cam
    _, _, chi, ok = fast_points.raw_points(
        X0s, sm._gstart, used, sm._obs_cam, sm._obs_z, sm._obs_dir, sm._obs_size,
        np.asarray(sig_px, dtype=np.float64), 1.0, float(sm.diameter), c["R"], c["t"], c["intr"],
        c["dist"], c["Rown"], c["centre"], 8)
    per = 2 + sm._obs_size.astype(np.int64)
    m = np.add.reduceat(per * used, sm._gstart[:-1]) if len(used) else np.zeros(0, np.int64)
    dof = np.where(ok & (m > 3), m - 3, 0)
    return np.where(dof > 0, chi, 0.0), dof


def disagreement_px(sm: TrackSmoother) -> float:
    """RMS pixel residual per redundant measured value of each time's least-squares point (unit
    weights, every measurement), px: how far the cameras disagree, the detector's noise included
    (0 without redundant times)."""
    chi, dof = _residual_chi(sm, np.ones(sm.nb), np.ones(len(sm._obs_cam), np.bool_))
    return float(np.sqrt(np.sum(chi) / np.sum(dof))) if np.any(dof) else 0.0


def residual_chi2(sm: TrackSmoother, sig_px: np.ndarray, used: list[list[bool]]) -> float:
    """Mean of ``chi_k / (m_k - 3)`` over the times with redundant kept measurements: 1 if the
    per-coordinate stds ``sig_px`` (:meth:`NoiseModel.scales` order, px) explain them (nan
    without redundancy)."""
    chi, dof = _residual_chi(sm, sig_px, sm._flatten(used))
    red = dof > 0
    return float(np.mean(chi[red] / dof[red])) if np.any(red) else float("nan")
