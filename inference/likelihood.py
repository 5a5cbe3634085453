"""Gaussian likelihood of a 3D track given model flights from the dynamics batch integrator.

For data positions ``y_i`` (lab frame, m) with covariance ``S_i`` and model positions
``m_i(theta)`` at the same times::

    ln L(theta) = -1/2 sum_i r_i^T S_i^-1 r_i,     r_i = y_i - m_i(theta)

(the constant ``-1/2 sum ln det(2 pi S_i)`` is dropped). ``S_i = diag(sigma_i^2)`` unless a
full covariance is given; residuals are whitened with ``L_i^-1`` where ``S_i = L_i L_i^T``.

With an :class:`~inference.correlated.ErrorCorrelation` the samples are not independent: each
component of the per-sample whitened residuals ``u_i = L_i^-1 r_i`` is a series with correlation
``(1 - f) delta + f exp(-|dt| / tau)`` and ``ln L = -1/2 sum_components u^T C^-1 u``, evaluated in
O(m) by :class:`~inference.correlated.TemporalWhitener` (``u -> C^-1/2 u``); with three of
them (the refitted errors, :mod:`inference.error_model`) each component has its own. Without it (or
``f = 0``) the independent likelihood above is used unchanged. With a
:class:`~inference.common_scale.CommonScale` (a single camera's clip-common depth scale) that
scale is marginalised exactly by one more whitening step (:class:`~inference.common_scale.ScaleMarginal`).

After the model disc lands (first downward crossing of ``z = ground``) it stays at its landing
point, so data samples later than the model's landing time are compared with the model's
landing position. This matches a disc that lies where it fell, and keeps the likelihood
continuous in ``theta`` (the flight reaches the landing point at the landing time).

With an :class:`~inference.attitude.AttitudeTerm` the measured roll and pitch are a second,
independent block of whitened residuals from the same simulated flights (``-2 ln L`` is the sum
of both blocks' squares; :mod:`inference.attitude`).
"""

from __future__ import annotations

from collections.abc import Callable
from functools import partial

import numpy as np

from dynamics import BatchResult, Disc, simulate_batch
from dynamics.state import THETA, THETA_LIMIT, Z

from .attitude import AttitudeTerm, landed_attitude
from .common_scale import CommonScale, ScaleMarginal
from .correlated import ErrorCorrelation, TemporalWhitener

#: Integrator tolerances of the forward model. Against a tight-tolerance reference they give
#: position errors of ~3e-8 m on the thesis throw (see ``tests/test_inference_inputs.py``),
#: 1e-4 of a 0.3 mm tracking sigma and 1e-6 of the thesis's 5 cm, at about half the cost of
#: the integrator's default tolerances.
MODEL_RTOL = 1e-4
MODEL_ATOL = 1e-5


def positions_held_at_landing(res: BatchResult, *, first: int = 0,
                              index: np.ndarray | None = None) -> np.ndarray:
    """Model positions (n, T - first, 3), m, from sample ``first`` on (or at the sample indices
    ``index``); samples after a flight's landing are its landing point (a landed disc stays
    where it landed)."""
    idx = np.arange(first, res.states.shape[1]) if index is None else np.asarray(index)
    pos = res.states[:, idx, 0:3]
    after = idx[None, :] >= res.n_valid[:, None]
    return np.where(after[:, :, None], res.landing_state[:, None, 0:3], pos)


