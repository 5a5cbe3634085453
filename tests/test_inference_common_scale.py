"""A single camera's clip-common depth scale, marginalised in the fit (inference.common_scale).

Checked against independent truths: the dense Gaussian with covariance ``S + f^2 d d^T`` and
its conditional mean of the scale, and the coverage of the fit's Laplace intervals over
repeated seeds of a camera behind the thrower, where depth carries the flight's information.
"""

from __future__ import annotations

import numpy as np
import pytest

from dynamics import REFERENCE_THROW, resolve_coefficients
from inference import (
    CommonScale,
    ErrorCorrelation,
    TrackData,
    TrackLikelihood,
    build_posterior,
    estimate_error_model,
    optimize,
    starting_points,
    true_positions,
)


def _spd(rng: np.random.Generator, m: int) -> np.ndarray:
    a = rng.normal(0.0, 0.01, (m, 3, 3))
    return a @ np.transpose(a, (0, 2, 1)) + 1e-5 * np.eye(3)


@pytest.mark.parametrize("correlated", [False, True])
def test_marginal_whitening_is_the_dense_gaussian(correlated):
    rng = np.random.default_rng(3)
    m, f = 14, 0.04
    t = np.arange(m) / 60.0
    y = rng.normal(0.0, 3.0, (m, 3)) + [5.0, 0.0, 1.0]
    centre = np.array([7.0, 9.0, 3.0])
    S = _spd(rng, m)
    corr = ErrorCorrelation(0.45, 0.03) if correlated else None
    like = TrackLikelihood(t, y, np.sqrt(np.einsum("kii->ki", S)), S, t0=0.0, correlation=corr,
                           scale=CommonScale(f, centre))
    # dense: blockdiag(L_i) (C kron I3) blockdiag(L_i)^T + f^2 d d^T, sample-major order
    B = np.zeros((3 * m, 3 * m))
    for i, L in enumerate(np.linalg.cholesky(S)):
        B[3 * i:3 * i + 3, 3 * i:3 * i + 3] = L
    Ct = corr.matrix(t) if correlated else np.eye(m)
    S0 = B @ np.kron(Ct, np.eye(3)) @ B.T
    d = (y - centre).reshape(-1)
    full = S0 + f**2 * np.outer(d, d)
    model = y[None] - rng.normal(0.0, 0.05, (4, m, 3))
    r = (y[None] - model).reshape(4, -1)
    chi2_dense = np.einsum("ni,ij,nj->n", r, np.linalg.inv(full), r)
    w = like.whitened(model)
    np.testing.assert_allclose(np.sum(w * w, axis=1), chi2_dense, rtol=1e-9)
    # the scale's conditional mean is taken out of the per-sample residuals
    s0r, s0d = np.linalg.solve(S0, r.T).T, np.linalg.solve(S0, d)
    k_hat = f**2 * (s0r @ d) / (1.0 + f**2 * d @ s0d)
    Linv = np.linalg.inv(np.linalg.cholesky(S))
    expect = np.einsum("mij,nmj->nmi", Linv, (r - k_hat[:, None] * d).reshape(4, m, 3))
    np.testing.assert_allclose(like.sample_whitened(model), expect, rtol=1e-9, atol=1e-12)


def test_zero_fraction_and_no_scale_give_the_same_likelihood():
    rng = np.random.default_rng(4)
    m = 10
    t, y, S = np.arange(m) / 30.0, rng.normal(0.0, 1.0, (m, 3)), _spd(rng, m)
    sig = np.sqrt(np.einsum("kii->ki", S))
    model = y[None] + rng.normal(0.0, 0.02, (2, m, 3))
    a = TrackLikelihood(t, y, sig, S, t0=0.0).whitened(model)
    b = TrackLikelihood(t, y, sig, S, t0=0.0, scale=CommonScale(0.0, [0, 0, 0])).whitened(model)
    np.testing.assert_array_equal(a, b)


# A camera 5 m behind the thrower (the flight runs away from it, along its rays): per frame the
# depth is known to 1 % of the range and the image position to 4 mm, and the apparent size, which
# sets the depth, is off by k ~ N(0, 3 %) for the whole clip.
CAMERA = np.array([-5.0, 0.5, 1.5])
FRACTION = 0.03
T = np.arange(0.0, 1.2, 1.0 / 60.0)


