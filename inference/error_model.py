"""Re-estimate the measurement error model from the residuals of the fitted flight.

The tracker states each raw 3D point's covariance ``S_i`` and a temporal correlation of its
errors, but it can only judge them against its own smooth motion model: it cannot tell slow
measurement errors from motion, and its pixel noise is one isotropic value per camera, while
motion blur makes centroid errors along the image motion larger than across it. The flight
model can. At the least-squares optimum ``theta_hat`` the residuals whitened by the stated
covariance, ``u_i = L_i^-1 (y_i - m_i(theta_hat))`` (``S_i = L_i L_i^T``), would be unit white
noise if the stated model were right. Here they are modelled as

    u = (u_1 ... u_m) ~ N(0, C (x) Sigma_u),    C_kl = (1 - f) delta_kl + f exp(-|t_k - t_l| / tau)

(a constant 3 x 3 covariance ``Sigma_u`` in the whitened frame: scale and shape corrections that
change slowly along the track, and one white + exponential temporal correlation shared by the
components, :mod:`inference.correlated`), and ``Sigma_u, f, tau`` are set to their maximum
likelihood values. For fixed ``(f, tau)`` the temporal whitening ``nu = C^-1/2 u`` (per
component, O(m)) gives ``Sigma_u = nu^T nu / m_eff`` in closed form, and the profile

    ln L(f, tau) = -m/2 ln det Sigma_u(f, tau) - 3/2 ln det C(f, tau)   (+ const)

is maximised over ``f`` in [0, 0.98] and ``tau`` between half the median sampling interval
(shorter correlation times make the correlated part indistinguishable from the white one) and
the track's span. The correlated part is kept only if it raises the log-likelihood by more than
``LR_THRESHOLD`` = 3 (a likelihood-ratio test for its 2 parameters at p ~ 0.05); otherwise the
errors are independent. ``m_eff = m - p / 3`` corrects for the ``p`` fitted parameters.
This fixes the shape; then, in the frame ``S_i' = L_i Sigma_u L_i^T`` whitens, each of the three
components ``j`` gets its own scale ``s_j`` and white + exponential correlation ``C_j``, by
restricted maximum likelihood of the three together (:func:`component_errors`): with ``J`` the
derivatives of all components in the fitted parameters, the likelihood of the part of the
residuals no parameter can produce, ``ln det J^T Sigma^-1 J`` counting the share of the errors
the parameters absorb (errors the free parameters follow leave no residual). Each parameter
moves all components at once, so this is not the same as each component against its own
derivatives, which would remove a span per component and, in footage mode, much of a slow
error with it. On rendered footage the height's errors are mostly correlated longer than the
ground plane's, and one correlation for all three understated the height's where the moment
coefficients follow it (:func:`refit_errors`).
A fit with the measured attitude (:mod:`inference.attitude`) puts its two whitened components
into the same restricted likelihood (five components, two sets of sample times,
:class:`ResidualSeries`): the parameters that move the attitude move the positions too.
The refitted likelihood uses ``L_i' diag(s_j) L_i'^T`` (``L_i'`` the Cholesky factor of
``S_i'``) with the per-component correlations; the optimum is then refound and the estimate
repeated once. This is the empirical-Bayes (feasible
generalised least squares) step: the hyperparameters' own uncertainty (a few per cent with
hundreds of samples) is not propagated.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import minimize

from .correlated import ErrorCorrelation, TemporalWhitener, correlation_summary
from .likelihood import TrackLikelihood
from .posterior import LogPosterior

MAX_FRACTION = 0.98
LR_THRESHOLD = 3.0


@dataclass(frozen=True)
class ErrorModel:
    """A refitted error model: covariance correction and temporal correlation.

    Attributes
    ----------
    sigma_u : ndarray, shape (3, 3)
        Covariance of the stated-covariance-whitened residuals (identity: the stated model).
    correlation : ErrorCorrelation or tuple of them
        Temporal correlation of the errors (one for all components, or one each).
    """

    sigma_u: np.ndarray
    correlation: ErrorCorrelation | tuple[ErrorCorrelation, ...]

    @property
    def scales(self) -> np.ndarray:
        """Standard deviations of the whitened residual components (1: as stated)."""
        return np.sqrt(np.diag(self.sigma_u))


def _gram(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``a^T b`` of (m, p) and (m, q) arrays, summed over ``m`` by numpy's own loop (``einsum``
    without BLAS) in one fixed order: OpenBLAS splits long products and the factorisations built
    on them across its threads, and their last digits then depend on the thread count (seen with
    the SVD of a (2000, 18) design), so a fit would differ between processes."""
    return np.einsum("ki,kj->ij", a, b)


