"""Least-squares start and emcee sampling to convergence.

1. :func:`optimize` - ``scipy.optimize.least_squares`` on the whitened residuals (plus
   Gaussian-prior residuals), started from literature values, with a finite-difference
   Jacobian computed in one batch-integrator call; returns the optimum and the Laplace
   covariance ``(J^T J)^-1``.
2. :func:`initial_ball` - walkers in a small Gaussian ball (``scale`` times the Laplace widths)
   around the optimum, all inside the prior support.
3. :func:`run_sampler` - emcee ``EnsembleSampler(vectorize=True)``, seeded through
   ``emcee.State(p0, random_state=...)``. Runs to convergence by default: every
   ``check_every`` steps the integrated autocorrelation time tau is estimated and the run
   stops when the chain is longer than ``50 tau`` and tau changed by less than 1 %. Burn-in
   is ``3 max(tau)``, thinning ``max(1, min(tau) / 2)``.
"""

from __future__ import annotations

import sys
import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import emcee
import numpy as np
from scipy.optimize import least_squares
from tqdm.auto import tqdm

from .posterior import LogPosterior

#: Default proposal: the affine-invariant stretch move (never DESnookerMove, buggy in 3.1.6).
DEFAULT_MOVES: Any = None


def default_moves(*, footage: bool) -> Any:
    """emcee moves for a fit: the stretch move (known throw, 4-10 parameters), or in footage
    mode 80 % differential evolution + 20 % stretch, which on the (straightened) 13-parameter
    footage posterior mixes about 2x faster than the stretch move alone (tau ~175 vs ~390 steps
    after 10,000 steps on the thesis track, 32 walkers)."""
    if not footage:
        return DEFAULT_MOVES
    return [(emcee.moves.DEMove(), 0.8), (emcee.moves.StretchMove(), 0.2)]


def describe_moves(moves: Any) -> str:
    """A short text for the settings record, e.g. ``"DEMove 0.8, StretchMove 0.2"``."""
    if moves is None:
        return "StretchMove"
    if not isinstance(moves, list | tuple):
        return type(moves).__name__
    parts = []
    for item in moves:
        move, weight = item if isinstance(item, tuple) else (item, 1.0)
        parts.append(f"{type(move).__name__} {weight:g}")
    return ", ".join(parts)


def fd_steps(x: np.ndarray, rel: float = 1e-5, floor: float = 1e-3) -> np.ndarray:
    """Finite-difference steps ``rel * max(|x|, floor)`` per parameter."""
    return rel * np.maximum(np.abs(x), floor)


def jacobian(logpost: LogPosterior, x: np.ndarray, *, rel: float = 1e-5,
             floor: float = 1e-3) -> np.ndarray:
    """Central-difference Jacobian of :meth:`LogPosterior.residuals` at ``x`` (one batch call).

    Raises ValueError if the model fails at any of the ``2 ndim`` displaced points.
    """
    h = fd_steps(x, rel, floor)
    d = x.shape[0]
    pts = np.concatenate([x + np.diag(h), x - np.diag(h)])
    r, ok = logpost.residuals(pts)
    if not ok.all():
        raise ValueError("the flight model fails next to the least-squares point")
    return ((r[:d] - r[d:]) / (2.0 * h[:, None])).T


@dataclass(frozen=True)
class Optimum:
    """Result of :func:`optimize`: point, Laplace covariance, cost ``0.5 sum r^2``, success."""

    x: np.ndarray
    cov: np.ndarray
    cost: float
    success: bool
    message: str


#: Residual of every component when a flight fails (the least-squares searches back away).
FAILED_RESIDUAL = 1e4


def residual_vector(logpost: LogPosterior, x: np.ndarray) -> np.ndarray:
    """Least-squares residuals (:meth:`LogPosterior.residuals`) of one point ``x``, or
    :data:`FAILED_RESIDUAL` in every component if its flight fails."""
    r, ok = logpost.residuals(np.asarray(x, dtype=np.float64)[None, :])
    return r[0] if ok[0] else np.full(r.shape[1], FAILED_RESIDUAL)


