"""Re-estimating the measurement error model from the fit's residuals (``errors="refit"``).

The estimator against draws of known covariance and correlation; the refitted likelihood
against a dense Gaussian; and whole fits whose stated errors are wrong (too small, or
independent when they are correlated): refitted, the posterior widths match the Cramer-Rao
bound of the *true* noise, computed independently from the model's Jacobian.
"""

from __future__ import annotations

import numpy as np
import pytest
from cramer_rao import cramer_rao

from dynamics import LITERATURE, REFERENCE_THROW
from inference import (
    ErrorCorrelation,
    FitWarning,
    TrackData,
    TrackLikelihood,
    column_basis,
    estimate_error_model,
    fit,
)
from inference.synthetic import true_positions

NAMES = ("CL0", "CLa", "CD0", "CDa")
TRUTH = np.array([LITERATURE["seed"].as_dict()[n] for n in NAMES])


def _correlated(rng, t, corr: ErrorCorrelation, sigma_u: np.ndarray) -> np.ndarray:
    """Draws (m, 3) with covariance C(t) (x) sigma_u."""
    Lt = np.linalg.cholesky(corr.matrix(t))
    Ls = np.linalg.cholesky(sigma_u)
    return Lt @ rng.standard_normal((t.size, 3)) @ Ls.T


def test_estimator_recovers_covariance_and_correlation():
    rng = np.random.default_rng(3)
    t = np.arange(600) / 120.0
    sigma_u = np.array([[2.0, -0.8, 0.3], [-0.8, 1.5, 0.0], [0.3, 0.0, 0.4]])
    corr = ErrorCorrelation(0.6, 0.04)
    em = estimate_error_model(t, _correlated(rng, t, corr, sigma_u))
    scale = np.sqrt(np.outer(np.diag(sigma_u), np.diag(sigma_u)))
    assert np.all(np.abs(em.sigma_u - sigma_u) / scale < 0.25), em.sigma_u
    assert abs(em.correlation.fraction - 0.6) < 0.1
    assert 0.025 < em.correlation.tau < 0.065


def test_estimator_recovers_a_slow_part():
    """White + fast + slow exponential residuals (the attitude's, ``slow_tau``): the slow share
    and time constant come back; without a slow part in the draws none is kept."""
    rng = np.random.default_rng(6)
    t = np.arange(1500) / 120.0
    truth = ErrorCorrelation(0.3, 0.015, 0.4, 0.2)
    u = np.linalg.cholesky(truth.matrix(t)) @ rng.standard_normal(t.size) * 1.3
    em = estimate_error_model(t, u[:, None], slow_tau=(0.05, 0.5))
    c = em.correlation
    assert abs(c.slow_fraction - 0.4) < 0.1 and 0.13 < c.slow_tau < 0.3, c
    assert abs(c.fraction - 0.3) < 0.1 and c.tau < 0.05, c
    assert em.scales[0] == pytest.approx(1.3, rel=0.15)
    fast = ErrorCorrelation(0.5, 0.015)
    u = np.linalg.cholesky(fast.matrix(t)) @ rng.standard_normal(t.size)
    assert estimate_error_model(t, u[:, None], slow_tau=(0.05, 0.5)).correlation.slow_fraction == 0.0


def test_restricted_likelihood_is_that_of_the_residual_contrasts():
    """With the fitted parameters' derivatives ``X`` the profile is the restricted (REML) one: up
    to a constant, the likelihood of ``A^T u`` (``A`` an orthonormal basis of the complement of
    ``X``, the part of the residuals no parameter can produce), scale profiled, for each
    candidate correlation (white, fast, fast + slow)."""
    from scipy.linalg import null_space

    from inference.error_model import _profile, column_basis

    rng = np.random.default_rng(8)
    t = np.arange(120) / 120.0
    X = np.stack([t**i for i in range(4)], axis=1) + 0.01 * rng.standard_normal((t.size, 4))
    u = np.linalg.cholesky(ErrorCorrelation(0.2, 0.01, 0.6, 0.3).matrix(t)) @ rng.standard_normal(t.size)
    A = null_space(X.T)
    m, p = X.shape

    def dense(c: ErrorCorrelation) -> float:
        B = A.T @ c.matrix(t) @ A
        a = A.T @ u
        return -0.5 * (m - p) * np.log(a @ np.linalg.solve(B, a) / (m - p)) - 0.5 * np.linalg.slogdet(B)[1]

    cands = [ErrorCorrelation(0.0, 1.0), ErrorCorrelation(0.5, 0.02), ErrorCorrelation(0.2, 0.01, 0.6, 0.3),
             ErrorCorrelation(0.1, 0.01, 0.8, 0.5)]
    d = np.array([dense(c) for c in cands])
    f = np.array([_profile(t, u[:, None], c, m - p, column_basis(X))[0] for c in cands])
    np.testing.assert_allclose(f - f[0], d - d[0], atol=1e-9)