def column_basis(design: np.ndarray) -> np.ndarray:
    """A basis (m, r) of the span of the columns of ``design`` (m, p), without the directions the
    columns do not span: zero columns (a parameter the series does not depend on, e.g. ``x0``
    for the ``y`` positions) and, of the unit-normed columns, singular values below 1e-6 of the
    largest. It spans what the columns span, so the REML terms differ from the columns' by a
    constant only. From the eigenvectors of the columns' (p, p) Gram matrix (:func:`_gram`:
    nothing sums over ``m`` in BLAS), so the result does not depend on BLAS's thread count; the
    columns are orthonormal to ``1e-16 cond^2``."""
    norm = np.sqrt(np.einsum("ki,ki->i", design, design))
    x = design[:, norm > 0] / norm[norm > 0]            # unit columns: units do not matter
    if not x.shape[1]:
        return x
    w, v = np.linalg.eigh(_gram(x, x))                   # squared singular values, ascending
    keep = w > 1e-12 * w[-1]
    return np.einsum("ki,ir->kr", x, v[:, keep] / np.sqrt(w[keep]))


def _profile(t: np.ndarray, u: np.ndarray, corr: ErrorCorrelation, m_eff: float,
             basis: np.ndarray | None = None) -> tuple[float, np.ndarray]:
    """Profile log-likelihood (Sigma_u at its optimum) and that Sigma_u; with ``basis`` (m, r),
    the span of the fitted parameters' derivatives (:func:`column_basis`), the restricted (REML)
    one, the likelihood of the residuals' part the fitted parameters cannot produce: with ``X``
    the basis whitened in time, ``nu`` less its least-squares fit by ``X`` gives ``Sigma_u``
    (over ``m_eff``), and ``-m_eff/2 ln det Sigma_u - k/2 (ln det C + ln det X^T C^-1 X)``,
    which counts the share of the errors the parameters absorb."""
    tw = TemporalWhitener(t, corr)
    nu = tw.whiten(u)
    k = u.shape[1]
    logdet_x = 0.0
    if basis is not None and basis.shape[1]:
        xw = tw.whiten(basis)
        gram = _gram(xw, xw)
        sign_x, logdet_x = np.linalg.slogdet(gram)
        if sign_x <= 0:
            return -np.inf, _gram(nu, nu) / m_eff
        # less the least-squares fit by xw (normal equations: xw is near orthonormal)
        nu = nu - np.einsum("kr,rj->kj", xw, np.linalg.solve(gram, _gram(xw, nu)))
    sig = _gram(nu, nu) / m_eff
    sign, logdet = np.linalg.slogdet(sig)
    if sign <= 0:
        return -np.inf, sig
    if basis is None:
        return -0.5 * u.shape[0] * logdet - 0.5 * k * tw.log_det(), sig
    return -0.5 * m_eff * logdet - 0.5 * k * (tw.log_det() + logdet_x), sig


