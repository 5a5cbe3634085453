"""High-level fits: :func:`fit` (in memory) and :func:`run_fit` (writes the output folder)."""

from __future__ import annotations

import dataclasses
import itertools
import os
import time
import warnings
from collections.abc import Iterable, Iterator
from contextlib import contextmanager
from typing import Any

import numpy as np

from dynamics import (
    COEFFICIENT_NAMES,
    Coefficients,
    Disc,
    InitialState,
    as_state_vector,
    resolve_coefficients,
)
from dynamics.state import DGAMMA, THETA

from .attitude import AttitudeTerm
from .checks import FitWarning, assess_errors, prior_edge_warnings, track_warnings, warning
from .correlated import correlation_summary
from .data import TrackData
from .error_model import error_model_summary, refit_errors
from .initial import START_SPIN, START_THETA, footage_priors
from .likelihood import TrackLikelihood
from .parameters import FOOTAGE_NUISANCE, HELD_INITIAL, ParameterSpace, literature_mean, parse_free
from .posterior import LogPosterior
from .priors import Prior, PriorSet, default_prior, load_priors
from .result import Posterior
from .ridge import ShearedPosterior, profile_ridge
from .sampler import (
    Optimum,
    default_moves,
    describe_moves,
    initial_ball,
    not_converged_message,
    optimize,
    run_sampler,
)

#: Default likelihood when raw measurements are attached. Measured with
#: ``scripts/calibration_known_throw.py`` (thesis experiment, 30 + 60 noise seeds): ``raw``
#: covers the truth in 68.6 % / 93.6 % of 68 % / 95 % intervals; ``smoothed`` (diagonal
#: likelihood on an RTS-smoothed track with the smoother's sigma) only 15 % / 34 %.
DEFAULT_LIKELIHOOD = "raw"

#: ``errors`` modes of :func:`fit`, the default first.
ERROR_MODES: tuple[str, ...] = ("refit", "track")
#: Rounds of error-model re-estimation and re-optimisation (the second changes little).
REFIT_ROUNDS = 2
#: Warning of a fit of the smoothed series chosen by default (no raw measurements).
SMOOTHED_MESSAGE = ("no raw measurements given: fitting the track samples with a diagonal "
                    "likelihood, which overstates the information if they are smoothed "
                    "(correlated); pass the measurements CSV for the calibrated raw likelihood")


def check_errors_mode(errors: str) -> str:
    """``errors`` if it is one of :data:`ERROR_MODES`, else ValueError listing them."""
    if errors not in ERROR_MODES:
        raise ValueError(f"unknown errors mode {errors!r}; use one of {', '.join(ERROR_MODES)}")
    return errors


def resolve_likelihood(likelihood: str | None, data: TrackData) -> str:
    """``raw`` when raw measurements exist (the calibrated choice), else ``smoothed``."""
    if likelihood is None:
        return DEFAULT_LIKELIHOOD if data.has_raw else "smoothed"
    if likelihood not in ("raw", "smoothed"):
        raise ValueError(f"unknown likelihood {likelihood!r}; use 'raw' or 'smoothed'")
    return likelihood


def build_posterior(data: TrackData | Any, *, initial_state: Any = None, t0: float | None = None,
                    free: str | Iterable[str] | None = None,
                    coefficients: Coefficients | str = "seed",
                    priors: dict[str, Prior] | str | os.PathLike | None = None,
                    prior_set: str = "default", likelihood: str | None = None,
                    disc: Disc | None = None, ground: float = 0.0, attitude: bool = False,
                    ) -> tuple[LogPosterior, TrackData, str, np.ndarray | None]:
    """Assemble the :class:`LogPosterior` of a fit (see :func:`fit` for the parameters).

    Returns ``(logpost, data, likelihood_name, footage_centre)``.
    """
    data = TrackData.from_track(data)
    which = resolve_likelihood(likelihood, data)
    if likelihood is None and which == "smoothed":
        warnings.warn(SMOOTHED_MESSAGE, RuntimeWarning, stacklevel=3)
    t, y, s, c = data.series(which)
    free_names = parse_free(free)
    base = resolve_coefficients(coefficients).to_array()
    state = None if initial_state is None else as_state_vector(initial_state)
    user = load_priors(priors) if priors is not None else {}
    # Footage mode: a prior for a held initial-state value (gamma0, dphi0, dtheta0) frees it.
    nuisance = FOOTAGE_NUISANCE + tuple(n for n in HELD_INITIAL if n in user)
    space = ParameterSpace(free=free_names, base=base, initial_state=state, nuisance=nuisance)
    data.check_size(space.ndim, which)
    t_start = float(t[0]) if t0 is None else float(t0)
    pri: dict[str, Prior] = {n: default_prior(n, prior_set=prior_set) for n in free_names}
    centre = None
    if space.footage:
        fp, centre = footage_priors(t, y, s, t0=t_start)
        pri.update({n: fp[n] for n in space.nuisance})
    extra = sorted(set(user) - set(space.names))
    if extra:
        raise ValueError(f"prior given for {', '.join(extra)}, which is not a free parameter "
                         f"(free: {', '.join(space.names)})")
    pri.update(user)
    scale = data.common_scale
    if scale is not None:   # marginalised as one error of the whole track; the rest per sample
        s, c = scale.remove_from(y, s, c)
    att = data.attitude_series(which) if attitude else None
    att = None if att is None else att.since(t_start)
    like = TrackLikelihood(t, y, s, c, t0=t_start, disc=disc, ground=ground,
                           correlation=data.correlation(which), scale=scale,
                           attitude=None if att is None else AttitudeTerm(att))
    return LogPosterior(space, PriorSet(space.names, pri), like), data, which, centre


