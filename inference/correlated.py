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

A second, slower exponential (share ``f_s``, time constant ``tau_s``; the disc attitude's
errors, :mod:`inference.attitude`) makes the correlation

    rho(t_k, t_l) = (1 - f - f_s) delta_kl + f exp(-|dt| / tau) + f_s exp(-|dt| / tau_s),

and the filter two-state: ``b_k = (b1_k, b2_k)``, ``F_k = diag(phi_k, phi_s,k)``,
``Q_k = diag(f (1 - phi_k^2), f_s (1 - phi_s,k^2))``, ``e_k = b1_k + b2_k + w_k``, so
``S_k = 1^T Pbar_k 1 + (1 - f - f_s)``, ``K_k = Pbar_k 1 / S_k``, ``P_k = Pbar_k - K_k K_k^T S_k``
and ``nu_k = e_k - 1^T F_k bhat_{k-1}``: still O(n), gains once per set of times.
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
    slow_fraction : float
        ``f_s``: the share of a second, slow correlated part (default 0: none); ``f + f_s < 1``.
    slow_tau : float
        Its correlation time, s (> 0).
    """

    fraction: float
    tau: float
    slow_fraction: float = 0.0
    slow_tau: float = 1.0

    def __post_init__(self) -> None:
        f, tau = float(self.fraction), float(self.tau)
        fs, tau_s = float(self.slow_fraction), float(self.slow_tau)
        if not (np.isfinite(f) and np.isfinite(fs) and f >= 0.0 and fs >= 0.0 and f + fs < 1.0):
            raise ValueError(f"correlated error fractions must be >= 0 with a sum below 1, got "
                             f"{self.fraction!r} and {self.slow_fraction!r} (1 would leave no "
                             "white noise; give values below 1)")
        for share, name, value in ((f, "tau", tau), (fs, "slow_tau", tau_s)):
            if share > 0 and not (np.isfinite(value) and value > 0):
                raise ValueError(f"correlation time {name} must be a positive number of seconds, "
                                 f"got {value!r}")
        for name, value in (("fraction", f), ("tau", tau), ("slow_fraction", fs), ("slow_tau", tau_s)):
            object.__setattr__(self, name, value)

    @classmethod
    def from_dict(cls, value: dict) -> ErrorCorrelation:
        """From a ``track.json`` entry ``{"fraction", "tau_s"[, "slow_fraction", "slow_tau_s"]}``."""
        return cls(float(value["fraction"]), float(value["tau_s"]),
                   float(value.get("slow_fraction", 0.0)), float(value.get("slow_tau_s", 1.0)))

    @property
    def independent(self) -> bool:
        """True when there is no correlated part (``f = f_s = 0``)."""
        return self.fraction == 0.0 and self.slow_fraction == 0.0

    def matrix(self, t: np.ndarray) -> np.ndarray:
        """Dense correlation matrix (m, m) at times ``t`` (s); for checks and small cases."""
        t = np.asarray(t, dtype=np.float64)
        dt = np.abs(t[:, None] - t[None, :])
        white = 1.0 - self.fraction - self.slow_fraction
        out = white * np.eye(len(t)) + self.fraction * np.exp(-dt / self.tau)
        if self.slow_fraction > 0:
            out += self.slow_fraction * np.exp(-dt / self.slow_tau)
        return out


def correlation_summary(corr: ErrorCorrelation | None) -> dict:
    """``{"fraction", "tau_s", "slow_fraction", "slow_tau_s"}`` of a correlation (None: white;
    a time constant is None where its share is 0)."""
    return {"fraction": 0.0 if corr is None else corr.fraction,
            "tau_s": None if corr is None or corr.fraction == 0 else corr.tau,
            "slow_fraction": 0.0 if corr is None else corr.slow_fraction,
            "slow_tau_s": None if corr is None or corr.slow_fraction == 0 else corr.slow_tau}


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
        c, m = correlation, t.shape[0]
        share = np.array([c.fraction, c.slow_fraction])
        phi = np.zeros((m, 2))
        for j, tau in enumerate((c.tau, c.slow_tau)):
            if share[j] > 0 and m > 1:
                phi[1:, j] = np.exp(-np.diff(t) / tau)
        gain, s = np.empty((m, 2)), np.empty(m)
        _gains(phi, share, gain, s)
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
def _gains(phi, share, gain, s):
    """Gains ``K_k`` (m, 2) and innovation variances ``S_k`` (m,) of the two-state filter of the
    module docstring (``share = (f, f_s)``; ``phi`` (m, 2), ``phi_0 = 0``)."""
    p11 = p12 = p22 = 0.0
    white = 1.0 - share[0] - share[1]
    for k in range(phi.shape[0]):
        a, b = phi[k, 0], phi[k, 1]
        # Pbar = F P F^T + Q   (P_0^- = diag(f, f_s))
        q11 = a * a * p11 + share[0] * (1.0 - a * a)
        q12 = a * b * p12
        q22 = b * b * p22 + share[1] * (1.0 - b * b)
        s[k] = q11 + 2.0 * q12 + q22 + white          # S = 1^T Pbar 1 + (1 - f - f_s)
        g1 = (q11 + q12) / s[k]                       # K = Pbar 1 / S
        g2 = (q12 + q22) / s[k]
        gain[k, 0], gain[k, 1] = g1, g2
        p11 = q11 - g1 * g1 * s[k]                    # P = Pbar - K K^T S
        p12 = q12 - g1 * g2 * s[k]
        p22 = q22 - g2 * g2 * s[k]


@nb.njit(cache=True, nogil=True)
def _innovations(e, phi, gain, inv_sqrt_s, out):
    """The filter of the module docstring along axis 1 of ``e`` (n, m, k), into ``out``
    (``phi``, ``gain`` (m, 2): the fast and the slow part)."""
    n, m, k = e.shape
    for a in range(n):
        for j in range(k):
            b1 = 0.0
            b2 = 0.0
            for i in range(m):
                p1 = phi[i, 0] * b1              # F_k bhat_{k-1}
                p2 = phi[i, 1] * b2
                nu = e[a, i, j] - p1 - p2        # nu_k = e_k - 1^T F_k bhat_{k-1}
                b1 = p1 + gain[i, 0] * nu        # bhat_k = F_k bhat_{k-1} + K_k nu_k
                b2 = p2 + gain[i, 1] * nu
                out[a, i, j] = nu * inv_sqrt_s[i]  # nu_k / sqrt(S_k)