def estimate_error_model(t: np.ndarray, u: np.ndarray, *, n_parameters: int = 0,
                         start: ErrorCorrelation | None = None,
                         slow_tau: tuple[float, float] | None = None,
                         design: np.ndarray | None = None) -> ErrorModel:
    """Maximum-likelihood ``Sigma_u, f, tau`` of whitened residuals ``u`` (m, 3) at times ``t``.

    Parameters
    ----------
    t : ndarray, shape (m,)
        Sample times, s, strictly increasing.
    u : ndarray, shape (m, k)
        Residuals whitened by the stated per-sample covariance (dimensionless; k = 3 for
        positions, 2 for attitudes).
    n_parameters : int
        Parameters fitted to produce the residuals (degrees-of-freedom correction).
    start : ErrorCorrelation, optional
        Starting correlation of the search, e.g. the track's (default: f = 0.3, tau = 3
        sampling intervals).
    slow_tau : (lo, hi), optional
        Also estimate a second, slow exponential (``ErrorCorrelation.slow_fraction``,
        ``slow_tau``) with its time constant in ``[lo, hi]`` s (capped at the span); the fast
        one's is then at most ``lo``. Its share is at least ``start.slow_fraction`` (the
        track's: errors along the fitted parameters' directions are absorbed by them and no
        residual shows them, while the tracker sees them where the cameras disagree); where that
        is 0, the slow part is kept only if it raises the log-likelihood by more than
        ``LR_THRESHOLD`` over the fast one alone.
    design : ndarray, shape (m, p), optional
        The residuals' derivatives in the ``p`` fitted parameters (whitened like ``u``): the
        correlation is then estimated by restricted maximum likelihood (REML: the errors' share
        that the fitted parameters absorb, e.g. slow errors the free moments follow, is
        counted), and ``m_eff = m - r``, ``r`` the rank of the derivatives (:func:`column_basis`).
    """
    t = np.asarray(t, dtype=np.float64).reshape(-1)
    u = np.asarray(u, dtype=np.float64)
    m = t.shape[0]
    if u.ndim != 2 or u.shape[0] != m or m < 10 or not np.all(np.isfinite(u)):
        raise ValueError(f"need finite residuals of shape ({m}, k) with m >= 10, got {u.shape}")
    basis = None
    if design is not None:
        design = np.asarray(design, dtype=np.float64)
        if design.ndim != 2 or design.shape[0] != m or not np.all(np.isfinite(design)):
            raise ValueError(f"design must be finite with shape ({m}, p), got {design.shape}")
        basis = column_basis(design)
    m_eff = max(m - (n_parameters / 3.0 if design is None else basis.shape[1]), 1.0)
    dt = np.diff(t)
    lo_tau = np.log(0.5 * float(np.median(dt)))
    hi_tau = max(np.log(max(t[-1] - t[0], float(dt.min()))), lo_tau)

    def unpack(z: np.ndarray) -> ErrorCorrelation:
        f = MAX_FRACTION / (1.0 + np.exp(-z[0]))                       # logistic to [0, 0.98]
        tau = np.exp(np.clip(z[1], lo_tau, hi_tau))
        return ErrorCorrelation(f, tau)

    def nll(z: np.ndarray) -> float:
        ll, _ = _profile(t, u, unpack(z), m_eff, basis)
        return -ll if np.isfinite(ll) else 1e300

    if start is None or start.independent:
        f0, tau0 = 0.3, 3.0 * float(np.median(dt))
    else:
        f0, tau0 = min(max(start.fraction, 0.05), 0.9), start.tau
    z0 = np.array([np.log(f0 / (MAX_FRACTION - f0)), np.clip(np.log(tau0), lo_tau, hi_tau)])
    if slow_tau is not None:
        lo_slow = np.log(min(slow_tau[0], t[-1] - t[0]))
        hi_slow = max(np.log(min(slow_tau[1], t[-1] - t[0])), lo_slow)
        hi_tau = max(min(hi_tau, lo_slow), lo_tau)
        z0[1] = np.clip(z0[1], lo_tau, hi_tau)
    options = {"xatol": 1e-3, "fatol": 1e-3, "maxiter": 400}
    best = minimize(nll, z0, method="Nelder-Mead", options=options)
    corr = unpack(best.x)
    ll_white, _ = _profile(t, u, ErrorCorrelation(0.0, 1.0), m_eff, basis)
    if -best.fun - ll_white <= LR_THRESHOLD:   # the independent model is as good: keep it
        corr, ll_best = ErrorCorrelation(0.0, 1.0), ll_white
    else:
        ll_best = -best.fun
    if slow_tau is not None:
        fs_min = min(start.slow_fraction, 0.9) if start is not None else 0.0

        def unpack2(z: np.ndarray) -> ErrorCorrelation:
            fs = fs_min + (MAX_FRACTION - fs_min) / (1.0 + np.exp(-z[2]))
            f = (MAX_FRACTION - fs) / (1.0 + np.exp(-z[0]))
            return ErrorCorrelation(f, np.exp(np.clip(z[1], lo_tau, hi_tau)), fs,
                                    np.exp(np.clip(z[3], lo_slow, hi_slow)))

        def nll2(z: np.ndarray) -> float:
            ll, _ = _profile(t, u, unpack2(z), m_eff, basis)
            return -ll if np.isfinite(ll) else 1e300

        fs0 = min(fs_min + 0.05, 0.95)
        f0 = min(max(corr.fraction, 0.05), 0.9 * (MAX_FRACTION - fs0))
        ts0 = start.slow_tau if fs_min > 0 else 0.15
        z0 = np.array([np.log(f0 / (MAX_FRACTION - fs0 - f0)), np.clip(np.log(corr.tau), lo_tau, hi_tau),
                       np.log((fs0 - fs_min) / (MAX_FRACTION - fs0)), np.clip(np.log(ts0), lo_slow, hi_slow)])
        best2 = minimize(nll2, z0, method="Nelder-Mead", options=options | {"maxiter": 800})
        if fs_min > 0 or -best2.fun - ll_best > LR_THRESHOLD:   # the slow part explains more than it costs
            corr = unpack2(best2.x)
    _, sig = _profile(t, u, corr, m_eff, basis)
    return ErrorModel(sigma_u=0.5 * (sig + sig.T), correlation=corr)


