"""The :class:`Posterior` result: samples, summaries, diagnostics, posterior-predictive paths."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from dynamics import simulate_batch

from .likelihood import positions_held_at_landing
from .posterior import LogPosterior
from .sampler import ChainResult, Optimum

#: Percentile levels reported per parameter (besides the median).
PERCENTILES: tuple[float, ...] = (2.5, 16.0, 84.0, 97.5)


@dataclass
class Posterior:
    """Posterior samples of the free parameters and their diagnostics.

    Attributes
    ----------
    names : tuple of str
        Parameter names (free coefficients, then the initial-state nuisance in footage mode).
    samples : ndarray, shape (k, ndim)
        Post-burn-in, thinned, flattened samples.
    chain : ChainResult
        The full chain, log-probabilities, acceptance, tau, burn-in and thinning.
    optimum : Optimum
        The least-squares starting optimum.
    logpost : LogPosterior
        The posterior that was sampled (for predictive checks).
    settings : dict
        Everything needed to reproduce the run (JSON-able).
    wall_time : float
        Seconds spent sampling.
    warnings : list of dict
        ``{"code", "message", "source", ...}`` entries (:mod:`inference.checks`); empty when
        nothing needs checking.
    checks : dict
        The residual tests with the stated and the fitted error model and the refit's widening
        (:func:`inference.checks.assess_errors`).
    """

    names: tuple[str, ...]
    samples: np.ndarray
    chain: ChainResult
    optimum: Optimum
    logpost: LogPosterior
    settings: dict[str, Any] = field(default_factory=dict)
    wall_time: float = float("nan")
    warnings: list[dict[str, Any]] = field(default_factory=list)
    checks: dict[str, Any] = field(default_factory=dict)

    # ------------------------------------------------------------------ summaries
    @property
    def mean(self) -> np.ndarray:
        return self.samples.mean(axis=0)

    @property
    def std(self) -> np.ndarray:
        return self.samples.std(axis=0, ddof=1)

    @property
    def median(self) -> np.ndarray:
        return np.median(self.samples, axis=0)

    @property
    def percentiles(self) -> dict[float, np.ndarray]:
        """``{level: values (ndim,)}`` for the levels in :data:`PERCENTILES`."""
        vals = np.percentile(self.samples, PERCENTILES, axis=0)
        return {lvl: vals[i] for i, lvl in enumerate(PERCENTILES)}

    @property
    def cov(self) -> np.ndarray:
        return np.atleast_2d(np.cov(self.samples, rowvar=False))

    @property
    def corr(self) -> np.ndarray:
        c = self.cov
        s = np.sqrt(np.diag(c))
        return c / np.outer(s, s)

    @property
    def converged(self) -> bool:
        return bool(self.chain.converged)

    @property
    def tau(self) -> np.ndarray:
        return self.chain.tau

    @property
    def acceptance(self) -> float:
        """Mean acceptance fraction over walkers."""
        return float(np.mean(self.chain.acceptance))

    @property
    def n_eff(self) -> np.ndarray:
        return self.chain.n_eff

    def index(self, name: str) -> int:
        return self.names.index(name)

    def __getitem__(self, name: str) -> np.ndarray:
        """Samples of one parameter."""
        return self.samples[:, self.index(name)]

    # ------------------------------------------------------------------ predictive
    def predictive(self, n: int = 50, *, times: np.ndarray | None = None, seed: int = 0
                   ) -> tuple[np.ndarray, np.ndarray]:
        """Posterior-predictive model paths: ``(times (T,), positions (n, T, 3))``, lab frame, m.

        Each path is simulated from one posterior sample; after landing it stays at the landing
        point (as in the likelihood). Failed flights are dropped.
        """
        like = self.logpost.likelihood
        if times is None:
            times = np.linspace(like.t0, like.t[-1], 301)
        times = np.asarray(times, dtype=np.float64)
        rng = np.random.default_rng(seed)
        pick = rng.choice(self.samples.shape[0], size=min(n, self.samples.shape[0]), replace=False)
        states, coefs = self.logpost.space.unpack(self.samples[pick])
        res = simulate_batch(states, times, coefficients=coefs, disc=like.disc, ground=like.ground)
        pos = positions_held_at_landing(res)
        keep = res.ok & np.all(np.isfinite(pos), axis=(1, 2))
        return times, pos[keep]

    # ------------------------------------------------------------------ serialisation
    def to_dict(self) -> dict[str, Any]:
        """JSON-able summary: warnings, per-parameter statistics, correlations, diagnostics
        (with the residual tests), settings."""
        mean, std, med, pct = self.mean, self.std, self.median, self.percentiles
        tau, neff = self.tau, self.n_eff
        params = {}
        for i, n in enumerate(self.names):
            params[n] = {
                "mean": float(mean[i]), "std": float(std[i]), "median": float(med[i]),
                **{f"p{lvl:g}": float(pct[lvl][i]) for lvl in PERCENTILES},
                "tau": _num(tau[i]), "n_eff": _num(neff[i]),
            }
        acc = self.chain.acceptance
        return {
            "warnings": [_jsonable(w) for w in self.warnings],
            "parameters": params,
            "names": list(self.names),
            "correlation": [[float(v) for v in row] for row in self.corr],
            "diagnostics": {
                "converged": self.converged,
                "steps": self.chain.steps,
                "walkers": int(self.chain.chain.shape[1]),
                "burn_in": self.chain.burn,
                "thin": self.chain.thin,
                "n_samples": int(self.samples.shape[0]),
                "acceptance_fraction": float(np.mean(acc)),
                "acceptance_fraction_min": float(np.min(acc)),
                "tau": {n: _num(tau[i]) for i, n in enumerate(self.names)},
                "n_eff": {n: _num(neff[i]) for i, n in enumerate(self.names)},
                "likelihood_evaluations": int(self.logpost.n_evaluations),
                "wall_time_s": float(self.wall_time),
                "optimum": {n: float(v) for n, v in zip(self.names, self.optimum.x, strict=True)},
                "optimum_chi2": float(2.0 * self.optimum.cost),
                "n_data": int(self.logpost.likelihood.n_data),
                "residual_tests": _jsonable(self.checks),
            },
            "settings": self.settings,
        }


def _num(v: float) -> float | None:
    v = float(v)
    return v if np.isfinite(v) else None


def _jsonable(value: Any) -> Any:
    """Plain JSON types: numpy scalars to Python ones, non-finite floats to None."""
    if isinstance(value, dict):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_jsonable(v) for v in value]
    if isinstance(value, bool | np.bool_):
        return bool(value)
    if isinstance(value, int | np.integer):
        return int(value)
    if isinstance(value, float | np.floating):
        return _num(value)
    return value
