"""Temporally correlated measurement errors: exact O(n) whitening of white + AR(1) noise.

The raw 3D points of a track are triangulated from pixel centres whose errors are white noise
(std ``sigma_w``) plus a first-order Gauss-Markov error (stationary std ``sigma_b``, time
constant ``tau``; see :mod:`tracking.smoother`). After the per-sample whitening ``L_i^-1`` of the
likelihood (``S_i = L_i L_i^T`` the raw covariance) each of the three components is a unit-variance
series with correlation

    rho(t_k, t_l) = (1 - f) delta_kl + f exp(-|t_k - t_l| / tau),   f = sigma_b^2 / (sigma_b^2 + sigma_w^2)

(exact when the projection geometry changes little over ``tau``; the white and the correlated
pixel parts propagate to 3D through the same weighted least squares, so ``f`` is the same for
every component). Its Gaussian log-likelihood is evaluated without the dense ``m x m`` matrix by
the scalar Kalman filter of ``e_k = b_k + w_k``::

    phi_k = exp(-(t_k - t_{k-1}) / tau),   Pbar_k = phi_k^2 P_{k-1} + f (1 - phi_k^2),   (P_0^- = f)
    S_k = Pbar_k + (1 - f),   K_k = Pbar_k / S_k,   P_k = (1 - K_k) Pbar_k,
    nu_k = e_k - phi_k bhat_{k-1},   bhat_k = phi_k bhat_{k-1} + K_k nu_k,

whose normalised innovations ``nu_k / sqrt(S_k)`` are iid N(0, 1) (``-1/2 sum nu_k^2 / S_k`` is
the quadratic form ``-1/2 e^T C^-1 e``; ``sum ln S_k = ln det C`` does not depend on the model and is
dropped like the rest of the constant). The gains depend only on the times, so they are computed
once; gaps (longer ``t_k - t_{k-1}``) just decorrelate more. ``f = 0`` is the independent case.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba as nb
import numpy as np


@dataclass(frozen=True)
class ErrorCorrelation:
    """Temporal correlation of unit-variance measurement errors: white + exponential.

    Parameters
    ----------
    fraction : float
        ``f`` in [0, 1): the share of the error variance in the correlated part.
    tau : float
        Correlation time of that part, s (> 0).
    """

    fraction: float
    tau: float

    def __post_init__(self) -> None:
        f, tau = float(self.fraction), float(self.tau)
        if not (np.isfinite(f) and 0.0 <= f < 1.0):
            raise ValueError(f"correlated error fraction must be in [0, 1), got {self.fraction!r} "
                             "(1 would leave no white noise; give a value below 1)")
        if f > 0 and not (np.isfinite(tau) and tau > 0):
            raise ValueError(f"correlation time tau must be a positive number of seconds, got {self.tau!r}")
        object.__setattr__(self, "fraction", f)
        object.__setattr__(self, "tau", tau)

    @property
    def independent(self) -> bool:
        """True when there is no correlated part (``f = 0``)."""
        return self.fraction == 0.0

    def matrix(self, t: np.ndarray) -> np.ndarray:
        """Dense correlation matrix (m, m) at times ``t`` (s); for checks and small cases."""
        t = np.asarray(t, dtype=np.float64)
        dt = np.abs(t[:, None] - t[None, :])
        return (1.0 - self.fraction) * np.eye(len(t)) + self.fraction * np.exp(-dt / self.tau)


class TemporalWhitener:
    """Whitening ``C^-1/2`` (the Kalman innovation form) of series sampled at times ``t``.

    Parameters
    ----------
    t : ndarray, shape (m,)
        Strictly increasing sample times, s.
    correlation : ErrorCorrelation
    """

    def __init__(self, t: np.ndarray, correlation: ErrorCorrelation) -> None:
        t = np.asarray(t, dtype=np.float64).reshape(-1)
        if t.size > 1 and not np.all(np.diff(t) > 0):
            raise ValueError("times must be strictly increasing")
        self.t, self.correlation = t, correlation
        f, m = correlation.fraction, t.shape[0]
        phi = np.zeros(m)
        if f > 0 and m > 1:
            phi[1:] = np.exp(-np.diff(t) / correlation.tau)
        gain, s = np.empty(m), np.empty(m)
        p = 0.0
        for k in range(m):
            pbar = phi[k] ** 2 * p + f * (1.0 - phi[k] ** 2)   # P_0^- = f (phi_0 = 0)
            s[k] = pbar + (1.0 - f)
            gain[k] = pbar / s[k]
            p = (1.0 - gain[k]) * pbar
        self.phi, self.gain, self.s = phi, gain, s
        self._inv_sqrt_s = 1.0 / np.sqrt(s)

    def whiten(self, e: np.ndarray) -> np.ndarray:
        """Normalised innovations of ``e`` (..., m, k) along the time axis ``-2``: iid N(0, 1)."""
        e = np.asarray(e, dtype=np.float64)
        if self.correlation.independent:
            return e.copy()
        m = self.t.shape[0]
        if e.ndim < 2 or e.shape[-2] != m:
            raise ValueError(f"series to whiten must have shape (..., {m}, k), got {e.shape}")
        if e.size == 0:
            return e.copy()
        flat = np.ascontiguousarray(e).reshape(-1, m, e.shape[-1])
        out = np.empty_like(flat)
        _innovations(flat, self.phi, self.gain, self._inv_sqrt_s, out)
        return out.reshape(e.shape)

    def log_det(self) -> float:
        """``ln det C`` of the correlation matrix, ``sum_k ln S_k``."""
        return float(np.sum(np.log(self.s)))


@nb.njit(cache=True, nogil=True)
def _innovations(e, phi, gain, inv_sqrt_s, out):
    """The scalar filter of the module docstring along axis 1 of ``e`` (n, m, k), into ``out``."""
    n, m, k = e.shape
    for a in range(n):
        for j in range(k):
            bhat = 0.0
            for i in range(m):
                pred = phi[i] * bhat             # phi_k bhat_{k-1}
                nu = e[a, i, j] - pred           # nu_k = e_k - phi_k bhat_{k-1}
                bhat = pred + gain[i] * nu       # bhat_k = phi_k bhat_{k-1} + K_k nu_k
                out[a, i, j] = nu * inv_sqrt_s[i]  # nu_k / sqrt(S_k)