def _whitened_gram(t: np.ndarray, block: np.ndarray, corr: ErrorCorrelation) -> tuple[np.ndarray, float]:
    """``B^T B`` of ``block`` (m, 1 + p: a component's residuals, then its derivatives) whitened
    in time by ``C^-1/2``, and ``ln det C``."""
    tw = TemporalWhitener(t, corr)
    b = tw.whiten(block)
    return _gram(b, b), tw.log_det()


def _restricted_loglike(grams: list, logdets: list, log_s: np.ndarray, m: np.ndarray) -> float:
    """The restricted log-likelihood of :func:`component_errors` (+ const) from each component's
    :func:`_whitened_gram` and ``ln det C_j``, the log scales ``ln s_j`` and the components'
    sample counts ``m_j``: the Gram matrix of the whitened stacked ``[u, J]`` is
    ``sum_j G_j / s_j^2``."""
    full = sum(g * np.exp(-2.0 * ls) for g, ls in zip(grams, log_s, strict=True))
    sign, logdet_x = np.linalg.slogdet(full[1:, 1:])
    if sign <= 0:
        return -np.inf
    quad = full[0, 0] - full[0, 1:] @ np.linalg.solve(full[1:, 1:], full[1:, 0])
    # sum_j m_j ln s_j^2, summed per sample count (one series alone: m ln prod s_j^2 as such)
    log_scale = sum(2.0 * mg * float(np.sum(log_s[m == mg])) for mg in np.unique(m))
    return -0.5 * (log_scale + sum(logdets) + logdet_x + quad)


