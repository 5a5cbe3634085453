"""A scale error common to the whole track: single-camera depth from the disc's apparent size.

One camera measures depth from the apparent size of the disc, and a relative error ``k`` of that
size, set by the disc's look and the same in every frame, moves every point along its ray,
``X' - X = -k (X - C)`` to first order (``C`` the camera centre; see
``tracking.triangulate.size_scale_covariance``, which adds ``fraction^2 (X - C)(X - C)^T`` to each
point's covariance). Per sample that is honest, but the fit's likelihood treats samples as
independent (or correlated over a few frames), so a clip-common ``k`` would count as
``m`` independent draws and the posterior would be too narrow by up to ``sqrt(m)`` in the
directions it moves.

Here ``k ~ N(0, fraction^2)`` is marginalised exactly. With ``d`` the stacked ``y_i - C``
(m x 3, from the data, so it does not depend on the parameters) and ``S`` the covariance of the
other errors, the residual ``r = y - model`` has covariance ``S + fraction^2 d d^T``. If ``W`` is
the whitening of ``S`` (per sample ``L_i^-1``, then in time, :mod:`inference.likelihood`),
``w = W r`` and ``g = W d``, the Woodbury identity gives

    r^T (S + f^2 d d^T)^-1 r = |w|^2 - f^2 (g.w)^2 / (1 + f^2 |g|^2),

which is ``|w - a (e.w) e|^2`` with ``e = g / |g|`` and ``a = 1 - 1 / sqrt(1 + f^2 |g|^2)``: one
more linear whitening step, so least squares, the Laplace covariance and the sampler use it
unchanged. ``ln det`` gains ``ln(1 + f^2 |g|^2)``, which does not depend on the parameters and is
dropped like the rest of the constant. The conditional mean of the scale given the residuals,
``k_hat = f^2 (g.w) / (1 + f^2 |g|^2)``, is what the error-model refit removes before it
estimates the other errors (:mod:`inference.error_model`).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np


@dataclass(frozen=True)
class CommonScale:
    """A relative scale error about ``centre`` shared by every sample of a track.

    Parameters
    ----------
    fraction : float
        Standard deviation of the scale ``k`` (dimensionless, >= 0).
    centre : array of 3
        The point the scale acts about (the camera centre), lab frame, m.
    """

    fraction: float
    centre: np.ndarray

    def __post_init__(self) -> None:
        f = float(self.fraction)
        if not (np.isfinite(f) and 0.0 <= f < 0.5):
            raise ValueError(f"common scale fraction must be in [0, 0.5), got {self.fraction!r}")
        c = np.asarray(self.centre, dtype=np.float64).reshape(-1)
        if c.shape != (3,) or not np.all(np.isfinite(c)):
            raise ValueError(f"common scale centre must be 3 finite coordinates (m), got {self.centre!r}")
        object.__setattr__(self, "fraction", f)
        object.__setattr__(self, "centre", c)

    @classmethod
    def from_summary(cls, summary: Mapping[str, Any] | None) -> CommonScale | None:
        """The ``size_systematic`` entry of a ``track.json`` summary (``{"fraction", "centre_m"}``),
        or None when there is none (stereo), its fraction is 0, or it names no centre."""
        entry = summary.get("size_systematic") if isinstance(summary, Mapping) else None
        if not isinstance(entry, Mapping) or not entry.get("fraction") or "centre_m" not in entry:
            return None
        return cls(float(entry["fraction"]), np.asarray(entry["centre_m"], dtype=np.float64))

    def point_covariance(self, points: np.ndarray) -> np.ndarray:
        """Each point's share of the scale error, ``fraction^2 (X - C)(X - C)^T`` (n, 3, 3), m^2."""
        d = np.asarray(points, dtype=np.float64) - self.centre
        return self.fraction**2 * np.einsum("ni,nj->nij", d, d)

    def remove_from(self, points: np.ndarray, sigma: np.ndarray, cov: np.ndarray | None
                    ) -> tuple[np.ndarray, np.ndarray | None]:
        """``(sigma, cov)`` of the other errors: the stated ones minus :meth:`point_covariance`.

        Where only variances are stated (``cov`` None, or every ``cov`` diagonal, as read from
        the sigma columns of a CSV) only the share's variances are subtracted.
        Raises ValueError where what is left is not a positive (definite) variance: then the
        stated errors did not include this scale term.
        """
        share = self.point_covariance(points)
        if cov is not None and np.any(cov - np.einsum("kii,ij->kij", cov, np.eye(3))):
            rest = np.asarray(cov, dtype=np.float64) - share
            try:
                np.linalg.cholesky(rest)
            except np.linalg.LinAlgError:
                raise ValueError("the stated covariances do not include the common scale term "
                                 "(subtracting it leaves a matrix that is not positive "
                                 "definite); give the track's own covariances") from None
            return np.sqrt(np.einsum("kii->ki", rest)), rest
        var = np.asarray(sigma, dtype=np.float64) ** 2 - np.einsum("kii->ki", share)
        if not np.all(var > 0):
            raise ValueError("the stated sigmas do not include the common scale term (subtracting "
                             "it leaves a non-positive variance); give the track's own sigmas")
        return np.sqrt(var), None if cov is None else np.einsum("ki,ij->kij", var, np.eye(3))


class ScaleMarginal:
    """The extra whitening step of a marginalised :class:`CommonScale` (see the module docstring).

    Parameters
    ----------
    g : ndarray, shape (k,)
        The whitened scale direction ``W (y - C)``, flattened like the whitened residuals.
    fraction : float
        Standard deviation of the scale.
    """

    def __init__(self, g: np.ndarray, fraction: float) -> None:
        g = np.asarray(g, dtype=np.float64).reshape(-1)
        gg = float(g @ g)
        self.fraction = float(fraction)
        self.q = 1.0 + self.fraction**2 * gg                   # 1 + f^2 |g|^2
        self.g = g
        self.e = g / np.sqrt(gg) if gg > 0 else np.zeros_like(g)
        self.a = 1.0 - 1.0 / np.sqrt(self.q)

    def whiten(self, w: np.ndarray) -> np.ndarray:
        """``w - a (e.w) e`` for whitened residuals ``w`` (n, k): ``|.|^2`` is the marginal chi^2."""
        w = np.asarray(w, dtype=np.float64)
        return w - self.a * (w @ self.e)[..., None] * self.e

    def conditional_scale(self, w: np.ndarray) -> np.ndarray:
        """Posterior mean of ``k`` in ``r = k (y - C) + other errors`` given the whitened
        residuals ``w`` (n, k): ``f^2 (g.w) / q`` (n,)."""
        return self.fraction**2 * (np.asarray(w, dtype=np.float64) @ self.g) / self.q
