"""The correlated-error (white + AR(1)) raw likelihood against dense-covariance Gaussians."""

from __future__ import annotations

import json

import numpy as np
import pytest
from scipy.linalg import cho_factor, cho_solve
from scipy.stats import multivariate_normal

from dynamics import LITERATURE, REFERENCE_THROW
from dynamics.state import as_state_vector
from inference import ErrorCorrelation, TemporalWhitener, TrackData, TrackLikelihood


def _times(rng: np.random.Generator, m: int) -> np.ndarray:
    """Irregular increasing times with a gap (a missed stretch of frames)."""
    dt = np.full(m - 1, 1 / 120) * rng.uniform(0.8, 1.2, m - 1)
    dt[m // 2] = 0.1
    return np.concatenate([[0.0], np.cumsum(dt)])


def test_whitener_matches_dense_gaussian() -> None:
    rng = np.random.default_rng(1)
    t = _times(rng, 37)
    corr = ErrorCorrelation(0.8, 0.03)
    C = corr.matrix(t)
    e = rng.standard_normal((4, t.size, 3)) * 1.7
    w = TemporalWhitener(t, corr)
    fast = -0.5 * np.sum(w.whiten(e) ** 2, axis=(1, 2)) - 0.5 * 3 * (w.log_det() + t.size * np.log(2 * np.pi))
    dense = [sum(multivariate_normal(mean=np.zeros(t.size), cov=C).logpdf(e[n, :, j]) for j in range(3))
             for n in range(4)]
    np.testing.assert_allclose(fast, dense, rtol=1e-9)
    np.testing.assert_allclose(w.log_det(), np.linalg.slogdet(C)[1], rtol=1e-9)


def test_innovations_are_the_dense_cholesky_solve() -> None:
    """The compiled recursion gives ``L^-1 e`` (``C = L L^T``) for every series, in any layout."""
    rng = np.random.default_rng(3)
    t = _times(rng, 61)
    corr = ErrorCorrelation(0.7, 0.04)
    L = np.linalg.cholesky(corr.matrix(t))
    w = TemporalWhitener(t, corr)
    e = rng.standard_normal((2, 3, t.size, 2))
    dense = np.einsum("ij,abjk->abik", np.linalg.inv(L), e)
    np.testing.assert_allclose(w.whiten(e), dense, atol=1e-12)
    np.testing.assert_allclose(w.whiten(e[0, 1]), dense[0, 1], atol=1e-12)
    np.testing.assert_allclose(w.whiten(np.asfortranarray(e[1])), dense[1], atol=1e-12)
    with pytest.raises(ValueError, match=r"shape \(\.\.\., 61, k\)"):
        w.whiten(e[..., :-1, :])


def test_two_exponential_whitening_is_the_dense_cholesky_solve() -> None:
    """White + fast + slow exponential (the attitude's errors): the two-state recursion gives
    ``L^-1 e`` of the dense correlation and its log-determinant, gaps included."""
    rng = np.random.default_rng(5)
    t = _times(rng, 150)
    corr = ErrorCorrelation(0.35, 0.012, 0.45, 0.2)
    C = corr.matrix(t)
    dt = np.abs(t[:, None] - t[None, :])
    # the matrix is the sum of its three parts (independent of ErrorCorrelation.matrix's code)
    np.testing.assert_allclose(C, 0.2 * np.eye(t.size) + 0.35 * np.exp(-dt / 0.012)
                               + 0.45 * np.exp(-dt / 0.2), atol=1e-15)
    L = np.linalg.cholesky(C)
    w = TemporalWhitener(t, corr)
    e = rng.standard_normal((3, t.size, 2))
    np.testing.assert_allclose(w.whiten(e), np.einsum("ij,ajk->aik", np.linalg.inv(L), e), atol=1e-10)
    assert w.log_det() == pytest.approx(np.linalg.slogdet(C)[1], abs=1e-10)


def test_whitened_series_are_white() -> None:
    """Correlated draws (dense Cholesky) come out with unit variance and no lag correlation."""
    rng = np.random.default_rng(2)
    t = np.arange(300) / 120.0
    corr = ErrorCorrelation(0.9, 0.05)
    L = np.linalg.cholesky(corr.matrix(t))
    e = np.einsum("ij,njk->nik", L, rng.standard_normal((200, t.size, 1)))
    assert abs(np.corrcoef(e[:, 1:, 0].ravel(), e[:, :-1, 0].ravel())[0, 1] - 0.9 * np.exp(-1 / 6)) < 0.02
    u = TemporalWhitener(t, corr).whiten(e)
    assert abs(u.std() - 1) < 0.01
    for lag in (1, 2, 5):
        assert abs(np.corrcoef(u[:, lag:, 0].ravel(), u[:, :-lag, 0].ravel())[0, 1]) < 0.01


def _flight_likelihood(correlation, rng, *, m: int = 25):
    t = np.linspace(0.0, 0.6, m)
    like0 = TrackLikelihood(t, np.zeros((m, 3)), np.ones((m, 3)), t0=0.0)
    state = as_state_vector(REFERENCE_THROW)[None]
    coefs = LITERATURE["seed"].to_array()[None]
    pos, ok = like0.predict(state, coefs)
    assert ok[0]
    A = rng.standard_normal((m, 3, 3)) * 0.004
    cov = np.einsum("kij,klj->kil", A, A) + np.eye(3) * 1e-5
    y = pos[0] + rng.standard_normal((m, 3)) * 0.01
    sigma = np.sqrt(np.einsum("kii->ki", cov))
    like = TrackLikelihood(t, y, sigma, cov, t0=0.0, correlation=correlation)
    return like, state, coefs, t, y, cov


def test_track_likelihood_matches_dense_covariance() -> None:
    """ln L equals -1/2 r^T Sigma^-1 r with Cov(r_k, r_l) = C_kl L_k L_l^T (3m x 3m, dense)."""
    rng = np.random.default_rng(3)
    corr = ErrorCorrelation(0.75, 0.08)
    like, state, coefs, t, y, cov = _flight_likelihood(corr, rng)
    states = np.repeat(state, 3, axis=0)
    cf = np.repeat(coefs, 3, axis=0)
    cf[1, 0] += 0.01
    cf[2, 2] += 0.02
    pos, ok = like.predict(states, cf)
    assert np.all(ok)
    Lc = np.linalg.cholesky(cov)
    C = corr.matrix(t)
    m = t.size
    Sigma = np.einsum("kl,kij,lnj->kiln", C, Lc, Lc).reshape(3 * m, 3 * m)
    fac = cho_factor(Sigma)
    r = (y[None] - pos).reshape(3, -1)
    dense = np.array([-0.5 * ri @ cho_solve(fac, ri) for ri in r])
    np.testing.assert_allclose(like.log_like(states, cf), dense, rtol=1e-9)


def test_independent_case_unchanged() -> None:
    rng = np.random.default_rng(4)
    like_c, state, coefs, t, y, cov = _flight_likelihood(ErrorCorrelation(0.0, 0.05), rng)
    like_i = TrackLikelihood(t, y, like_c.sigma, cov, t0=0.0)
    assert like_c.log_like(state, coefs)[0] == like_i.log_like(state, coefs)[0]
    # correlated errors carry less information: a smooth model change costs a smaller chi-square
    exact = like_i.predict(state, coefs)[0][0]
    like_i = TrackLikelihood(t, exact, like_c.sigma, cov, t0=0.0)
    like_r = TrackLikelihood(t, exact, like_c.sigma, cov, t0=0.0, correlation=ErrorCorrelation(0.9, 0.2))
    shifted = coefs.copy()
    shifted[0, 0] += 0.05
    d_i = -like_i.log_like(state, shifted)[0]
    d_r = -like_r.log_like(state, shifted)[0]
    assert like_r.log_like(state, coefs)[0] == 0.0
    assert 0 < d_r < 0.5 * d_i


def test_bad_correlation_is_refused() -> None:
    with pytest.raises(ValueError, match="fraction"):
        ErrorCorrelation(1.0, 0.05)
    with pytest.raises(ValueError, match="tau"):
        ErrorCorrelation(0.5, 0.0)


def test_trackdata_reads_correlation(tmp_path) -> None:
    """From a tracking-like object and from track.json beside measurements.csv."""
    t = np.arange(12) / 100.0
    p = np.column_stack([t, 0 * t, 1 + 0 * t])
    s = np.full((12, 3), 0.01)

    class Tr:
        pass

    tr = Tr()
    tr.t, tr.positions, tr.sigma, tr.cov = t, p, s, None
    tr.raw_t, tr.raw_positions, tr.raw_sigma, tr.raw_cov = t, p, s, None
    tr.raw_correlation = {"fraction": 0.6, "tau_s": 0.02}
    d = TrackData.from_track(tr)
    assert d.correlation("raw") == ErrorCorrelation(0.6, 0.02)
    assert d.correlation("smoothed") is None
    np.savetxt(tmp_path / "track.csv", np.column_stack([t, p, s]), delimiter=",",
               header="t,x,y,z,sigma_x,sigma_y,sigma_z", comments="")
    np.savetxt(tmp_path / "measurements.csv", np.column_stack([t, p, s]), delimiter=",",
               header="t,X,Y,Z,sigma_X,sigma_Y,sigma_Z", comments="")
    assert TrackData.from_csv(tmp_path / "track.csv", tmp_path / "measurements.csv").raw_correlation is None
    (tmp_path / "track.json").write_text(json.dumps({"raw_correlation": {"fraction": 0.3, "tau_s": 0.05}}))
    d = TrackData.from_csv(tmp_path / "track.csv", tmp_path / "measurements.csv")
    assert d.raw_correlation == ErrorCorrelation(0.3, 0.05)
