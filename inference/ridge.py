"""Straightening the curved ridge of the footage-mode posterior before sampling.

In footage mode the spin ``dgamma0`` is seen only through the gyroscopic precession it sets
(the roll and pitch drift at ``M / (Izz r)``) while the lift and drag depend on the angle of
attack, which the pitching moment also sets. Along the spin, the best-fitting values of the
other parameters therefore move on a *curve*: the lateral ones (``y0 vy0 phi0``) are linear in
``1 / r``, the longitudinal ones (``CL0 CD0 theta0``) in ``r``. The posterior is a thin ridge
(conditional widths ~1 % of the marginal ones) bent by a fraction of a marginal width over
+-3 sigma of ``r``, which is enough to slow the affine-invariant sampler (which straight ridges
do not) by several times.

:class:`RidgeTransform` removes the bend to second order with a volume-preserving shear,

    y = theta - b (theta_k - c)^2,        theta = y + b (y_k - c)^2,        b_k = 0,

where ``k`` is the ridge parameter, ``c`` its value at the optimum, and ``b`` the curvature of
the *profile* (the optimum of the others with ``theta_k`` held) measured at ``c +- h``:

    b = (theta*(c + h) + theta*(c - h) - 2 theta*(c)) / (2 h^2).

The Jacobian is triangular with unit diagonal (det = 1), so the density in ``y`` is the density
in ``theta`` (flat priors stay flat, no correction term). emcee samples ``y``; the chain is
mapped back to ``theta`` for every output.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import least_squares

from .posterior import LogPosterior
from .sampler import FAILED_RESIDUAL, residual_vector


@dataclass(frozen=True)
class RidgeTransform:
    """The shear ``y = theta - bend (theta_k - centre)^2`` (see the module docstring).

    Attributes
    ----------
    index : int
        The ridge parameter ``k`` (column of the parameter vector).
    centre : float
        Its value at the optimum, in its units.
    bend : ndarray, shape (ndim,)
        Profile curvature per parameter, units of that parameter per unit of ``theta_k``
        squared; ``bend[index] == 0``.
    """

    index: int
    centre: float
    bend: np.ndarray

    def _shift(self, x: np.ndarray) -> np.ndarray:
        d = x[..., self.index] - self.centre
        return self.bend * (d * d)[..., None]

    def to_sampler(self, theta: np.ndarray) -> np.ndarray:
        """``y`` for parameter vectors ``theta (..., ndim)``."""
        theta = np.asarray(theta, dtype=np.float64)
        return theta - self._shift(theta)

    def from_sampler(self, y: np.ndarray) -> np.ndarray:
        """``theta`` for sampler coordinates ``y (..., ndim)`` (exact inverse: ``y_k = theta_k``)."""
        y = np.asarray(y, dtype=np.float64)
        return y + self._shift(y)


class ShearedPosterior:
    """``log p(theta(y))``: the posterior seen in the sampler's coordinates (det J = 1)."""

    def __init__(self, logpost: LogPosterior, ridge: RidgeTransform) -> None:
        self.logpost = logpost
        self.ridge = ridge

    def __call__(self, y: np.ndarray) -> np.ndarray:
        return self.logpost(self.ridge.from_sampler(np.atleast_2d(y)))


def profile_ridge(logpost: LogPosterior, x: np.ndarray, sigma: np.ndarray, index: int, *,
                  span: float = 2.0, max_nfev: int = 60) -> RidgeTransform | None:
    """Measure the ridge's bend along parameter ``index`` from the profile at ``x +- span sigma``.

    Parameters
    ----------
    logpost : LogPosterior
    x : ndarray, shape (ndim,)
        The least-squares optimum.
    sigma : ndarray, shape (ndim,)
        Laplace widths at ``x`` (scales the search; ``sigma[index]`` sets the step ``h``).
    index : int
        The ridge parameter.
    span : float
        ``h = span * sigma[index]``.

    Returns
    -------
    RidgeTransform or None
        ``None`` when a profile point cannot be found (the model fails there, the step leaves
        the prior support, or the search stops at its box of 50 sigma): the sampler then runs in
        the original coordinates.
    """
    x = np.asarray(x, dtype=np.float64)
    h = span * float(sigma[index])
    low, high = logpost.priors.low, logpost.priors.high
    if not (h > 0 and low[index] < x[index] - h and x[index] + h < high[index]):
        return None
    keep = np.delete(np.arange(x.shape[0]), index)
    scale = np.where(sigma[keep] > 0, sigma[keep], 1.0)
    lo = np.maximum(low[keep], x[keep] - 50 * scale)
    hi = np.minimum(high[keep], x[keep] + 50 * scale)
    points = []
    for value in (x[index] - h, x[index] + h):
        def fun(p: np.ndarray, value: float = value) -> np.ndarray:
            return residual_vector(logpost, np.insert(p, index, value))

        start = np.clip(x[keep], lo, hi)
        try:
            sol = least_squares(fun, start, bounds=(lo, hi), x_scale=scale, method="trf",
                                max_nfev=max_nfev)
        except ValueError:
            return None
        if not np.all(np.isfinite(sol.x)) or sol.cost >= 0.1 * FAILED_RESIDUAL**2:  # a failed flight
            return None
        boxed = (lo > low[keep]) & np.isclose(sol.x, lo) | (hi < high[keep]) & np.isclose(sol.x, hi)
        if np.any(boxed):           # stopped at the 50-sigma search box: not a profile point
            return None
        points.append(np.insert(sol.x, index, value))
    bend = (points[0] + points[1] - 2.0 * x) / (2.0 * h * h)
    bend[index] = 0.0
    return RidgeTransform(index=int(index), centre=float(x[index]), bend=bend)
