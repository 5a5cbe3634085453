"""Maximum-likelihood noise of a :class:`tracking.smoother.TrackSmoother` (its ``estimate_noise``).

The innovation log-likelihood of the compiled filter pass with the kept measurements held
fixed is maximised over the log noise parameters (:meth:`TrackSmoother._pack` order:
``sigma_px, q, sigma_bias, tau[, sigma_size]``, the axis scales) by :func:`tracking.noise_search.minimise`
(BFGS with forward-difference gradients, its gradient passes batched by
:func:`tracking.fast_batch.forward_many`), with Nelder-Mead from where it stops if it does not
converge; outliers are gated between rounds.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
from scipy.optimize import minimize

from . import noise_search

if TYPE_CHECKING:
    from .smoother import NoiseModel, TrackSmoother

# bound of the log parameters; stop when the predicted remaining log-likelihood gain is below
# LL_TOL and every gradient component below GTOL (per log unit): far below the ~0.5
# log-likelihood that separates noise models statistically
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


def tau_bounds(sm: TrackSmoother) -> tuple[float, float]:
    """Bounds of ``log tau``: 1/2 to ``TAU_MAX_FRAMES`` frame intervals (and within the clip)."""
    dt = sm.frame_interval()
    span = max(float(sm.t[-1] - sm.t[0]), 2 * dt)
    return float(np.log(0.5 * dt)), float(np.log(min(span, TAU_MAX_FRAMES * dt)))


def estimate_noise(sm: TrackSmoother, *, initial: NoiseModel | None = None, max_rounds: int = 2
                   ) -> tuple[NoiseModel, list[list[bool]]]:
    """Maximum-likelihood noise (innovation likelihood) of ``sm`` with outliers gated out, and
    the kept flags per observation.

    Stage 1 fits white noise only (the correlated part switched off) from a rough start; stage 2
    frees every parameter. Alternates: gate with the current noise -> optimise the likelihood of the kept
    measurements -> gate again, until the kept set no longer changes. ``tau`` is kept
    within [1/2, ``TAU_MAX_FRAMES``] frame intervals (and the clip length).
    """
    from .smoother import NoiseModel  # noqa: F811 (the class, at run time)

    dt_min = sm.frame_interval()
    lo_tau, hi_tau = tau_bounds(sm)
    if initial is None:
        # stage 1: white noise only (the correlated part switched off), from a rough start;
        # the outer-product curvature (free) starts it (a differenced Hessian, at this start,
        # leads the later stages into worse local optima more often on the test clips)
        noise = NoiseModel(1.0, 100.0, 1e-6, dt_min, 1.0 if sm.use_size else float("nan"))
        used = sm.gate(noise)
        white = [0, 1] + ([4] if sm.use_size else []) + sm.scale_indices()
        white_fit, _, _ = optimise(sm, noise, used, white, lo_tau, hi_tau, curvature="outer")
        # stage 2 starts by splitting the white noise into white and correlated halves
        s = np.sqrt(0.5)
        noise = NoiseModel(white_fit.sigma_px * s, white_fit.q, white_fit.sigma_px * s,
                           3 * dt_min, white_fit.sigma_size, white_fit.axis_scale)
    else:
        white_fit = noise = initial
    used = sm.gate(noise)
    free = list(range(len(sm._pack(noise))))
    hinv = None
    for _ in range(max_rounds):
        # a later round (a few measurements more or less kept) starts with the curvature
        # estimate of the previous one
        noise, ll_joint, hinv = optimise(sm, noise, used, free, lo_tau, hi_tau, hinv=hinv)
        # the white-only fit is nested (sigma_bias -> 0): if the joint search ended below
        # it, it stopped in a local optimum; restart from the white fit
        start_b = NoiseModel(white_fit.sigma_px, white_fit.q, 0.05 * white_fit.sigma_px,
                             3 * dt_min, white_fit.sigma_size, white_fit.axis_scale)
        if sm.run_fast(start_b, gate=False, fixed=used)[0] > ll_joint - 0.5:
            alt, ll_alt, alt_hinv = optimise(sm, start_b, used, free, lo_tau, hi_tau)
            if ll_alt > ll_joint:
                noise, hinv = alt, alt_hinv
        new_used = sm.gate(noise)
        if new_used == used:
            break
        used = new_used
    return noise, used


def optimise(sm: TrackSmoother, noise: NoiseModel, used: list[list[bool]], free: list[int],
             lo_tau: float, hi_tau: float, *, tol: float = LL_TOL, curvature: str = "fd",
             hinv: np.ndarray | None = None) -> tuple[NoiseModel, float, np.ndarray | None]:
    """Maximise the log-likelihood over the log parameters listed in ``free`` (others held).

    :func:`noise_search.minimise` (BFGS, forward-difference gradients; starting curvature
    ``curvature``: ``"outer"`` the outer product of the per-time scores, ``"fd"`` a differenced
    Hessian; or ``hinv``, an inverse-Hessian estimate over the same ``free`` parameters as
    returned) within ``|log p| <= 25`` and ``log tau`` in ``[lo_tau, hi_tau]``, until the
    predicted remaining gain is below ``tol``; if it does not converge, Nelder-Mead from
    where it stopped. Returns the noise, its log-likelihood and the inverse-Hessian estimate.
    """
    full = sm._pack(noise)
    flat = sm._flatten(used)
    lo, hi = np.full(len(full), -LOG_BOUND), np.full(len(full), LOG_BOUND)
    lo[3], hi[3] = lo_tau, hi_tau

    def nll(ths: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        thetas = np.repeat(full[None], len(ths), axis=0)
        thetas[:, free] = ths
        sm.passes += len(ths)
        ll, terms = sm._loglik_many(thetas, flat)
        return -ll, -terms

    res = noise_search.minimise(nll, full[free], lo[free], hi[free], tol=tol, gtol=GTOL,
                                curvature=curvature, hinv0=hinv)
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