def starting_points(logpost: LogPosterior, *, start: Coefficients | str | None,
                    centre: np.ndarray | None) -> list[np.ndarray]:
    """Least-squares starting points: literature values (never the truth) for the coefficients;
    in footage mode, the initial-state prior centre with a few pitch/spin guesses."""
    space = logpost.space
    if start is None:
        # Mean of the literature sets, moved inside the prior support where it falls outside
        # (to 10 % of the range from the violated bound).
        c0 = literature_mean().to_array()[space.coef_index]
        k = c0.shape[0]
        lo, hi = logpost.priors.low[:k], logpost.priors.high[:k]
        span = np.where(np.isfinite(hi - lo), hi - lo, 1.0)
        c0 = np.clip(c0, np.where(np.isfinite(lo), lo + 0.1 * span, -np.inf),
                     np.where(np.isfinite(hi), hi - 0.1 * span, np.inf))
    else:
        c0 = resolve_coefficients(start).to_array()[space.coef_index]
    if not space.footage:
        return [c0]
    pts = []
    for th, spin in itertools.product(START_THETA, START_SPIN):
        s0 = centre.copy()
        s0[THETA], s0[DGAMMA] = th, spin
        pts.append(np.concatenate([c0, space.nuisance_from_state(s0)]))
    return pts


@dataclasses.dataclass(frozen=True)
class LeastSquaresFit:
    """The least-squares stage of a fit (before sampling).

    Attributes
    ----------
    stated, stated_optimum : LogPosterior, Optimum
        The posterior with the track's errors as stated, and its optimum (with its Laplace
        covariance).
    logpost, optimum : LogPosterior, Optimum
        The posterior to sample (errors refitted, or ``stated`` itself) and its optimum.
    """

    stated: LogPosterior
    stated_optimum: Optimum
    logpost: LogPosterior
    optimum: Optimum


def least_squares_fit(logpost: LogPosterior, *, start: Coefficients | str | None = None,
                      centre: np.ndarray | None = None, errors: str = "refit") -> LeastSquaresFit:
    """Optimum from :func:`starting_points`; with ``errors="refit"`` the error model is then
    re-estimated from the residuals and the optimum refound, :data:`REFIT_ROUNDS` times."""
    check_errors_mode(errors)
    opt = optimize(logpost, starting_points(logpost, start=start, centre=centre))
    stated, stated_opt = logpost, opt
    if errors == "refit":
        for _ in range(REFIT_ROUNDS):
            logpost, _ = refit_errors(logpost, opt.x)
            opt = optimize(logpost, [opt.x])
    return LeastSquaresFit(stated, stated_opt, logpost, opt)


@contextmanager
def numba_threads(threads: int | None) -> Iterator[None]:
    """Temporarily set numba's thread count for the batch integrator (``None``: unchanged)."""
    if threads is None:
        yield
        return
    import numba

    old = numba.get_num_threads()
    numba.set_num_threads(max(1, min(int(threads), numba.config.NUMBA_NUM_THREADS)))
    try:
        yield
    finally:
        numba.set_num_threads(old)