def optimize(logpost: LogPosterior, starts: Sequence[np.ndarray], *, max_nfev: int = 200,
             screen_nfev: int = 15) -> Optimum:
    """Least-squares optimum of the posterior from the best of several starting points.

    Each start must lie inside the prior support (ValueError otherwise). With several starts,
    each gets ``screen_nfev`` evaluations and the lowest-cost one is refined (``max_nfev``).
    """
    low, high = logpost.priors.low, logpost.priors.high

    def fun(x: np.ndarray) -> np.ndarray:
        return residual_vector(logpost, x)

    def jac(x: np.ndarray) -> np.ndarray:
        try:
            return jacobian(logpost, x)
        except ValueError:
            return np.zeros((fun(x).shape[0], x.shape[0]))

    def solve(x0: np.ndarray, nfev: int) -> Any:
        return least_squares(fun, x0, jac=jac, bounds=(low, high), x_scale="jac", method="trf",
                             max_nfev=nfev)

    best = None
    screen = len(starts) > 1
    for x0 in starts:
        x0 = np.asarray(x0, dtype=np.float64)
        logpost.priors.check_inside(x0, "starting point")
        r0, ok0 = logpost.residuals(x0[None, :])
        if not ok0[0]:
            continue
        # Several starts: a short screening run each, then the best one is refined.
        sol = solve(x0, screen_nfev if screen else max_nfev)
        if best is None or sol.cost < best.cost:
            best = sol
    if screen and best is not None:
        best = solve(best.x, max_nfev)
    if best is None:
        raise ValueError("the flight model fails at every starting point; check the initial state "
                         "and the fixed coefficients")
    x = best.x
    try:
        J = jacobian(logpost, x)
        cov = np.linalg.pinv(J.T @ J)
    except (ValueError, np.linalg.LinAlgError):
        cov = np.diag(np.maximum(np.abs(x) * 1e-2, 1e-4) ** 2)
    return Optimum(x=x, cov=cov, cost=float(best.cost), success=bool(best.success),
                   message=str(best.message))


def initial_ball(logpost: LogPosterior, centre: np.ndarray, cov: np.ndarray, nwalkers: int, *,
                 rng: np.random.Generator, scale: float = 0.1, max_tries: int = 50) -> np.ndarray:
    """``nwalkers`` points ``centre + scale * N(0, cov)`` with finite log-posterior."""
    d = centre.shape[0]
    w, v = np.linalg.eigh(0.5 * (cov + cov.T))
    root = v * np.sqrt(np.clip(w, 0.0, None))
    widths = np.sqrt(np.clip(np.diag(cov), 0.0, None))
    tiny = 1e-6 * np.maximum(np.abs(centre), 1e-3)
    p0 = np.empty((nwalkers, d))
    todo = np.arange(nwalkers)
    for _ in range(max_tries):
        z = rng.standard_normal((todo.size, d))
        cand = centre + scale * z @ root.T + tiny * rng.standard_normal((todo.size, d)) * (widths == 0)
        lp = logpost(cand)
        good = np.isfinite(lp)
        p0[todo[good]] = cand[good]
        todo = todo[~good]
        if todo.size == 0:
            return p0
        scale *= 0.5
    raise ValueError("could not place the walkers around the optimum with finite posterior; "
                     "the optimum sits on a prior bound or where the model fails")


@dataclass(frozen=True)
class ChainResult:
    """An emcee run.

    Attributes
    ----------
    chain : ndarray, shape (steps, walkers, ndim)
    log_prob : ndarray, shape (steps, walkers)
    acceptance : ndarray, shape (walkers,)
    tau : ndarray, shape (ndim,)
        Integrated autocorrelation time per parameter, steps.
    converged : bool
    burn, thin : int
    n_checks : int
    """

    chain: np.ndarray
    log_prob: np.ndarray
    acceptance: np.ndarray
    tau: np.ndarray
    converged: bool
    burn: int
    thin: int
    n_checks: int

    @property
    def steps(self) -> int:
        return int(self.chain.shape[0])

    @property
    def samples(self) -> np.ndarray:
        """Flattened post-burn-in, thinned samples, shape (k, ndim)."""
        return self.chain[self.burn::self.thin].reshape(-1, self.chain.shape[2])

    @property
    def n_eff(self) -> np.ndarray:
        """Effective samples per parameter: walkers * (steps - burn) / tau."""
        with np.errstate(divide="ignore", invalid="ignore"):
            return self.chain.shape[1] * (self.steps - self.burn) / self.tau


