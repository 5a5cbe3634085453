"""The quasi-Newton search of tracking.noise_search on likelihoods with closed-form maxima.

The problem (shaped like the filter's: log scales of a few correlated error sources): samples
``(a_k, b_k, c_k)`` with mean zero, ``(a, b)`` bivariate normal and ``c`` independent, over
``theta = (log s_a, log s_b, atanh rho, log s_c)``; ``f = sum_k f_k`` with ``f_k`` the negative
log-density of sample ``k`` (one term per sample, like the filter's per-time terms). The maximum
is the root mean square of each variable and the sample correlation ``sum ab / sqrt(sum a^2
sum b^2)``.
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import minimize

from tracking.noise_search import minimise

LB, UB = np.full(4, -25.0), np.full(4, 25.0)


def _samples(n=300, seed=5):
    rng = np.random.default_rng(seed)
    sa, sb, rho, sc = 3.0, 0.1, 0.8, 0.5
    ab = rng.multivariate_normal([0.0, 0.0], [[sa * sa, rho * sa * sb], [rho * sa * sb, sb * sb]], n)
    return np.column_stack([ab, rng.normal(0.0, sc, n)])


def _nll(data):
    a, b, c = data.T

    def fun(ths):
        ths = np.atleast_2d(ths)
        la, lb_, z, lc = (ths[:, i:i + 1] for i in range(4))
        r = np.tanh(z)
        ua, ub = a / np.exp(la), b / np.exp(lb_)
        q = (ua * ua - 2 * r * ua * ub + ub * ub) / (1 - r * r)
        parts = (0.5 * q + la + lb_ + 0.5 * np.log(1 - r * r) + 0.5 * (c / np.exp(lc)) ** 2 + lc
                 + 1.5 * np.log(2 * np.pi))
        return parts.sum(axis=1), parts

    return fun


def _mle(data):
    a, b, c = data.T
    r = np.sum(a * b) / np.sqrt(np.sum(a * a) * np.sum(b * b))
    rms = np.sqrt(np.mean(data**2, axis=0))
    return np.array([np.log(rms[0]), np.log(rms[1]), np.arctanh(r), np.log(rms[2])])


def test_reaches_the_closed_form_maximum():
    data = _samples()
    fun, best = _nll(data), _mle(data)
    f_best = fun(best)[0][0]
    for curvature in ("fd", "outer"):
        res = minimise(fun, np.zeros(4), LB, UB, tol=1e-6, gtol=1e-3, curvature=curvature)
        assert res.converged, curvature
        assert res.f - f_best < 1e-4, (curvature, res.f, f_best)
        assert np.max(np.abs(res.x - best)) < 1e-3, curvature
        assert res.passes < 200


def test_warm_start_from_its_own_curvature_estimate():
    """A second search from nearby with the returned inverse Hessian converges in a few steps."""
    data = _samples()
    fun, best = _nll(data), _mle(data)
    first = minimise(fun, np.zeros(4), LB, UB, tol=1e-6, gtol=1e-3, curvature="fd")
    again = minimise(fun, best + 0.05, LB, UB, tol=1e-6, gtol=1e-3, hinv0=first.hinv)
    assert again.converged and again.f - fun(best)[0][0] < 1e-4
    assert again.iterations <= 8


def test_holds_variables_at_active_bounds():
    """The maximum outside the box: the answer is on the bound, where scipy's L-BFGS-B ends too."""
    data = _samples()
    fun, best = _nll(data), _mle(data)
    lb, ub = LB.copy(), UB.copy()
    lb[2], ub[2] = -3.0, 3.0  # |rho| < tanh(3)
    ub[0] = best[0] - 1.0  # s_a held below its estimate
    res = minimise(fun, np.zeros(4), lb, ub, tol=1e-8, gtol=1e-5, curvature="fd")
    ref = minimize(lambda x: fun(x)[0][0], np.zeros(4), method="L-BFGS-B",
                   bounds=list(zip(lb, ub, strict=True)), options={"ftol": 1e-15, "gtol": 1e-9})
    assert res.x[0] == ub[0] and abs(ref.x[0] - ub[0]) < 1e-12
    assert abs(res.f - ref.fun) < 1e-4
    assert np.all(res.x >= lb) and np.all(res.x <= ub)


def test_backs_off_from_non_finite_values():
    """Values that are not finite (a filter pass whose covariance broke) count as worse."""
    data = _samples()
    base, best = _nll(data), _mle(data)

    def fun(ths):
        v, parts = base(ths)
        broken = np.atleast_2d(ths)[:, 3] < best[3] - 0.5
        return np.where(broken, np.nan, v), parts

    x0 = best + np.array([0.3, -0.5, 0.5, 2.0])
    res = minimise(fun, x0, LB, UB, tol=1e-6, gtol=1e-3, curvature="fd")
    assert res.converged and res.f - base(best)[0][0] < 1e-4