@dataclass(frozen=True)
class ResidualSeries:
    """One data set's whitened residuals for :func:`component_errors`.

    Attributes
    ----------
    t : ndarray, shape (m,)
        Sample times, s, strictly increasing.
    u : ndarray, shape (m, k)
        Residuals whitened per sample (dimensionless; k = 3 for positions, 2 for attitudes).
    design : ndarray, shape (m, k, p)
        Their derivatives in the ``p`` fitted parameters, whitened like ``u`` (the same ``p``
        parameters, in the same order, for every series of one call).
    starts : tuple of k ErrorCorrelation
        Starting correlations (None: white).
    slow_tau : (lo, hi), optional
        Also estimate a second, slow exponential per component, its time constant in
        ``[lo, hi]`` s (capped at the span), its share at least the start's ``slow_fraction``
        (as :func:`estimate_error_model`); the fast one's time constant is then at most ``lo``.
    """

    t: np.ndarray
    u: np.ndarray
    design: np.ndarray
    starts: tuple
    slow_tau: tuple[float, float] | None = None


class _Component:
    """One whitened component of a :class:`ResidualSeries` in :func:`component_errors`: its
    times, ``[u_j, J_j]`` block, the bounds of its correlation's parameters and their packing
    (``z = (logit f, ln tau[, logit f_s, ln tau_s])``)."""

    def __init__(self, t: np.ndarray, block: np.ndarray, start: ErrorCorrelation | None,
                 slow_tau: tuple[float, float] | None) -> None:
        self.t, self.block, self.m = t, block, t.shape[0]
        dt = np.diff(t)
        self.dt_median = float(np.median(dt))
        self.lo_tau = np.log(0.5 * self.dt_median)
        self.hi_tau = max(np.log(max(t[-1] - t[0], float(dt.min()))), self.lo_tau)
        self.slow = slow_tau is not None
        self.fs_min = 0.0
        if self.slow:
            self.lo_slow = np.log(min(slow_tau[0], t[-1] - t[0]))
            self.hi_slow = max(np.log(min(slow_tau[1], t[-1] - t[0])), self.lo_slow)
            self.hi_tau = max(min(self.hi_tau, self.lo_slow), self.lo_tau)
            self.fs_min = min(start.slow_fraction, 0.9) if start is not None else 0.0
        self.start = start if self.slow or start is None else ErrorCorrelation(start.fraction, start.tau)

    def unpack(self, z: np.ndarray) -> ErrorCorrelation:
        """The fast correlation (``z`` of 2) or fast + slow (``z`` of 4)."""
        if z.size == 2:
            return ErrorCorrelation(MAX_FRACTION / (1.0 + np.exp(-z[0])),
                                    np.exp(np.clip(z[1], self.lo_tau, self.hi_tau)))
        fs = self.fs_min + (MAX_FRACTION - self.fs_min) / (1.0 + np.exp(-z[2]))
        return ErrorCorrelation((MAX_FRACTION - fs) / (1.0 + np.exp(-z[0])),
                                np.exp(np.clip(z[1], self.lo_tau, self.hi_tau)), fs,
                                np.exp(np.clip(z[3], self.lo_slow, self.hi_slow)))

    def fast_start(self, c: ErrorCorrelation) -> np.ndarray:
        """``z`` (2) of the fast part started from ``c``."""
        f0, tau0 = ((0.3, 3.0 * self.dt_median) if c is None or c.independent
                    else (min(max(c.fraction, 0.05), 0.9), c.tau))
        return np.array([np.log(f0 / (MAX_FRACTION - f0)), np.clip(np.log(tau0), self.lo_tau, self.hi_tau)])

    def slow_start(self, fast: ErrorCorrelation) -> np.ndarray:
        """``z`` (4) of fast + slow, started from the best ``fast`` part and the start's slow one."""
        fs0 = min(self.fs_min + 0.05, 0.95)
        f0 = min(max(fast.fraction, 0.05), 0.9 * (MAX_FRACTION - fs0))
        ts0 = self.start.slow_tau if self.fs_min > 0 else 0.15
        return np.array([np.log(f0 / (MAX_FRACTION - fs0 - f0)),
                         np.clip(np.log(fast.tau), self.lo_tau, self.hi_tau),
                         np.log((fs0 - self.fs_min) / (MAX_FRACTION - fs0)),
                         np.clip(np.log(ts0), self.lo_slow, self.hi_slow)])

    def gram(self, corr: ErrorCorrelation) -> tuple[np.ndarray, float]:
        return _whitened_gram(self.t, self.block, corr)


