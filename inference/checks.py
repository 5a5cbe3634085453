"""Fit honesty checks: residual tests, misfit and prior-edge warnings, the track's warnings.

A fit's warnings are dicts ``{"code", "message", "source", ...values}`` (the project's
convention, as in ``track.json``): ``posterior.json`` lists them under ``"warnings"``, the
commands print each as ``warning: <message>`` on stderr, ``fit.rrd`` shows them as a text
document. What each code means and what to check is in ``docs/fit-warnings.md``.

Residual tests (:func:`residual_tests`), at the least-squares optimum, on the residuals
whitened by an error model (per-sample covariance, temporal correlation, common scale), which
are iid N(0, 1) if that model is right:

* chi^2 = sum w^2 against chi^2(nu), nu = 3 m - p (two-sided p-value);
* whiteness: the Ljung-Box statistic Q = m (m + 2) sum_k rho_k^2 / (m - k) of each component's
  sample autocorrelations rho_k over lags k = 1..h (h = min(10, m / 5)), summed over the three
  components, against chi^2(3 h).

Codes (:func:`assess_errors`, :func:`prior_edge_warnings`):

* ``misfit`` (``errors="refit"``): the refitted error model had to inflate the errors by more
  than :data:`INFLATION_LIMIT` (a whitened-residual scale, or the Laplace width of a free
  coefficient against the width with the track's errors), or a component's correlated fraction
  sits at its bound (>= :data:`FRACTION_LIMIT`) with a correlation time of at least
  :data:`TAU_SAMPLES_LIMIT` sampling intervals (shorter, it is sample-to-sample noise with
  little white part: on clean rendered footage components reach the bound over 1-2 intervals),
  or its correlation time spans more than
  :data:`TAU_SPAN_LIMIT` of the track: errors the flight model cannot follow (a wrong model,
  a wrong prior, or a wrong track), not honest noise.
* ``errors_overstated`` (``errors="refit"``): a whitened-residual scale below
  ``1 / INFLATION_LIMIT``: the track's sigma is larger than its scatter about the flight.
* ``residuals_inconsistent`` (``errors="track"``): the residual tests reject the track's
  errors as stated (p < :data:`P_LIMIT`), which the posterior is then sampled with.
* ``prior_edge``: a prior bound within :data:`EDGE_SIGMA` posterior sigma of the posterior
  mean, or the optimum on the bound: the prior, not the data, sets that side of the posterior.

The tests after the refit are recorded too (the refit sets chi^2 / nu to 1 by construction;
its whiteness p-value is not warned on: on rendered footage, whose fits are calibrated, it
falls below 1e-3 on 1 clip in 6, the single white + exponential correlation leaving a little
structure).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from scipy import stats

from dynamics.userwarnings import warning

from .data import TrackData
from .error_model import MAX_FRACTION, error_model_summary
from .posterior import LogPosterior
from .priors import PriorSet
from .sampler import Optimum

#: Largest error inflation (scale or Laplace-width ratio) the refit may make quietly.
INFLATION_LIMIT = 1.5
#: Refitted correlated fraction counted as at its bound (:data:`inference.error_model.MAX_FRACTION`).
FRACTION_LIMIT = 0.95
#: Correlation time, in median sampling intervals, from which a fraction at its bound counts.
TAU_SAMPLES_LIMIT = 3.0
#: Refitted correlation time, as a fraction of the track's span, counted as at its bound.
TAU_SPAN_LIMIT = 0.5
#: p-value below which a residual test rejects an error model.
P_LIMIT = 1e-3
#: Distance (posterior sigma) from the posterior mean within which a prior bound binds.
EDGE_SIGMA = 3.0


class FitWarning(RuntimeWarning):
    """A fit's result is not to be trusted as it stands (see :mod:`inference.checks`)."""