def test_stacked_restricted_likelihood_is_the_dense_one():
    """The error refit's REML over two data sets at different times (positions: three
    components, attitudes: two): with ``J`` the derivatives of all five components in the
    fitted parameters and ``Sigma = blockdiag(s_j^2 C_j(t_j))``, up to a constant (the same for
    every scale and correlation) ``-1/2 [ln det Sigma + ln det J^T Sigma^-1 J + r^T Sigma^-1 r]``,
    ``r`` the generalised least-squares residual, evaluated densely."""
    from inference.error_model import _restricted_loglike, _whitened_gram

    rng = np.random.default_rng(3)
    times = [np.sort(rng.uniform(0.0, 0.5, 50)), np.sort(rng.uniform(0.01, 0.45, 35))]
    p = 4
    designs = [rng.standard_normal((t.size, k, p)) + np.stack([t**i for i in range(p)], axis=1)[:, None]
               for t, k in zip(times, (3, 2), strict=True)]
    us = [rng.standard_normal((t.size, k)) for t, k in zip(times, (3, 2), strict=True)]
    comps = [(t, u[:, j], d[:, j]) for t, u, d in zip(times, us, designs, strict=True)
             for j in range(u.shape[1])]
    J = np.concatenate([d for _, _, d in comps])                # component-major rows
    y = np.concatenate([u for _, u, _ in comps])
    n = [t.size for t, _, _ in comps]

    def dense(scales, corrs) -> float:
        blocks = [s**2 * c.matrix(t) for s, c, (t, _, _) in zip(scales, corrs, comps, strict=True)]
        S = np.zeros((sum(n), sum(n)))
        for j, blk in enumerate(blocks):
            S[sum(n[:j]):sum(n[:j + 1]), sum(n[:j]):sum(n[:j + 1])] = blk
        Si = np.linalg.inv(S)
        A = J.T @ Si @ J
        r = y - J @ np.linalg.solve(A, J.T @ Si @ y)
        return -0.5 * (np.linalg.slogdet(S)[1] + np.linalg.slogdet(A)[1] + r @ Si @ r)

    def fast(scales, corrs) -> float:
        parts = [_whitened_gram(t, np.column_stack([u, d]), c)
                 for (t, u, d), c in zip(comps, corrs, strict=True)]
        return _restricted_loglike([g for g, _ in parts], [ld for _, ld in parts], np.log(scales),
                                   np.array(n))

    white = ErrorCorrelation(0.0, 1.0)
    cases = [((1.0,) * 5, (white,) * 5),
             ((0.7, 1.3, 2.0, 0.9, 1.6), (ErrorCorrelation(0.5, 0.02), white, ErrorCorrelation(0.9, 0.2),
                                           ErrorCorrelation(0.2, 0.01, 0.6, 0.3), white)),
             ((1.1, 0.9, 0.5, 2.5, 0.4), (ErrorCorrelation(0.2, 0.01), ErrorCorrelation(0.8, 0.05), white,
                                           white, ErrorCorrelation(0.1, 0.02, 0.7, 0.1)))]
    d = np.array([dense(*c) for c in cases])
    f = np.array([fast(*c) for c in cases])
    np.testing.assert_allclose(f - f[0], d - d[0], atol=1e-8)