def component_errors(series: list[ResidualSeries] | tuple[ResidualSeries, ...]
                     ) -> list[tuple[np.ndarray, tuple[ErrorCorrelation, ...]]]:
    """Each whitened component's own scale and temporal correlation, by restricted maximum
    likelihood of all components of all ``series`` together.

    The errors are modelled as ``u_j ~ s_j^2 C_j`` (independent components ``j``, ``C_j`` of
    :mod:`inference.correlated`: white + exponential, + a slow exponential where the series
    asks); with ``J`` the stacked derivatives of all components of all series in the fitted
    parameters (each component's rows whitened by its own ``C_j^-1/2 / s_j``; the series may
    be sampled at different times, e.g. positions and attitudes), the restricted
    log-likelihood is

        -1/2 [sum_j (m_j ln s_j^2 + ln det C_j) + ln det J^T Sigma^-1 J + r^T Sigma^-1 r],

    ``r`` the generalised least-squares residual of the stacked ``u`` on ``J``: only the part of
    the errors the fitted parameters cannot produce, in all components jointly, and the share
    they absorb counted by ``ln det J^T Sigma^-1 J``. Each parameter moves all components at
    once, so the joint fit absorbs far fewer directions of one component's errors than that
    component's own derivatives span (in footage mode, with 13 fitted parameters, projecting
    each position component on its own derivatives left one clip's lateral errors 0.43 of the
    variance the joint fit's residuals show, and its lift and drag posteriors overconfident;
    on a linear model of 16 parameters moving five components with known errors, each
    component against its own derivatives states widths about half the true ones, the joint
    REML 0.65-1.05 of them, ``tests/test_inference_error_model.py``).
    Maximised one component at a time (``ln s_j`` and the correlation's parameters,
    Nelder-Mead), twice round; a component keeps its correlated part only if it raises the
    log-likelihood by more than ``LR_THRESHOLD`` over its best white model, and a slow part
    (``slow_tau``) only if its share is held above 0 by the start or it raises the
    log-likelihood by more than ``LR_THRESHOLD`` over the fast part alone.

    Parameters
    ----------
    series : sequence of ResidualSeries

    Returns
    -------
    list of (scales, correlations), one per series
        ``scales`` (k,) the ``s_j`` (1: as whitened), ``correlations`` a tuple of k
        ErrorCorrelation.
    """
    norm = np.sqrt(sum(np.einsum("kji,kji->i", s.design, s.design) for s in series))
    comps = []
    for s in series:
        d = s.design[..., norm > 0] / norm[norm > 0]     # unit columns: a constant in ln det only
        blocks = np.concatenate([s.u[:, :, None], d], axis=-1)          # (m, k, 1 + p)
        comps += [_Component(s.t, blocks[:, j], c, s.slow_tau) for j, c in enumerate(s.starts)]
    m = np.array([c.m for c in comps])
    corrs = [ErrorCorrelation(0.0, 1.0) if c.start is None or c.start.independent else c.start
             for c in comps]
    grams, logdets = map(list, zip(*(c.gram(k) for c, k in zip(comps, corrs, strict=True)), strict=True))
    log_s = np.zeros(len(comps))

    def nll(z: np.ndarray, j: int, fixed: tuple | None = None) -> float:
        """-ln L with component j at ``ln s_j = z[0]`` and correlation ``z[1:]`` (or ``fixed``)."""
        g, ld = comps[j].gram(comps[j].unpack(z[1:])) if fixed is None else fixed
        ls = log_s.copy()
        ls[j] = z[0]
        ll = _restricted_loglike(grams[:j] + [g] + grams[j + 1:], logdets[:j] + [ld] + logdets[j + 1:],
                                 ls, m)
        return -ll if np.isfinite(ll) else 1e300

    options = {"xatol": 1e-3, "fatol": 1e-3, "maxiter": 400}
    for _ in range(2):
        for j, comp in enumerate(comps):
            z0 = np.concatenate([[log_s[j]], comp.fast_start(corrs[j])])
            best = minimize(nll, z0, args=(j,), method="Nelder-Mead", options=options)
            white = comp.gram(ErrorCorrelation(0.0, 1.0))
            best_white = minimize(nll, z0[:1], args=(j, white), method="Nelder-Mead", options=options)
            if best_white.fun - best.fun > LR_THRESHOLD:
                corrs[j], log_s[j], fun = comp.unpack(best.x[1:]), best.x[0], best.fun
            else:
                corrs[j], log_s[j], fun = ErrorCorrelation(0.0, 1.0), best_white.x[0], best_white.fun
            if comp.slow:
                z0 = np.concatenate([[log_s[j]], comp.slow_start(corrs[j])])
                best2 = minimize(nll, z0, args=(j,), method="Nelder-Mead", options=options | {"maxiter": 800})
                if comp.fs_min > 0 or fun - best2.fun > LR_THRESHOLD:
                    corrs[j], log_s[j] = comp.unpack(best2.x[1:]), best2.x[0]
            grams[j], logdets[j] = comp.gram(corrs[j])
    out, k = [], 0
    for s in series:
        n = len(s.starts)
        out.append((np.exp(log_s[k:k + n]), tuple(corrs[k:k + n])))
        k += n
    return out