def _tau(sampler: emcee.EnsembleSampler) -> np.ndarray:
    try:
        return np.asarray(sampler.get_autocorr_time(tol=0, quiet=True), dtype=np.float64)
    except (emcee.autocorr.AutocorrError, ValueError, FloatingPointError):
        return np.full(sampler.ndim, np.nan)


def not_converged_message(steps: int, tau: np.ndarray) -> str:
    """The warning of a chain that did not converge after ``steps`` steps (tau per parameter)."""
    return (f"emcee chain not converged after {steps} steps (tau = "
            f"{np.array2string(np.asarray(tau), precision=1, max_line_width=10**6)}; need > 50 tau "
            "and a stable tau); "
            "run longer (steps / max_steps)")


def run_sampler(logpost: LogPosterior, p0: np.ndarray, *, seed: int = 0, steps: int | None = None,
                max_steps: int = 50_000, check_every: int = 500, min_steps: int = 1000,
                moves: Any = DEFAULT_MOVES, progress: bool = True) -> ChainResult:
    """Run emcee from ``p0`` (walkers, ndim); to convergence unless ``steps`` is given.

    Parameters
    ----------
    steps : int, optional
        Fixed chain length; ``None`` runs until ``steps > 50 tau`` and ``|d tau| / tau < 0.01``
        (checked every ``check_every`` steps, at least ``min_steps``), or ``max_steps``.
    seed : int
        Seeds emcee's RandomState through ``emcee.State``.
    moves : emcee move(s), optional
        Default: :class:`emcee.moves.StretchMove`.
    """
    nwalkers, ndim = p0.shape
    if nwalkers < 2 * ndim:
        raise ValueError(f"need at least 2 * ndim = {2 * ndim} walkers, got {nwalkers}")
    if steps is not None and steps < 1:
        raise ValueError(f"steps must be positive, got {steps}")
    sampler = emcee.EnsembleSampler(nwalkers, ndim, logpost, vectorize=True, moves=moves)
    state = emcee.State(p0, random_state=np.random.RandomState(seed).get_state())
    target = int(steps) if steps is not None else int(max_steps)
    old = np.full(ndim, np.inf)
    converged, n_checks = False, 0
    with tqdm(total=target, desc="emcee", unit="step", disable=not progress, file=sys.stderr,
              leave=False) as bar:
        while sampler.iteration < target:
            n = min(check_every, target - sampler.iteration)
            for new in sampler.sample(state, iterations=n):
                bar.update(1)
                state = new
            if steps is None and sampler.iteration >= min_steps:
                tau = _tau(sampler)
                n_checks += 1
                if np.all(np.isfinite(tau)):
                    bar.set_postfix(tau=f"{tau.max():.0f}")
                    if (sampler.iteration > 50 * tau.max()
                            and np.all(np.abs(old - tau) / tau < 0.01)):
                        converged = True
                        break
                old = tau
    chain = sampler.get_chain()
    tau = _tau(sampler)
    if steps is not None:
        converged = bool(np.all(np.isfinite(tau)) and chain.shape[0] > 50 * tau.max())
    finite = np.all(np.isfinite(tau))
    burn = int(min(np.ceil(3 * tau.max()), chain.shape[0] // 2)) if finite else chain.shape[0] // 2
    thin = int(max(1, np.floor(0.5 * tau.min()))) if finite else 1
    if not converged:
        warnings.warn(not_converged_message(chain.shape[0], tau), RuntimeWarning, stacklevel=2)
    return ChainResult(chain=chain, log_prob=sampler.get_log_prob(),
                       acceptance=np.asarray(sampler.acceptance_fraction), tau=tau,
                       converged=converged, burn=burn, thin=thin, n_checks=n_checks)