class TrackLikelihood:
    """Forward model and Gaussian likelihood for one observed series.

    Parameters
    ----------
    t : ndarray, shape (m,)
        Observation times, s, strictly increasing.
    positions : ndarray, shape (m, 3)
        Observed lab positions, m.
    sigma : ndarray, shape (m, 3)
        Per-axis standard deviations, m (used when ``cov`` is None).
    cov : ndarray, shape (m, 3, 3), optional
        Full per-sample covariances, m^2.
    t0 : float
        Time of the initial state, s (``<= t[0]``).
    disc : Disc, optional
    ground : float
        Ground height, m.
    simulator : callable, optional
        The batch integrator, with the signature of :func:`dynamics.simulate_batch` (default:
        it at ``MODEL_RTOL`` / ``MODEL_ATOL``); benchmarks swap in the scipy reference.
    correlation : ErrorCorrelation or a tuple of three, optional
        Temporal correlation of the (per-sample whitened) errors: one for the three components,
        or one each (x, y given x, z given x and y); None: independent samples.
    scale : CommonScale, optional
        A relative scale error about a point shared by every sample, marginalised; ``sigma`` /
        ``cov`` are then the other errors only (:meth:`CommonScale.remove_from`).
    attitude : AttitudeTerm, optional
        Measured attitudes compared with the same flights (times ``>= t0``).
    """

    def __init__(self, t: np.ndarray, positions: np.ndarray, sigma: np.ndarray,
                 cov: np.ndarray | None = None, *, t0: float, disc: Disc | None = None,
                 ground: float = 0.0, simulator: Callable[..., BatchResult] | None = None,
                 correlation: ErrorCorrelation | tuple[ErrorCorrelation, ...] | None = None,
                 scale: CommonScale | None = None, attitude: AttitudeTerm | None = None) -> None:
        self.simulator = (partial(simulate_batch, rtol=MODEL_RTOL, atol=MODEL_ATOL)
                          if simulator is None else simulator)
        self.t = np.asarray(t, dtype=np.float64)
        self.y = np.asarray(positions, dtype=np.float64)
        self.sigma = np.asarray(sigma, dtype=np.float64)
        self.cov = None if cov is None else np.asarray(cov, dtype=np.float64)
        self.t0 = float(t0)
        if self.t0 > self.t[0]:
            raise ValueError(f"the initial state time t0 = {self.t0:g} s is after the first "
                             f"data sample ({self.t[0]:g} s)")
        self.disc = disc
        self.ground = float(ground)
        # Simulate from t0; drop the t0 sample when it is not itself a data time.
        self.offset = 0 if self.t0 == self.t[0] else 1
        self.sim_times = self.t if self.offset == 0 else np.concatenate([[self.t0], self.t])
        self.attitude = attitude
        self._pos_index = self._att_index = None
        if attitude is not None:
            if attitude.t[0] < self.t0:
                raise ValueError(f"the first attitude sample ({attitude.t[0]:g} s) is before the "
                                 f"initial state time t0 = {self.t0:g} s")
            self.sim_times = np.union1d(self.sim_times, attitude.t)
            self._pos_index = np.searchsorted(self.sim_times, self.t)
            self._att_index = np.searchsorted(self.sim_times, attitude.t)
        if self.cov is None:
            self._winv = None
        else:
            self._winv = np.linalg.inv(np.linalg.cholesky(self.cov))   # L_i^-1, (m, 3, 3)
        self.correlation = correlation
        # one temporal correlation for the three whitened components, or one each
        corr = correlation if isinstance(correlation, tuple) else (correlation,)
        self._temporal = [None if c is None or c.independent else TemporalWhitener(self.t, c)
                          for c in corr]
        self.scale = scale
        self._marginal = None
        if scale is not None and scale.fraction > 0:
            self._scale_dir = self._per_sample((self.y - scale.centre)[None])   # L_i^-1 (y_i - C)
            self._marginal = ScaleMarginal(self._in_time(self._scale_dir)[0], scale.fraction)

    def with_errors(self, sigma_u: np.ndarray,
                    correlation: ErrorCorrelation | tuple[ErrorCorrelation, ...] | None
                    ) -> TrackLikelihood:
        """The same data and model with covariances ``L_i sigma_u L_i^T`` and ``correlation``.

        ``sigma_u`` (3, 3) is the covariance of the residuals whitened by the current
        covariances ``S_i = L_i L_i^T`` (see :mod:`inference.error_model`).
        """
        sigma_u = np.asarray(sigma_u, dtype=np.float64)
        L = (np.linalg.cholesky(self.cov) if self.cov is not None
             else self.sigma[:, :, None] * np.eye(3)[None])
        cov = L @ sigma_u[None] @ np.transpose(L, (0, 2, 1))
        cov = 0.5 * (cov + np.transpose(cov, (0, 2, 1)))
        sigma = np.sqrt(np.diagonal(cov, axis1=1, axis2=2))
        return TrackLikelihood(self.t, self.y, sigma, cov, t0=self.t0, disc=self.disc,
                               ground=self.ground, simulator=self.simulator, correlation=correlation,
                               scale=self.scale, attitude=self.attitude)

    def with_attitude(self, attitude: AttitudeTerm | None) -> TrackLikelihood:
        """The same positions and errors with the attitude term ``attitude`` (None: without)."""
        return TrackLikelihood(self.t, self.y, self.sigma, self.cov, t0=self.t0, disc=self.disc,
                               ground=self.ground, simulator=self.simulator,
                               correlation=self.correlation, scale=self.scale, attitude=attitude)

    @property
    def n_data(self) -> int:
        """Number of scalar observations (3 per position sample, 2 per attitude)."""
        return 3 * self.t.shape[0] + (0 if self.attitude is None else self.attitude.n_data)

    def predict(self, states: np.ndarray, coefs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Model positions at the data times, ``(positions (n, m, 3), ok (n,))``.

        ``ok`` is False for flights that failed, started under the ground or at the Euler
        singularity, or stopped before the last data time without landing; their positions
        are ``nan``.
        """
        pos, _, ok = self.model(states, coefs)
        return pos, ok

    def model(self, states: np.ndarray, coefs: np.ndarray
              ) -> tuple[np.ndarray, np.ndarray | None, np.ndarray]:
        """:meth:`predict` and the model attitudes at the attitude times: ``(positions (n, m, 3),
        attitudes (n, m_att, 2) rad or None without an attitude term, ok (n,))``."""
        states = np.atleast_2d(states)
        coefs = np.atleast_2d(coefs)
        n, m = states.shape[0], self.t.shape[0]
        out = np.full((n, m, 3), np.nan)
        att = None if self.attitude is None else np.full((n, len(self.attitude.t), 2), np.nan)
        usable = (np.all(np.isfinite(states), axis=1) & np.all(np.isfinite(coefs), axis=1)
                  & (states[:, Z] >= self.ground) & (np.abs(states[:, THETA]) < THETA_LIMIT))
        ok = np.zeros(n, dtype=bool)
        idx = np.flatnonzero(usable)
        if idx.size == 0:
            return out, att, ok
        try:
            res = self.simulator(states[idx], self.sim_times, coefficients=coefs[idx],
                                 disc=self.disc, ground=self.ground)
        except (ValueError, RuntimeError, FloatingPointError, ZeroDivisionError):
            return out, att, ok
        pos = positions_held_at_landing(res, first=self.offset, index=self._pos_index)
        good = (np.asarray(res.ok, dtype=bool)
                & (res.landed | (res.n_valid >= self.sim_times.shape[0]))
                & np.all(np.isfinite(pos), axis=(1, 2)))
        out[idx] = np.where(good[:, None, None], pos, np.nan)
        if att is not None:
            a = landed_attitude(res.states, res.n_valid, res.landing_state, self._att_index)
            good &= np.all(np.isfinite(a), axis=(1, 2))
            att[idx] = np.where(good[:, None, None], a, np.nan)
        ok[idx] = good
        return out, att, ok

    def _per_sample(self, r: np.ndarray) -> np.ndarray:
        """``L_i^-1 r_i`` for residual-like arrays (n, m, 3)."""
        if self._winv is None:
            return r / self.sigma[None, :, :]
        return np.einsum("mij,nmj->nmi", self._winv, r)

    def _in_time(self, u: np.ndarray) -> np.ndarray:
        """``C^-1/2`` in time of per-sample whitened ``u`` (n, m, 3), flattened to (n, 3 m)."""
        if len(self._temporal) == 1:
            if self._temporal[0] is not None:
                u = self._temporal[0].whiten(u)
        else:
            u = np.concatenate([u[..., j:j + 1] if tw is None else tw.whiten(u[..., j:j + 1])
                                for j, tw in enumerate(self._temporal)], axis=-1)
        return u.reshape(u.shape[0], -1)

    def sample_whitened(self, model_positions: np.ndarray) -> np.ndarray:
        """Residuals whitened per sample, (n, m, 3): ``L_i^-1 (y_i - m_i)`` (no temporal step).

        With a marginalised common scale its conditional mean ``k_hat (y_i - C)`` is taken out
        of the residuals first, so what is left are the other errors.
        """
        u = self._per_sample(self.y[None, :, :] - model_positions)
        if self._marginal is not None:
            k = self._marginal.conditional_scale(self._in_time(u))
            u = u - k[:, None, None] * self._scale_dir
        return u

    def whitened(self, model_positions: np.ndarray,
                 model_attitudes: np.ndarray | None = None) -> np.ndarray:
        """Whitened residuals flattened to (n, 3 m): ``L_i^-1 (y_i - m_i)``, then ``C^-1/2`` in time,
        then the common scale's step (:class:`~inference.common_scale.ScaleMarginal`); with an
        attitude term and ``model_attitudes`` (:meth:`model`) its whitened residuals follow
        (n, 3 m + 2 m_att).

        Their sum of squares is ``-2 ln L``; with independent samples only the first step applies.
        """
        w = self._in_time(self._per_sample(self.y[None, :, :] - model_positions))
        if self._marginal is not None:
            w = self._marginal.whiten(w)
        if self.attitude is not None and model_attitudes is not None:
            w = np.concatenate([w, self.attitude.whitened(model_attitudes)], axis=1)
        return w

    def log_like(self, states: np.ndarray, coefs: np.ndarray) -> np.ndarray:
        """ln L for each flight (n,); ``-inf`` (never nan) for failed flights."""
        pos, att, ok = self.model(states, coefs)
        w = self.whitened(pos, att)
        chi2 = np.sum(w * w, axis=1)
        return np.where(ok & np.isfinite(chi2), -0.5 * chi2, -np.inf)