def at_bound(x: np.ndarray, low: np.ndarray, high: np.ndarray) -> np.ndarray:
    """Which parameters of ``x`` sit on a finite prior bound (``low``/``high``, ``+-inf``:
    none), to 1e-8 of the bound's size."""
    x, low, high = (np.asarray(a, dtype=np.float64) for a in (x, low, high))
    with np.errstate(invalid="ignore"):
        return ((np.isfinite(low) & (x - low <= 1e-8 * (1 + np.abs(low))))
                | (np.isfinite(high) & (high - x <= 1e-8 * (1 + np.abs(high)))))


def refit_errors(logpost: LogPosterior, x: np.ndarray) -> tuple[LogPosterior, ErrorModel]:
    """The posterior with its error model re-estimated from the residuals at ``x``.

    Two steps: the covariance ``Sigma_u`` of the per-sample whitened residuals (scale and
    shape, with one white + exponential correlation for the three components), then, in the
    frame that whitens, each component's own scale and temporal correlation by restricted
    maximum likelihood of the three together (:func:`component_errors`, with the model
    positions' derivatives in the parameters): the components' errors have different time
    scales (on rendered footage the height's are correlated longer than the ground plane's), and
    one correlation for all understates the slow ones, which the free parameters then follow.

    Returns ``(new LogPosterior, ErrorModel)``; the model's ``sigma_u`` is relative to the
    covariances ``logpost`` used, its ``correlation`` one per component. An attitude term
    (:mod:`inference.attitude`) is re-estimated in the same restricted likelihood: its two
    whitened components (white + fast + slow exponential) with the positions' three, against
    the derivatives of all five (:meth:`inference.attitude.AttitudeTerm.residual_series`);
    without derivatives (nothing fitted, or a failed step) from its own residuals
    (:meth:`inference.attitude.AttitudeTerm.refit`). A marginalised common scale
    (:mod:`inference.common_scale`) is not re-estimated: its conditional mean is out of the
    residuals it looks at, and it is kept.
    """
    like = logpost.likelihood
    x = np.asarray(x, dtype=np.float64)
    pos, att, ok = like.model(*logpost.space.unpack(x[None, :]))
    if not ok[0]:
        raise ValueError("the flight at the optimum failed; cannot re-estimate the error model")
    # the model's derivatives (central differences) in the parameters, for REML; not in one
    # held at a prior bound, which cannot follow the errors along its direction
    free = ~at_bound(x, logpost.priors.low, logpost.priors.high)
    h = (1e-4 * np.maximum(np.abs(x), 1e-3))[free]
    steps = np.repeat(x[None], 2 * h.size, axis=0)
    steps[np.arange(h.size), np.flatnonzero(free)] += h
    steps[h.size + np.arange(h.size), np.flatnonzero(free)] -= h
    p = h.size
    pos_h, att_h, ok_h = like.model(*logpost.space.unpack(steps))
    u = like.sample_whitened(pos)[0]
    start = like.correlation if isinstance(like.correlation, ErrorCorrelation) else None
    joint = estimate_error_model(like.t, u, n_parameters=logpost.ndim, start=start)
    shaped = like.with_errors(joint.sigma_u, joint.correlation)
    u = shaped.sample_whitened(pos)[0]
    design = None
    if p and np.all(ok_h):      # (m, 3, p): the whitened residuals' derivatives
        du = shaped.sample_whitened(pos_h[:p]) - shaped.sample_whitened(pos_h[p:])
        design = np.moveaxis(du / (2 * h)[:, None, None], 0, -1)
    starts = like.correlation if isinstance(like.correlation, tuple) else (joint.correlation,) * 3
    att_term = like.attitude if like.attitude is not None and len(like.attitude.t) >= 10 else None
    if design is None:      # nothing fitted, or a failed step: the joint estimate as it is
        scales, corr = np.eye(3), (joint.correlation,) * 3
        new_att = None if att_term is None else att_term.refit(att[0], n_parameters=logpost.ndim)
    else:
        # the positions' and the attitudes' components together: every parameter moves both
        series = [ResidualSeries(like.t, u, design, starts)]
        if att_term is not None:
            design_att = np.moveaxis((att_h[:p] - att_h[p:]) / (2 * h)[:, None, None], 0, -1)
            series.append(att_term.residual_series(att[0], design_att))
        fits = component_errors(series)
        s_j, corr = fits[0]
        scales = np.diag(s_j ** 2)
        new_att = None if att_term is None else att_term.with_errors(np.diag(fits[1][0] ** 2), fits[1][1])
    new_like = shaped.with_errors(scales, corr)
    if new_att is not None:
        new_like = new_like.with_attitude(new_att)
    lc = np.linalg.cholesky(joint.sigma_u)
    total = ErrorModel(sigma_u=lc @ scales @ lc.T, correlation=corr)
    return LogPosterior(logpost.space, logpost.priors, new_like), total


