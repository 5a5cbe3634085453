"""The log-posterior ``ln P(theta | X) = ln prior(theta) + ln L(X | theta)`` (seed eq. 24).

Evaluated for a whole ensemble of walkers at once: one :func:`dynamics.simulate_batch` call
per evaluation, only for walkers inside the prior support. Any failed or non-finite flight
gives ``-inf`` (never ``nan``), so emcee rejects it.
"""

from __future__ import annotations

import numpy as np

from .likelihood import TrackLikelihood
from .parameters import ParameterSpace
from .priors import PriorSet


class LogPosterior:
    """Vectorised log-posterior over walker positions.

    Parameters
    ----------
    space : ParameterSpace
        Which coefficients are free, the fixed set, and the initial state (or footage mode).
    priors : PriorSet
        One prior per name in ``space.names``.
    likelihood : TrackLikelihood
        The observed series and forward model.
    """

    def __init__(self, space: ParameterSpace, priors: PriorSet, likelihood: TrackLikelihood) -> None:
        if tuple(priors.names) != tuple(space.names):
            raise ValueError("priors and parameter space name different parameters")
        self.space = space
        self.priors = priors
        self.likelihood = likelihood
        self.n_evaluations = 0

    @property
    def names(self) -> tuple[str, ...]:
        return self.space.names

    @property
    def ndim(self) -> int:
        return self.space.ndim

    def __call__(self, theta: np.ndarray) -> np.ndarray:
        """ln P for each row of ``theta`` (n, ndim) -> (n,); ``-inf`` outside the prior or on failure."""
        theta = np.atleast_2d(np.asarray(theta, dtype=np.float64))
        lp = self.priors.log_prob(theta)
        inside = np.isfinite(lp)
        out = np.full(theta.shape[0], -np.inf)
        if inside.any():
            states, coefs = self.space.unpack(theta[inside])
            ll = self.likelihood.log_like(states, coefs)
            self.n_evaluations += int(inside.sum())
            out[inside] = lp[inside] + ll
        out[~np.isfinite(out)] = -np.inf
        return out

    def predict(self, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Model positions at the data times for rows of ``theta``: ``(n, m, 3)`` and ``ok (n,)``."""
        states, coefs = self.space.unpack(theta)
        return self.likelihood.predict(states, coefs)

    def residuals(self, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Least-squares residuals ``[whitened data residuals, Gaussian-prior residuals]``.

        Returns ``(residuals (n, k), ok (n,))``; ``0.5 * sum(residuals**2) = -ln P`` up to a
        constant inside flat-prior bounds.
        """
        theta = np.atleast_2d(np.asarray(theta, dtype=np.float64))
        pos, att, ok = self.likelihood.model(*self.space.unpack(theta))
        w = self.likelihood.whitened(pos, att)
        pr = ((theta - self.priors.mean) / self.priors.sigma)[:, self.priors.gauss]
        return np.concatenate([w, pr], axis=1), ok