def test_joint_error_refit_is_honest_where_each_component_against_its_own_derivatives_is_not():
    """A linear model whose 16 parameters each move all five components (three sampled at 60 Hz,
    two at 40 Hz, offset: positions and attitudes), errors of known scales and temporal
    correlations (white; fast; fast + slow exponential). The truth: the generalised
    least-squares estimates' covariance under the true errors (the sandwich
    ``A^-1 J^T W S W J A^-1`` with the estimated model's weights ``W``, ``A = J^T W J``). The
    joint REML of the five (:func:`component_errors`) recovers the white components' scales,
    and the widths it states, ``sqrt(diag A^-1)``, are those of the truth (geometric mean of
    the ratio 0.65-1.05 over six single draws); each component against its own derivatives
    alone (the former attitude refit, ``estimate_error_model(design=X[:, j])``), whose 16
    smooth columns absorb that component's slow errors, misses them and states widths about
    half the truth's (0.47-0.54)."""
    from scipy.linalg import block_diag

    from inference import ResidualSeries, component_errors

    rng = np.random.default_rng(1)
    p, slow_tau = 16, (0.05, 0.5)
    times = (np.arange(60) / 60.0, 0.004 + np.arange(40) / 40.0)
    white = ErrorCorrelation(0.0, 1.0)
    scales = (1.5, 1.0, 0.7, 2.0, 0.8)
    corrs = (white, ErrorCorrelation(0.7, 0.15), white, ErrorCorrelation(0.2, 0.02, 0.6, 0.25), white)
    series_of = (0, 0, 0, 1, 1)
    legendre = [np.polynomial.legendre.legvander(2 * t / t[-1] - 1, p - 1) for t in times]
    X = [legendre[k] @ rng.standard_normal((p, p)) for k in series_of]       # (m_j, p) each
    J = np.concatenate(X)

    def dense(sc, co):
        return block_diag(*[s * s * c.matrix(times[k]) for s, c, k in zip(sc, co, series_of, strict=True)])

    S_true = dense(scales, corrs)

    def width_ratio(S):
        """Geometric mean over the parameters of the stated width over the true one."""
        Si = np.linalg.inv(S)
        Ai = np.linalg.inv(J.T @ Si @ J)
        true = Ai @ J.T @ Si @ S_true @ Si @ J @ Ai
        return float(np.exp(0.5 * np.mean(np.log(np.diag(Ai) / np.diag(true)))))

    Lt = np.linalg.cholesky(S_true)
    found, joint, own = [], [], []
    for _ in range(2):
        e = Lt @ rng.standard_normal(J.shape[0])
        r = e - J @ np.linalg.lstsq(J, e, rcond=None)[0]                    # residuals at the optimum
        rj = np.split(r, np.cumsum([x.shape[0] for x in X])[:-1])
        (sa, ca), (sb, cb) = component_errors(
            [ResidualSeries(times[0], np.column_stack(rj[:3]), np.stack(X[:3], axis=1), (white,) * 3),
             ResidualSeries(times[1], np.column_stack(rj[3:]), np.stack(X[3:], axis=1), (white,) * 2,
                            slow_tau=slow_tau)])
        found.append(np.concatenate([sa, sb]))
        joint.append(width_ratio(dense(found[-1], ca + cb)))
        ems = [estimate_error_model(times[k], rj[j][:, None], design=X[j], slow_tau=slow_tau if k else None)
               for j, k in enumerate(series_of)]
        own.append(width_ratio(dense([em.scales[0] for em in ems], [em.correlation for em in ems])))
    ratio = np.mean(found, axis=0) / np.array(scales)
    assert np.all(np.abs(ratio[[0, 2, 4]] - 1) < 0.25), ratio
    assert 0.75 < np.mean(joint) < 1.25, joint
    assert np.mean(own) < 0.6, own


def test_estimator_leaves_white_unit_noise_alone():
    rng = np.random.default_rng(4)
    t = np.arange(500) / 100.0
    em = estimate_error_model(t, rng.standard_normal((500, 3)))
    np.testing.assert_allclose(em.scales, 1.0, atol=0.08)
    assert em.correlation.fraction < 0.1


def test_estimator_rejects_bad_residuals():
    t = np.arange(20) / 100.0
    with pytest.raises(ValueError, match="shape"):
        estimate_error_model(t, np.zeros((19, 3)))          # one row per time
    with pytest.raises(ValueError, match="shape"):
        estimate_error_model(t, np.zeros(20))
    bad = np.ones((20, 3))
    bad[3, 1] = np.nan
    with pytest.raises(ValueError, match="finite"):
        estimate_error_model(t, bad)