def error_model_summary(stated: TrackLikelihood, used: TrackLikelihood) -> dict:
    """What the fit used relative to the track's stated errors: the covariance ``Sigma_u`` of the
    residuals whitened by the stated covariances (Cholesky order: x, then y given x, then z given
    x and y; identity if unchanged), its per-component scales, and the temporal correlation:
    ``components`` one per whitened component (or one for all), ``fraction`` the largest
    correlated share, ``tau_s`` the longest correlation time of a correlated component."""
    L0 = (np.linalg.cholesky(stated.cov[0]) if stated.cov is not None else np.diag(stated.sigma[0]))
    S1 = used.cov[0] if used.cov is not None else np.diag(used.sigma[0] ** 2)
    Li = np.linalg.inv(L0)
    sig = Li @ S1 @ Li.T
    corr = used.correlation if isinstance(used.correlation, tuple) else (used.correlation,)
    comps = [correlation_summary(c) for c in corr]
    taus = [c["tau_s"] for c in comps if c["tau_s"] is not None]
    return {"sigma_u": (0.5 * (sig + sig.T)).tolist(), "scales": np.sqrt(np.diag(sig)).tolist(),
            "fraction": max(c["fraction"] for c in comps), "tau_s": max(taus) if taus else None,
            "components": comps}

