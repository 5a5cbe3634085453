"""The one adapter between the sweep and the posterior (:func:`inference.fit`).

Everything the sweep needs from a posterior goes through :func:`fit_observation`, which
returns a :class:`PosteriorSummary`. The posterior itself is ``inference``'s; this module
only translates an :class:`~synthetic_video.sweep.observe.Observation` into its input and its
``Posterior`` into the numbers a ``runs.csv`` row holds.
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from .observe import Observation

#: Percentiles stored per free parameter, %.
PERCENTILES: tuple[float, ...] = (2.5, 16.0, 50.0, 84.0, 97.5)


@dataclass(frozen=True)
class PosteriorSummary:
    """What one fit contributes to a row.

    Attributes
    ----------
    names : tuple of str
        Free parameters, in order.
    mean, std : ndarray, shape (p,)
    percentiles : ndarray, shape (len(PERCENTILES), p)
        At :data:`PERCENTILES`.
    converged : bool
        The sampler's own convergence verdict.
    tau_max : float
        Largest integrated autocorrelation time over the parameters, steps (``nan`` if unknown).
    acceptance : float
        Mean acceptance fraction.
    method : str
        Which posterior produced it.
    """

    names: tuple[str, ...]
    mean: np.ndarray
    std: np.ndarray
    percentiles: np.ndarray
    converged: bool
    tau_max: float
    acceptance: float
    method: str


def n_fitted(n_free: int, *, known_throw: bool) -> int:
    """Number of fitted quantities: the free coefficients, plus the 12 initial-state
    nuisance parameters when the throw is not known (footage mode)."""
    return n_free + (0 if known_throw else 12)


def min_frames(n_free: int, *, known_throw: bool) -> int:
    """Fewest in-flight frames for an identifiable fit: 3 per fitted quantity (as ``inference``)."""
    return 3 * n_fitted(n_free, known_throw=known_throw)


def _percentile_array(post: Any, names: Sequence[str]) -> np.ndarray:
    """``(len(PERCENTILES), p)`` from ``Posterior.percentiles`` (``{level: values}``, the 50 %
    level from ``Posterior.median`` when absent)."""
    pct = post.percentiles
    out = np.empty((len(PERCENTILES), len(names)))
    for i, q in enumerate(PERCENTILES):
        hit = [v for k, v in pct.items() if float(k) == q]
        if hit:
            out[i] = np.asarray(hit[0], dtype=np.float64)
        elif q == 50.0:
            out[i] = np.asarray(post.median, dtype=np.float64)
        else:
            raise KeyError(f"the posterior reports no {q:g} % percentile")
    return out


def _inference_api() -> tuple[Any, Any]:
    """``(inference.fit, inference.TrackData)``, the posterior's public API."""
    import inference

    fit = getattr(inference, "fit", None)
    data = getattr(inference, "TrackData", None)
    if not callable(fit) or data is None:
        raise ImportError("the inference package does not export fit and TrackData")
    return fit, data


def _scalar(value: Any, reduce: Any = np.max) -> float:
    if value is None:
        return float("nan")
    arr = np.asarray(value, dtype=np.float64)
    return float(reduce(arr)) if arr.size else float("nan")


def fit_observation(obs: Observation, *, free: Sequence[str], coefficients: str,
                    initial_state: dict[str, float] | None, walkers: int, steps: int,
                    seed: int, attitude: bool = False) -> PosteriorSummary:
    """Posterior of the free coefficients given one observation, via :func:`inference.fit`.

    Parameters
    ----------
    obs : Observation
        The data (lab frame, m, s).
    free : sequence of str
        Free coefficients (Hummel names).
    coefficients : str
        Literature set fixing the other coefficients.
    initial_state : dict or None
        The known throw (direct mode) or ``None`` (footage mode: the initial state is fitted).
    walkers, steps : int
        emcee ensemble size and fixed chain length.
    seed : int
        Sampler seed.
    attitude : bool
        Fit the measured attitude too (the track's, or the observation's ``attitude``).
    """
    fit, track_data = _inference_api()
    if obs.track is not None:
        data = obs.track
    else:
        att = None
        if obs.attitude is not None:
            from inference import AttitudeData

            att = AttitudeData(obs.t, obs.attitude, np.tile(np.eye(2) * obs.attitude_sigma**2,
                                                            (len(obs.t), 1, 1)))
        data = track_data(t=obs.t, positions=obs.positions, sigma=obs.sigma, attitude=att)
    with warnings.catch_warnings():
        # a fixed-length chain warns when not converged; the row records ``converged`` instead
        warnings.simplefilter("ignore", RuntimeWarning)
        post = fit(data, free=tuple(free), coefficients=coefficients, initial_state=initial_state,
                   walkers=int(walkers), steps=int(steps), seed=int(seed), progress=False,
                   attitude=attitude)
    names = tuple(post.names)
    idx = [names.index(p) for p in free]
    mean = np.asarray(post.mean, dtype=np.float64)[idx]
    std = np.asarray(post.std, dtype=np.float64)[idx]
    pct = _percentile_array(post, names)[:, idx]
    return PosteriorSummary(names=tuple(free), mean=mean, std=std, percentiles=pct,
                            converged=bool(post.converged), tau_max=_scalar(post.tau),
                            acceptance=_scalar(post.acceptance, np.mean), method="inference.fit")