def fit(data: TrackData | Any, *, initial_state: InitialState | dict | np.ndarray | None = None,
        t0: float | None = None, free: str | Iterable[str] | None = None,
        coefficients: Coefficients | str = "seed",
        priors: dict[str, Any] | str | os.PathLike | None = None, prior_set: str = "default",
        walkers: int = 32,
        steps: int | None = None, max_steps: int = 50_000, check_every: int = 500,
        likelihood: str | None = None, seed: int = 0, start: Coefficients | str | None = None,
        ball: float = 0.1, disc: Disc | None = None, ground: float = 0.0, moves: Any = None,
        straighten: bool = True, errors: str = "refit", threads: int | None = None,
        progress: bool = True, attitude: bool = False) -> Posterior:
    """Sample the posterior of disc coefficients given a 3D track (no files written).

    Parameters
    ----------
    data : TrackData or tracking Track
        The observed track (lab frame, m; times s).
    initial_state : InitialState, mapping or array of 12, optional
        Known throw (state at ``t0``). ``None``: footage mode, the initial state is nuisance
        (``x0 y0 z0 vx0 vy0 vz0 phi0 theta0 dgamma0`` with the priors of
        :mod:`inference.initial`; ``gamma0 dphi0 dtheta0`` are held at 0, which no point track
        can tell apart, see :mod:`inference.parameters`; a prior for one of them frees it).
    t0 : float, optional
        Time of the initial state, s (default: the first data time).
    free : str or sequence of str, optional
        Free coefficients (default ``CL0,CLa,CD0,CDa``); the others are fixed at ``coefficients``.
    coefficients : Coefficients or set name
        The fixed coefficient set (default ``seed``).
    priors : mapping or JSON path, optional
        Per-parameter priors overriding the defaults (see :func:`inference.priors.parse_prior`).
    prior_set : {"default", "thesis"}
        The flat coefficient priors not given in ``priors`` (:data:`inference.priors.PRIOR_SETS`):
        ``default`` covers every shipped coefficient set and keeps drag positive; ``thesis``
        is the seed thesis's box.
    walkers : int
        emcee walkers (>= 2 ndim).
    steps : int, optional
        Fixed chain length; default: run to convergence (``> 50 tau``, tau stable to 1 %).
    max_steps, check_every : int
        Cap and check interval of the convergence run.
    likelihood : {"raw", "smoothed"}, optional
        Which series to fit; default ``raw`` if raw measurements exist, else ``smoothed``.
    seed : int
        Seeds the walker ball and emcee.
    start : Coefficients or set name, optional
        Least-squares start for the free coefficients (default: the mean of the literature sets,
        moved inside the prior support where needed). An explicit start outside the prior
        raises ValueError.
    ball : float
        Initial walker spread in units of the Laplace widths at the optimum.
    disc : Disc, optional
    ground : float
        Ground height, m.
    moves : emcee moves, optional
        Default :func:`inference.sampler.default_moves`: StretchMove for a known throw,
        80 % DEMove + 20 % StretchMove in footage mode.
    straighten : bool
        Footage mode: sample in coordinates where the posterior's ridge along the spin
        ``dgamma0`` is straightened (:mod:`inference.ridge`; volume-preserving, so the
        posterior is unchanged; several times shorter autocorrelation). Ignored otherwise.
    errors : {"refit", "track"}
        ``refit`` (default): re-estimate the measurement errors' covariance (scale and shape, in
        the frame whitened by the track's covariances) and temporal correlation from the
        residuals at the least-squares optimum, refind the optimum and repeat once, then
        sample (:mod:`inference.error_model`); ``track``: use the track's error model as given.
    threads : int, optional
        numba threads for the batch integrator during the fit (default: numba's setting).
        On a busy machine 1 is faster for small ensembles (no parallel barrier waits).
    progress : bool
        tqdm progress bar on stderr.
    attitude : bool
        Fit the track's measured attitudes too (:mod:`inference.attitude`; the raw ones with the
        ``raw`` likelihood), where it has them (``--attitude``). Default False: positions only
        (with the attitude the known-throw calibration's 68 % intervals of the moments hold the
        truth in 61 % of 80, but ``CM0, CMa`` lean one way; see ``docs/attitude.md``).

    Returns
    -------
    Posterior
        With ``warnings`` (:mod:`inference.checks`: the track's, prior edges, misfit, residual
        tests, convergence), each of the fit's own also issued as a Python warning.
    """
    walkers = int(walkers)
    check_errors_mode(errors)
    logpost, data, which, centre = build_posterior(
        data, initial_state=initial_state, t0=t0, free=free, coefficients=coefficients,
        priors=priors, prior_set=prior_set, likelihood=likelihood, disc=disc, ground=ground,
        attitude=attitude)
    if walkers < 2 * logpost.ndim:
        raise ValueError(f"walkers must be at least 2 * ndim = {2 * logpost.ndim}, got {walkers}")
    with numba_threads(threads):
        lsq = least_squares_fit(logpost, start=start, centre=centre, errors=errors)
        logpost, opt, stated = lsq.logpost, lsq.optimum, lsq.stated.likelihood
        checks, found = assess_errors(lsq.stated, lsq.stated_optimum, logpost, opt, errors=errors)
        rng = np.random.default_rng(seed)
        p0 = initial_ball(logpost, opt.x, opt.cov, walkers, rng=rng, scale=ball)
        space = logpost.space
        ridge = None
        if space.footage and straighten and "dgamma0" in space.names:
            ridge = profile_ridge(logpost, opt.x, np.sqrt(np.abs(np.diag(opt.cov))),
                                  space.names.index("dgamma0"))
        target = logpost if ridge is None else ShearedPosterior(logpost, ridge)
        start_y = p0 if ridge is None else ridge.to_sampler(p0)
        t_start = time.perf_counter()
        if moves is None:
            moves = default_moves(footage=space.footage)
        chain = run_sampler(target, start_y, seed=seed, steps=steps, max_steps=max_steps,
                            check_every=check_every, moves=moves, progress=progress)
        wall = time.perf_counter() - t_start
        if ridge is not None:  # the chain in the model's parameters (tau: the sampler's own)
            chain = dataclasses.replace(chain, chain=ridge.from_sampler(chain.chain))
    found += prior_edge_warnings(logpost.priors, chain.samples, opt.x)
    for entry in found:
        warnings.warn(entry["message"], FitWarning, stacklevel=2)
    listed = track_warnings(data)
    if which == "smoothed" and likelihood is None:
        listed.append(warning("smoothed_likelihood", SMOOTHED_MESSAGE, source="fit"))
    listed += found
    if not chain.converged:
        listed.append(warning("not_converged", not_converged_message(chain.steps, chain.tau),
                              source="fit", steps=chain.steps))
    settings = {
        "mode": "footage" if space.footage else "known_throw",
        "free": list(space.free),
        "coefficients": (coefficients if isinstance(coefficients, str)
                         else "custom"),
        "fixed_coefficients": {n: float(v) for n, v in zip(COEFFICIENT_NAMES, space.base, strict=True)
                               if n not in space.free},
        "initial_state": (None if space.footage else
                          InitialState.from_array(space.initial_state).as_dict()),
        "held_initial": ({n: v for n, v in HELD_INITIAL.items() if n not in space.nuisance}
                         if space.footage else None),
        "t0": logpost.likelihood.t0,
        "likelihood": which,
        # per whitened position component where the errors were refitted
        "error_correlation": (None if logpost.likelihood.correlation is None else
                              [correlation_summary(c) for c in logpost.likelihood.correlation]
                              if isinstance(logpost.likelihood.correlation, tuple) else
                              correlation_summary(logpost.likelihood.correlation)),
        "errors": errors,
        "error_model": error_model_summary(stated, logpost.likelihood),
        # one camera: the depth scale's clip-common error, marginalised (inference.common_scale)
        "common_scale": (None if logpost.likelihood.scale is None else
                         {"fraction": logpost.likelihood.scale.fraction,
                          "centre_m": logpost.likelihood.scale.centre.tolist()}),
        "n_samples_fitted": int(logpost.likelihood.t.shape[0]),
        # the measured attitudes (inference.attitude), with their refitted error model
        "attitude": (None if logpost.likelihood.attitude is None else
                     logpost.likelihood.attitude.summary(stated.attitude)),
        "prior_set": prior_set,
        "priors": logpost.priors.to_dict(),
        "walkers": walkers,
        "steps": steps,
        "max_steps": max_steps,
        "check_every": check_every,
        "seed": seed,
        "threads": threads,
        "start": (start if isinstance(start, str) else "literature mean" if start is None else "custom"),
        "ball": ball,
        "moves": describe_moves(moves),
        "straightened_ridge": (None if ridge is None else
                               {"parameter": space.names[ridge.index], "centre": ridge.centre,
                                "bend": dict(zip(space.names, ridge.bend.tolist(), strict=True))}),
        "ground": ground,
        "after_landing": "data after the model's landing compared with its landing point",
    }
    return Posterior(names=space.names, samples=chain.samples, chain=chain, optimum=opt,
                     logpost=logpost, settings=settings, wall_time=wall, warnings=listed,
                     checks=checks)