def _behind_camera_track(seed: int, *, marginalise: bool) -> TrackData:
    X = true_positions(REFERENCE_THROW, T)
    d = X - CAMERA
    rng_ = np.linalg.norm(d, axis=1)
    e = d / rng_[:, None]
    lateral = 0.004
    S = lateral**2 * np.eye(3)[None] + ((0.01 * rng_) ** 2 - lateral**2)[:, None, None] \
        * np.einsum("ni,nj->nij", e, e)
    rng = np.random.default_rng(seed)
    k = FRACTION * rng.standard_normal()
    y = X + k * d + np.einsum("nij,nj->ni", np.linalg.cholesky(S), rng.standard_normal(X.shape))
    scale = CommonScale(FRACTION, CAMERA)
    cov = S + scale.point_covariance(y)       # what the tracker states: each sample's share
    sig = np.sqrt(np.einsum("kii->ki", cov))
    return TrackData(t=T, positions=y, sigma=sig, cov=cov, raw_t=T, raw_positions=y, raw_sigma=sig,
                     raw_cov=cov, common_scale=scale if marginalise else None)


@pytest.fixture(scope="module")
def behind_camera_fits():
    truth = resolve_coefficients("seed").to_array()
    out = {}
    for marginalise in (True, False):
        z, scales = [], []
        for seed in range(30):
            lp, _, _, centre = build_posterior(_behind_camera_track(seed, marginalise=marginalise),
                                               initial_state=REFERENCE_THROW)
            opt = optimize(lp, starting_points(lp, start=None, centre=centre))
            z.append((opt.x - truth[lp.space.coef_index]) / np.sqrt(np.diag(opt.cov)))
            if seed < 10:   # what the error-model refit would see at the optimum
                pos, _ = lp.predict(opt.x[None])
                u = lp.likelihood.sample_whitened(pos)[0]
                scales.append(estimate_error_model(lp.likelihood.t, u, n_parameters=lp.ndim).scales)
        out[marginalise] = np.array(z), np.array(scales)
    return out


def test_a_clip_common_scale_marginalised_gives_calibrated_intervals(behind_camera_fits):
    z, _ = behind_camera_fits[True]
    assert 0.8 <= np.sqrt(np.mean(z**2)) <= 1.2, np.sqrt(np.mean(z**2))
    assert np.all(z.std(axis=0) <= 1.25), z.std(axis=0)


def test_treating_the_scale_as_independent_per_sample_is_overconfident(behind_camera_fits):
    """The same data with each sample's share of the scale in its covariance, as if independent
    (the fit before this model): the lift coefficients' intervals are ~1.5x too narrow."""
    z, _ = behind_camera_fits[False]
    assert np.all(z.std(axis=0)[:2] >= 1.25), z.std(axis=0)


def test_the_refit_sees_the_other_errors_not_the_scale(behind_camera_fits):
    """With the scale's conditional mean taken out, the residuals at the optimum are the stated
    other errors (scales ~1); left in, one draw of k per clip rescales the depth axis by 0.3-1.8."""
    _, marg = behind_camera_fits[True]
    _, plain = behind_camera_fits[False]
    assert np.all((marg > 0.8) & (marg < 1.25)), marg
    assert np.ptp(plain[:, 0]) > 0.3, plain[:, 0]


def test_common_scale_reads_a_track_summary_and_checks_its_input():
    s = CommonScale.from_summary({"size_systematic": {"fraction": 0.03, "centre_m": [1, 2, 3]}})
    assert s.fraction == 0.03 and np.array_equal(s.centre, [1.0, 2.0, 3.0])
    assert CommonScale.from_summary({"size_systematic": None}) is None
    assert CommonScale.from_summary({}) is None
    with pytest.raises(ValueError, match="fraction"):
        CommonScale(-0.1, [0, 0, 0])
    with pytest.raises(ValueError, match="centre"):
        CommonScale(0.03, [0, 0])
    pts = np.array([[10.0, 0.0, 0.0]])
    with pytest.raises(ValueError, match="do not include"):   # 3 % of 10 m is 0.3 m > sigma
        s.remove_from(pts, np.full((1, 3), 0.1), None)
    sig, cov = s.remove_from(pts, np.array([[0.5, 0.5, 0.5]]), None)
    np.testing.assert_allclose(sig[0] ** 2 + s.point_covariance(pts)[0].diagonal(), 0.25)
    assert cov is None