def test_refitted_likelihood_is_the_dense_gaussian():
    # with_errors(sigma_u, corr): ln L = -1/2 r^T (C (x) S')^-1 r with S'_i = L_i sigma_u L_i^T
    rng = np.random.default_rng(5)
    m = 30
    t = np.sort(rng.uniform(0, 0.5, m))
    A = rng.standard_normal((m, 3, 3)) * 0.003
    cov = np.einsum("kij,klj->kil", A, A) + np.eye(3) * 1e-5
    y = rng.standard_normal((m, 3)) * 0.01
    like = TrackLikelihood(t, y, np.sqrt(np.diagonal(cov, axis1=1, axis2=2)), cov, t0=0.0)
    sigma_u = np.array([[1.7, 0.4, 0.0], [0.4, 0.9, -0.2], [0.0, -0.2, 0.5]])
    corr = ErrorCorrelation(0.7, 0.05)
    new = like.with_errors(sigma_u, corr)
    model = rng.standard_normal((2, m, 3)) * 0.01
    chi2 = np.sum(new.whitened(model) ** 2, axis=1)
    L = np.linalg.cholesky(cov)
    S = L @ sigma_u @ np.transpose(L, (0, 2, 1))
    big = np.zeros((3 * m, 3 * m))
    C = corr.matrix(t)
    # dense covariance of the residual vector ordered (sample, component)
    Lr = np.zeros((3 * m, 3 * m))
    for i in range(m):
        Lr[3 * i:3 * i + 3, 3 * i:3 * i + 3] = np.linalg.cholesky(S[i])
    big = Lr @ np.kron(C, np.eye(3)) @ Lr.T
    for n in range(2):
        r = (y - model[n]).ravel()
        np.testing.assert_allclose(chi2[n], r @ np.linalg.solve(big, r), rtol=1e-8)


@pytest.mark.parametrize("case", ["sigma_too_small", "correlation_unstated"])
def test_refit_makes_wrong_stated_errors_honest(case):
    # the track states 1 cm independent errors; the truth is 2 cm independent, or 1 cm with a
    # strongly correlated part. As stated, the posterior is too narrow; refitted, its widths
    # match the Cramer-Rao bound of the true noise
    t = np.arange(0, 2.0, 1 / 120)
    rng = np.random.default_rng(11)
    pos = true_positions(REFERENCE_THROW, t)
    stated = 0.01
    if case == "sigma_too_small":
        true_sigma, corr = 0.02, None
        noise = rng.normal(0.0, true_sigma, pos.shape)
    else:
        true_sigma, corr = 0.01, ErrorCorrelation(0.8, 0.06)
        noise = true_sigma * _correlated(rng, t, corr, np.eye(3))
    obs = pos + noise
    sig = np.full(obs.shape, stated)
    data = TrackData(t=t, positions=obs, sigma=sig, raw_t=t, raw_positions=obs, raw_sigma=sig)
    common = dict(initial_state=REFERENCE_THROW, walkers=16, steps=2500, seed=2, threads=1,
                  progress=False)
    # both fits say the stated errors are wrong (inference.checks)
    with pytest.warns(FitWarning, match="contradict the track's stated errors"):
        as_stated = fit(data, errors="track", **common)
    with pytest.warns(FitWarning, match="does not fit the track within its stated errors"):
        refit = fit(data, **common)
    # (the chains' convergence is not what this checks: 2,500 steps are ~50 tau)
    def codes(post):
        return [w["code"] for w in post.warnings if w["code"] != "not_converged"]

    assert codes(as_stated) == ["residuals_inconsistent"]
    assert codes(refit) == ["misfit"]
    crb, _ = cramer_rao(t, true_sigma, correlation=corr)
    ratio_stated = as_stated.std[:4] / crb
    ratio_refit = refit.std[:4] / crb
    assert np.all(ratio_stated < 0.75), ratio_stated
    # each component's correlation is estimated from its own residuals (~20 correlation times
    # here): its scale to ~15 %
    assert np.all((ratio_refit > 0.75) & (ratio_refit < 1.33)), ratio_refit
    em = refit.settings["error_model"]
    assert refit.settings["errors"] == "refit"
    if case == "sigma_too_small":
        np.testing.assert_allclose(em["scales"], 2.0, rtol=0.1)
        assert em["fraction"] < 0.15
    else:
        assert abs(em["fraction"] - 0.8) < 0.1 and 0.03 < em["tau_s"] < 0.1
    assert np.all(np.abs((refit.mean[:4] - TRUTH) / refit.std[:4]) < 3.5)