def residual_tests(logpost: LogPosterior, x: np.ndarray) -> dict[str, Any]:
    """chi^2 and Ljung-Box whiteness of the whitened residuals at ``x`` (see the module doc).

    Returns ``{"chi2", "dof", "chi2_per_dof", "p_chi2", "ljung_box", "lags", "p_white",
    "lag1_correlation"}`` (``lag1_correlation``: the three components' mean rho_1).
    """
    like = logpost.likelihood
    pos, ok = logpost.predict(np.asarray(x, dtype=np.float64)[None, :])
    if not ok[0]:
        raise ValueError("the flight at the optimum failed; cannot test the residuals")
    m = like.t.shape[0]
    w = like.whitened(pos)[0]
    chi2 = float(w @ w)
    dof = max(w.size - logpost.ndim, 1)
    p_chi2 = float(min(1.0, 2.0 * min(stats.chi2.sf(chi2, dof), stats.chi2.cdf(chi2, dof))))
    u = w.reshape(m, 3)
    u = u - u.mean(axis=0)
    h = max(1, min(10, m // 5))
    denom = np.sum(u * u, axis=0)
    rho = np.array([np.sum(u[k:] * u[:-k], axis=0) / denom for k in range(1, h + 1)])  # (h, 3)
    q = float(m * (m + 2) * np.sum(rho**2 / (m - np.arange(1, h + 1))[:, None]))
    return {"chi2": chi2, "dof": int(dof), "chi2_per_dof": chi2 / dof, "p_chi2": p_chi2,
            "ljung_box": q, "lags": int(h), "p_white": float(stats.chi2.sf(q, 3 * h)),
            "lag1_correlation": float(np.mean(rho[0]))}


def _rejected(tests: dict[str, Any]) -> bool:
    return tests["p_chi2"] < P_LIMIT or tests["p_white"] < P_LIMIT


def _p(p: float) -> str:
    return "p < 1e-15" if p < 1e-15 else f"p = {p:.1g}"


def _test_text(tests: dict[str, Any]) -> str:
    return (f"chi2/dof {tests['chi2_per_dof']:.2f}, {_p(tests['p_chi2'])}; lag-1 correlation "
            f"{tests['lag1_correlation']:.2f}, whiteness {_p(tests['p_white'])}")


def assess_errors(stated: LogPosterior, stated_opt: Optimum, used: LogPosterior, opt: Optimum, *,
                  errors: str) -> tuple[dict[str, Any], list[dict[str, Any]]]:
    """Residual tests before and after the error refit, and the warnings they give.

    Parameters
    ----------
    stated, stated_opt : LogPosterior, Optimum
        The posterior with the track's stated errors and its least-squares optimum.
    used, opt : LogPosterior, Optimum
        The posterior that is sampled (refitted errors, or ``stated`` itself) and its optimum.
    errors : {"refit", "track"}

    Returns
    -------
    record : dict
        ``{"stated": residual tests, "fitted": residual tests, "widening": {name: ratio}}``;
        ``widening`` is the Laplace width of each free coefficient with the used errors over
        that with the stated ones (1 with ``errors="track"``).
    warnings : list of dict
        ``misfit``, ``errors_overstated``, ``residuals_inconsistent`` entries (``source: fit``).
    """
    k = len(used.space.free)
    before = residual_tests(stated, stated_opt.x)
    after = before if used is stated else residual_tests(used, opt.x)
    width0 = np.sqrt(np.abs(np.diag(stated_opt.cov)))[:k]
    width1 = np.sqrt(np.abs(np.diag(opt.cov)))[:k]
    widening = {n: float(r) for n, r in zip(used.space.free, width1 / width0, strict=True)}
    record = {"stated": before, "fitted": after, "widening": widening}
    out: list[dict[str, Any]] = []
    if errors == "track":
        if _rejected(before):
            out.append(warning(
                "residuals_inconsistent",
                "the fit's residuals contradict the track's stated errors ("
                + _test_text(before) + "): the posterior widths rest on them; refit the errors "
                "(--errors refit), or check the model, the prior and the track",
                source="fit", errors="track", **_numbers(before)))
        return record, out
    em = error_model_summary(stated.likelihood, used.likelihood)
    scales = np.asarray(em["scales"])
    span = float(used.likelihood.t[-1] - used.likelihood.t[0])
    worst = max(widening, key=widening.get)
    reasons = []
    if scales.max() > INFLATION_LIMIT:
        reasons.append(f"errors scaled up to {scales.max():.2f}x the track's")
    if widening[worst] > INFLATION_LIMIT:
        reasons.append(f"{worst} posterior {widening[worst]:.1f}x as wide as with the track's errors")
    dt = float(np.median(np.diff(used.likelihood.t)))
    held = [c["fraction"] for c in em["components"]
            if c["fraction"] >= FRACTION_LIMIT and c["tau_s"] >= TAU_SAMPLES_LIMIT * dt]
    if held:
        reasons.append(f"{100 * max(held):.0f} % of the error variance correlated "
                       f"(bound {100 * MAX_FRACTION:.0f} %)")
    if em["tau_s"] is not None and em["tau_s"] >= TAU_SPAN_LIMIT * span:
        reasons.append(f"errors correlated over {em['tau_s']:.2f} s of a {span:.2f} s track")
    if reasons:
        out.append(warning(
            "misfit",
            "the flight model does not fit the track within its stated errors: the error refit "
            "had to widen them (" + "; ".join(reasons) + "): a wrong model, a wrong prior, or a "
            "wrong track (its errors, rig or timing); check the residuals in predictive.png, the "
            "prior bounds and the track's warnings",
            source="fit", max_scale=float(scales.max()), max_widening=widening[worst],
            fraction=float(em["fraction"]), tau_s=em["tau_s"], track_span_s=span,
            **_numbers(before)))
    if scales.min() < 1.0 / INFLATION_LIMIT:
        axes = ["xyz"[i] for i in np.flatnonzero(scales < 1.0 / INFLATION_LIMIT)]
        out.append(warning(
            "errors_overstated",
            f"the track's errors are larger than its scatter about the fitted flight (scaled "
            f"down to {scales.min():.2f}x along {', '.join(axes)}, in the frame of the track's "
            "covariance): the tracker overstates its sigma; the fit used the smaller errors, "
            "check the track",
            source="fit", min_scale=float(scales.min())))
    return record, out


def _numbers(tests: dict[str, Any]) -> dict[str, float]:
    return {k: tests[k] for k in ("chi2_per_dof", "p_chi2", "p_white", "lag1_correlation")}


def prior_edge_warnings(priors: PriorSet, samples: np.ndarray, optimum: np.ndarray
                        ) -> list[dict[str, Any]]:
    """``prior_edge`` entries: a finite bound within :data:`EDGE_SIGMA` posterior sigma of the
    posterior mean, or an optimum within 0.01 posterior sigma of it.

    Parameters
    ----------
    priors : PriorSet
    samples : ndarray, shape (k, ndim)
        Posterior samples.
    optimum : ndarray, shape (ndim,)
        The least-squares optimum.
    """
    mean = samples.mean(axis=0)
    std = samples.std(axis=0, ddof=1)
    out = []
    for i, name in enumerate(priors.names):
        for side, bound in (("lower", priors.low[i]), ("upper", priors.high[i])):
            if not np.isfinite(bound):
                continue
            distance = abs(mean[i] - bound) / std[i] if std[i] > 0 else np.inf
            on_bound = abs(optimum[i] - bound) <= max(0.01 * std[i], 1e-12 * max(abs(bound), 1.0))
            if distance >= EDGE_SIGMA and not on_bound:
                continue
            where = "the optimum is on it" if on_bound else "the optimum is inside"
            out.append(warning(
                "prior_edge",
                f"{name}: the prior's {side} bound {bound:g} cuts the posterior off ({where}; "
                f"mean {mean[i]:.4g} +/- {std[i]:.2g}, {distance:.1f} sigma from it): the data "
                f"ask for values the prior excludes; widen it (--prior {name}=flat:LOW:HIGH) if "
                "they are physical, else check the model and the track",
                source="fit", parameter=name, side=side, bound=float(bound),
                distance_sigma=float(distance), optimum_on_bound=bool(on_bound)))
    return out


def track_warnings(data: TrackData) -> list[dict[str, Any]]:
    """The track's own warnings (``track.json``), each marked ``"source": "track"``."""
    return [{**w, "source": "track"} for w in data.warnings]
