"""The attitude terms of the likelihood: the disc's measured roll and pitch against the model's.

The tracker measures the disc's attitude ``y_i = (phi_i, theta_i)`` (rad, the model's
convention ``R = B(theta) C(phi)``; :mod:`tracking.attitude`) at times ``t_i`` with covariance
``S_i``; the model flight gives ``m_i = (phi(t_i), theta(t_i))`` from the same simulation as the
positions. The term is the positions' (:mod:`inference.likelihood`), with the same honesty
rules:

    -2 ln L_att = |W (y - m)|^2,

``W`` the per-sample whitening ``L_i^-1`` (``S_i = L_i L_i^T``), then the temporal one of an
:class:`~inference.correlated.ErrorCorrelation` (white + a fast and a slow exponential, O(m)),
then, for each
error common to the whole clip (one camera: its held blur and which of its two branches is
right, :attr:`tracking.attitude.AttitudeResult.common`), the exact marginal of one N(0, 1)
along that direction (:class:`~inference.common_scale.ScaleMarginal`, Woodbury, applied one
direction after the other). ``S_i`` is then the other errors only (the stated covariance less
the common directions' share). ``inference.error_model`` re-estimates each whitened component's
scale and temporal correlation (both exponentials, the slow one's time constant in
:data:`SLOW_TAU_S`) from the residuals at the optimum (``--errors refit``), in one restricted
likelihood with the positions' components (:meth:`AttitudeTerm.residual_series`).

A landed disc no longer flies: attitudes later than the data's landing (the first time the
track comes within ``LANDED_Z`` of the ground) are not used, and a model flight that lands
before a data time is compared there with its last attitude in the air.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from .common_scale import ScaleMarginal
from .correlated import ErrorCorrelation, TemporalWhitener, correlation_summary

if TYPE_CHECKING:
    from .error_model import ResidualSeries

#: Height of the track's centre (m) at and below which the disc counts as landed.
LANDED_Z = 0.05
#: Range of the slow error part's correlation time in the refit, s (the tracker's range,
#: ``tracking.attitude_filter.SLOW_TAU_S``).
SLOW_TAU_S = (0.05, 0.5)


@dataclass(frozen=True)
class AttitudeData:
    """Measured attitudes for a fit.

    Parameters
    ----------
    t : (m,) array
        Times, s, strictly increasing.
    angles : (m, 2) array
        ``(phi, theta)``, rad.
    cov : (m, 2, 2) array
        Their covariance, rad^2 (including the ``common`` directions' share).
    correlation : ErrorCorrelation or a pair of them, optional
        Temporal correlation of the (per-sample whitened) errors: one for both components, or
        one per component (roll, then pitch given roll).
    common : (m, 2, r) array, optional
        ``r`` error directions common to the clip (one sigma each, rad).
    """

    t: np.ndarray
    angles: np.ndarray
    cov: np.ndarray
    correlation: ErrorCorrelation | tuple[ErrorCorrelation, ErrorCorrelation] | None = None
    common: np.ndarray | None = None

    def __post_init__(self) -> None:
        t = np.asarray(self.t, dtype=np.float64).reshape(-1)
        m = t.shape[0]
        a = np.asarray(self.angles, dtype=np.float64)
        c = np.asarray(self.cov, dtype=np.float64)
        if a.shape != (m, 2) or c.shape != (m, 2, 2):
            raise ValueError(f"attitude: angles must be ({m}, 2) and cov ({m}, 2, 2) to match t, got "
                             f"{a.shape} and {c.shape}")
        if m == 0:
            raise ValueError("attitude: no samples")
        if not np.all(np.isfinite(t)) or (m > 1 and not np.all(np.diff(t) > 0)):
            raise ValueError("attitude: times must be finite and strictly increasing")
        if not (np.all(np.isfinite(a)) and np.all(np.isfinite(c))):
            raise ValueError("attitude: angles and covariances must be finite")
        c = 0.5 * (c + np.transpose(c, (0, 2, 1)))
        try:
            np.linalg.cholesky(c)
        except np.linalg.LinAlgError:
            raise ValueError("attitude: every covariance must be positive definite") from None
        common = None
        if self.common is not None:
            common = np.asarray(self.common, dtype=np.float64)
            if common.ndim != 3 or common.shape[:2] != (m, 2) or not np.all(np.isfinite(common)):
                raise ValueError(f"attitude: common must be finite with shape ({m}, 2, r)")
            if not np.any(common):
                common = None
        for k, v in (("t", t), ("angles", a), ("cov", c), ("common", common)):
            object.__setattr__(self, k, v)

    def __len__(self) -> int:
        return int(self.t.shape[0])

    @property
    def sigma(self) -> np.ndarray:
        """1-sigma of each angle (m, 2), rad."""
        return np.sqrt(np.einsum("kii->ki", self.cov))

    def before(self, t_end: float) -> AttitudeData | None:
        """The samples before ``t_end`` (s; ``inf``: all); None if none is left."""
        keep = self.t < t_end
        if not keep.any():
            return None
        return self if keep.all() else self._subset(keep)

    def since(self, t_start: float) -> AttitudeData | None:
        """The samples at or after ``t_start`` (s); None if none is left."""
        keep = self.t >= t_start
        if not keep.any():
            return None
        return self if keep.all() else self._subset(keep)

    def _subset(self, keep: np.ndarray) -> AttitudeData:
        return AttitudeData(self.t[keep], self.angles[keep], self.cov[keep], self.correlation,
                            None if self.common is None else self.common[keep])

    @classmethod
    def from_track(cls, track: Any, which: str) -> AttitudeData | None:
        """The raw (``which="raw"``) or smoothed attitude of a tracking ``Track`` (duck-typed:
        ``raw_attitude_t, raw_attitude, raw_attitude_cov, raw_attitude_correlation,
        raw_attitude_common`` / ``t, attitude, attitude_cov``), without samples after the
        track's landing (:data:`LANDED_Z`); None if it has none."""
        if which == "raw":
            t = getattr(track, "raw_attitude_t", None)
            if t is None or len(t) == 0:
                return None
            corr = getattr(track, "raw_attitude_correlation", None)
            if corr is not None and not isinstance(corr, ErrorCorrelation):
                corr = ErrorCorrelation.from_dict(corr)
            data = cls(t, track.raw_attitude, track.raw_attitude_cov, corr,
                       getattr(track, "raw_attitude_common", None))
        else:
            a = getattr(track, "attitude", None)
            if a is None:
                return None
            ok = np.all(np.isfinite(a), axis=1) & np.all(np.isfinite(track.attitude_cov), axis=(1, 2))
            if not ok.any():
                return None
            data = cls(np.asarray(track.t)[ok], np.asarray(a)[ok], np.asarray(track.attitude_cov)[ok])
        return data.before(landing_time(track.t, track.positions))


def landing_time(t: np.ndarray, positions: np.ndarray) -> float:
    """First time (s) the track's centre is within :data:`LANDED_Z` of the ground (inf: never)."""
    landed = np.flatnonzero(np.asarray(positions)[:, 2] <= LANDED_Z)
    return float(np.asarray(t)[landed[0]]) if landed.size else np.inf


class AttitudeTerm:
    """The whitening of attitude residuals (see the module docstring).

    Parameters
    ----------
    data : AttitudeData
    """

    def __init__(self, data: AttitudeData) -> None:
        self.data = data
        self.t = data.t
        self.y = data.angles
        common = data.common
        other = data.cov if common is None else data.cov - np.einsum("kir,kjr->kij", common, common)
        try:
            L = np.linalg.cholesky(other)
        except np.linalg.LinAlgError:
            # the stated covariance does not hold the common directions' share: count them per
            # sample (as stated) rather than as one error of the clip
            L, common = np.linalg.cholesky(data.cov), None
        self.cov = np.einsum("kij,klj->kil", L, L)
        self._winv = np.linalg.inv(L)
        self.correlation = data.correlation
        # one temporal correlation for both whitened components, or one each
        corr = data.correlation if isinstance(data.correlation, tuple) else (data.correlation,) * 2
        self._temporal = [None if c is None or c.independent else TemporalWhitener(self.t, c)
                          for c in corr]
        self._marginals: list[ScaleMarginal] = []
        if common is not None:
            for r in range(common.shape[2]):
                g = self._steps(self._in_time(self._per_sample(-common[None, :, :, r])))
                if np.any(g):
                    self._marginals.append(ScaleMarginal(g[0], 1.0))

    @property
    def n_data(self) -> int:
        """Number of scalar observations (2 per sample)."""
        return 2 * self.t.shape[0]

    def _per_sample(self, r: np.ndarray) -> np.ndarray:
        """``L_i^-1 r_i`` for residual-like arrays (n, m, 2)."""
        return np.einsum("mij,nmj->nmi", self._winv, r)

    def _in_time(self, u: np.ndarray) -> np.ndarray:
        """``C_j^-1/2`` in time of each component ``j`` of per-sample whitened ``u`` (n, m, 2),
        flattened to (n, 2 m)."""
        u = np.concatenate([u[..., j:j + 1] if tw is None else tw.whiten(u[..., j:j + 1])
                            for j, tw in enumerate(self._temporal)], axis=-1)
        return u.reshape(u.shape[0], -1)

    def _steps(self, w: np.ndarray) -> np.ndarray:
        """The common directions' marginal steps, in order, of whitened ``w`` (n, 2 m)."""
        for marg in self._marginals:
            w = marg.whiten(w)
        return w

    def residuals(self, model_angles: np.ndarray) -> np.ndarray:
        """``y - m`` (n, m, 2), rad, wrapped to (-pi, pi]."""
        r = self.y[None] - np.asarray(model_angles, dtype=np.float64)
        return np.mod(r + np.pi, 2.0 * np.pi) - np.pi

    def sample_whitened(self, model_angles: np.ndarray) -> np.ndarray:
        """Residuals whitened per sample, ``L_i^-1 (y_i - m_i)`` (n, m, 2) (no temporal step)."""
        return self._per_sample(self.residuals(model_angles))

    def whitened(self, model_angles: np.ndarray) -> np.ndarray:
        """Whitened residuals (n, 2 m): per sample, in time, then the common directions' steps;
        their sum of squares is ``-2 ln L_att``."""
        return self._steps(self._in_time(self.sample_whitened(model_angles)))

    def residual_series(self, model_angles: np.ndarray, design: np.ndarray) -> ResidualSeries:
        """The per-sample whitened residuals of ``model_angles`` (m, 2) and their derivatives,
        ``design`` (m, 2, p) the model angles' in the ``p`` fitted parameters (rad per unit),
        as a :class:`inference.error_model.ResidualSeries` for the restricted likelihood of
        :func:`inference.error_model.component_errors` (white + fast + slow exponential per
        component, the slow time constant in :data:`SLOW_TAU_S`, started from the track's
        correlation)."""
        from .error_model import ResidualSeries

        u = self.sample_whitened(np.asarray(model_angles)[None])[0]
        X = np.einsum("mij,mjp->mip", self._winv, np.asarray(design, dtype=np.float64))
        start = self.correlation if isinstance(self.correlation, tuple) else (self.correlation,) * 2
        return ResidualSeries(self.t, u, X, tuple(start), slow_tau=SLOW_TAU_S)

    def refit(self, model_angles: np.ndarray, *, n_parameters: int) -> AttitudeTerm:
        """The term with its errors re-estimated from the residuals of ``model_angles`` (m, 2)
        alone, where their derivatives in the parameters are not known (a fit with them
        re-estimates the attitude's errors with the positions', by restricted maximum
        likelihood: :meth:`residual_series`, :func:`inference.error_model.refit_errors`): each
        component of the per-sample whitened residuals gets its own scale and temporal
        correlation by maximum likelihood (:func:`inference.error_model.estimate_error_model`,
        ``n_parameters`` fitted). One component is mostly roll, which comes from how open the
        ellipses are, the other mostly pitch, from their direction: the first has slow errors
        (a few tenths of a degree over 0.1-0.3 s on rendered footage), the second fast ones, so
        one correlation for both fits neither. Each correlation is white + fast + slow
        exponential (the slow time constant in :data:`SLOW_TAU_S`), started from the track's."""
        from .error_model import estimate_error_model

        u = self.sample_whitened(np.asarray(model_angles)[None])[0]
        start = self.correlation if isinstance(self.correlation, tuple) else (self.correlation,) * 2
        ems = [estimate_error_model(self.t, u[:, j:j + 1], n_parameters=n_parameters, start=start[j],
                                    slow_tau=SLOW_TAU_S) for j in range(2)]
        return self.with_errors(np.diag([em.sigma_u[0, 0] for em in ems]),
                                (ems[0].correlation, ems[1].correlation))

    def with_errors(self, sigma_u: np.ndarray,
                    correlation: ErrorCorrelation | tuple[ErrorCorrelation, ErrorCorrelation]
                    ) -> AttitudeTerm:
        """The same data with covariances ``L_i sigma_u L_i^T`` of the other errors and
        ``correlation`` (one, or one per whitened component; ``sigma_u`` (2, 2) of the residuals
        whitened by the current ``L_i``; :mod:`inference.error_model`); the common directions are
        kept."""
        L = np.linalg.cholesky(self.cov)
        cov = L @ np.asarray(sigma_u, dtype=np.float64)[None] @ np.transpose(L, (0, 2, 1))
        common = self.data.common if self._marginals else None
        if common is not None:
            cov = cov + np.einsum("kir,kjr->kij", common, common)
        return AttitudeTerm(AttitudeData(self.t, self.y, cov, correlation, common))

    def summary(self, stated: AttitudeTerm | None = None) -> dict[str, Any]:
        """What ``posterior.json`` records about the attitude term; with ``stated`` (the term as
        the track stated it) also ``sigma_u`` (as :func:`inference.error_model.error_model_summary`)
        and its ``scales``."""
        corr = self.correlation if isinstance(self.correlation, tuple) else (self.correlation,) * 2
        deg = np.degrees(np.sqrt(np.einsum("kii->ki", self.cov)))
        out: dict[str, Any] = {
            "samples": int(len(self.t)), "t_range_s": [float(self.t[0]), float(self.t[-1])],
            "median_sigma_deg": {"phi": float(np.median(deg[:, 0])), "theta": float(np.median(deg[:, 1]))},
            # per whitened component (roll, then pitch given roll)
            "correlation": [correlation_summary(c) for c in corr],
            "common_directions": len(self._marginals)}
        if stated is not None:
            Li = stated._winv[0]
            sig = Li @ self.cov[0] @ Li.T
            out["sigma_u"] = (0.5 * (sig + sig.T)).tolist()
            out["scales"] = np.sqrt(np.diag(sig)).tolist()
        return out


def landed_attitude(states: np.ndarray, n_valid: np.ndarray, landing_state: np.ndarray,
                    index: np.ndarray) -> np.ndarray:
    """Model attitudes (n, m, 2) at the sample indices ``index`` (m,) of a batch result's
    ``states`` (n, T, 12): after a flight's landing (``index >= n_valid``) its last attitude in
    the air (``landing_state``)."""
    ang = states[:, index, 6:8]
    after = index[None, :] >= n_valid[:, None]
    return np.where(after[:, :, None], landing_state[:, None, 6:8], ang)