def test_refit_gives_each_component_its_own_correlation():
    """The height's errors slowly correlated, the ground plane's white (as the height's are
    slower than the others' on rendered footage): the refit finds each component's correlation
    (REML), and the Laplace widths of a known-throw fit match the Cramer-Rao bound of the true
    per-axis noise; one correlation for all three would understate the height's."""
    from inference.fitting import build_posterior, least_squares_fit

    t = np.arange(0, 2.5, 1 / 120)
    rng = np.random.default_rng(12)
    pos = true_positions(REFERENCE_THROW, t)
    slow = ErrorCorrelation(0.85, 0.15)
    noise = 0.01 * np.column_stack([rng.standard_normal((t.size, 2)),
                                    np.linalg.cholesky(slow.matrix(t)) @ rng.standard_normal(t.size)])
    obs = pos + noise
    sig = np.full(obs.shape, 0.01)
    data = TrackData(t=t, positions=obs, sigma=sig, raw_t=t, raw_positions=obs, raw_sigma=sig)
    logpost, *_ = build_posterior(data, initial_state=REFERENCE_THROW)
    lsq = least_squares_fit(logpost)
    cx, cy, cz = lsq.logpost.likelihood.correlation
    assert cx.fraction < 0.3 and cy.fraction < 0.3, (cx, cy)
    assert cz.fraction > 0.6 and 0.05 < cz.tau < 0.4, cz
    crb, _ = cramer_rao(t, 0.01, correlation=(None, None, slow))
    ratio = np.sqrt(np.diag(lsq.optimum.cov))[:4] / crb
    assert np.all((ratio > 0.8) & (ratio < 1.25)), ratio


def test_a_parameter_on_its_prior_bound_is_not_in_the_restricted_likelihood():
    """REML counts what the free parameters absorb; one held at a finite bound absorbs nothing
    along its direction (the data push it further), so it is left out; infinite bounds (the
    Gaussian priors) hold nothing."""
    from inference.error_model import at_bound

    inf = np.inf
    held = at_bound([0.0, 1.0, 0.5, 3.0, -1e-12], [0.0, -1.0, 0.0, -inf, -inf], [1.0, 1.0, 1.0, inf, 0.0])
    assert held.tolist() == [True, True, False, False, True]


def test_unknown_errors_mode_is_refused():
    t = np.arange(0, 1.0, 0.01)
    pos = true_positions(REFERENCE_THROW, t)
    sig = np.full(pos.shape, 0.01)
    data = TrackData(t=t, positions=pos, sigma=sig)
    with pytest.raises(ValueError, match="errors mode"):
        fit(data, initial_state=REFERENCE_THROW, errors="guess", progress=False)



def _openblas_threads():
    """``set(n)`` of the OpenBLAS numpy is linked with and its thread count now (None: not found)."""
    import ctypes

    try:
        with open("/proc/self/maps") as maps:
            paths = sorted({ln.split()[-1] for ln in maps if "openblas" in ln.lower() and "/" in ln})
    except OSError:
        return None
    for path in paths:
        lib = ctypes.CDLL(path)
        for prefix, suffix in (("scipy_openblas", "64_"), ("openblas", "64_"), ("openblas", "")):
            try:
                setter = getattr(lib, f"{prefix}_set_num_threads{suffix}")
                getter = getattr(lib, f"{prefix}_get_num_threads{suffix}")
            except AttributeError:
                continue
            return setter, getter()
    return None


def test_error_refit_does_not_depend_on_blas_threads():
    """The REML error refit of a long track (2000 samples, 18 parameters) gives the same bits
    with one BLAS thread as with two: a sweep's process-pool workers and a serial run must
    agree exactly, whatever threads each has (OpenBLAS's own SVD of the design differs there)."""
    found = _openblas_threads()
    if found is None:
        pytest.skip("numpy's OpenBLAS not found: cannot set its thread count")
    setter, before = found
    rng = np.random.default_rng(1)
    m, p = 2000, 18
    t = np.cumsum(rng.uniform(0.008, 0.009, m))
    design = rng.normal(size=(m, p)) @ rng.normal(size=(p, p))
    u = rng.normal(size=(m, 1)) + 0.3 * np.cumsum(rng.normal(size=(m, 1)), axis=0) / np.sqrt(m)
    out = []
    try:
        for n in (1, 2):
            setter(n)
            em = estimate_error_model(t, u, n_parameters=p, design=design)
            svd = np.linalg.svd(design / np.linalg.norm(design, axis=0), full_matrices=False)[0]
            out.append((column_basis(design).tobytes(), em.sigma_u.tobytes(), em.correlation,
                        svd.tobytes()))
    finally:
        setter(before)
    if out[0][3] == out[1][3]:
        pytest.skip("this BLAS's SVD does not depend on its thread count here: nothing to compare")
    assert out[0][:3] == out[1][:3]
