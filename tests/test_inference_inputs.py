"""Inference inputs: track files, priors, the likelihood's value, -inf for failing walkers."""

from __future__ import annotations

import json
from types import SimpleNamespace

import numpy as np
import pytest

from dynamics import LITERATURE, REFERENCE_THROW, simulate
from inference import (
    FOOTAGE_NUISANCE,
    Prior,
    TrackData,
    build_posterior,
    fit,
    load_priors,
    parse_free,
    parse_prior,
    quadratic_fit,
)
from inference.synthetic import synthetic_track, true_positions

TRUTH4 = np.array([0.33, 1.9, 0.18, 0.69])


def _write_track(path, t, pos, sig, header="t,x,y,z,sigma_x,sigma_y,sigma_z"):
    np.savetxt(path, np.column_stack([t, pos, sig]), delimiter=",", header=header, comments="")


# ------------------------------------------------------------------ data
def test_csv_round_trip_and_measurements_dedupe(tmp_path):
    d = synthetic_track(seed=1)
    _write_track(tmp_path / "track.csv", d.t, d.positions, d.sigma)
    # measurements.csv: two camera rows per triangulated time, one untriangulated row.
    rows = ["t,camera,frame,u,v,major,minor,angle,X,Y,Z,sigma_X,sigma_Y,sigma_Z"]
    for k in range(10):
        X, Y, Z = d.positions[k] + 0.01
        for cam in ("cam0", "cam1"):
            rows.append(f"{d.t[k]},{cam},{k},1,2,3,2,0,{X},{Y},{Z},0.02,0.03,0.04")
    rows.append(f"{d.t[10]},cam0,10,1,2,3,2,0,,,,,,")
    (tmp_path / "m.csv").write_text("\n".join(rows) + "\n")
    got = TrackData.from_csv(tmp_path / "track.csv", tmp_path / "m.csv")
    np.testing.assert_allclose(got.positions, d.positions, rtol=0, atol=1e-12)
    np.testing.assert_allclose(got.sigma, d.sigma)
    assert got.has_raw and got.raw_t.shape == (10,)
    np.testing.assert_allclose(got.raw_positions, d.positions[:10] + 0.01, atol=1e-12)
    np.testing.assert_allclose(got.raw_sigma[0], [0.02, 0.03, 0.04])


def test_from_track_duck_typed():
    d = synthetic_track(seed=2)
    cov = np.einsum("ni,ij->nij", d.sigma**2, np.eye(3))
    raw_t = d.t[::-1].copy()            # unsorted, as a tracker might emit; sorted on import
    tr = SimpleNamespace(t=d.t, positions=d.positions, sigma=d.sigma, cov=cov,
                         raw_t=raw_t, raw_positions=d.positions[::-1], raw_sigma=d.sigma,
                         raw_cov=cov[::-1])
    got = TrackData.from_track(tr)
    assert got.cov.shape == (len(d), 3, 3)
    np.testing.assert_allclose(got.raw_t, d.t)
    np.testing.assert_allclose(got.raw_positions, d.positions)


@pytest.mark.parametrize("header, fix, message", [
    ("t,x,y,sigma_x,sigma_y,sigma_z", None, "missing column"),
    (None, lambda s: s.__setitem__((3, 1), np.nan), "NaN or non-positive sigma in row"),
    (None, lambda s: s.__setitem__((5, 2), 0.0), "NaN or non-positive sigma in row"),
    (None, lambda s: s.__setitem__((5, 0), -0.1), "NaN or non-positive sigma in row"),
])
def test_bad_track_csv(tmp_path, header, fix, message):
    t = np.arange(20) * 0.01
    pos = np.ones((20, 3))
    sig = np.full((20, 3), 0.05)
    if fix is not None:
        fix(sig)
    if header is None:
        _write_track(tmp_path / "t.csv", t, pos, sig)
    else:
        np.savetxt(tmp_path / "t.csv", np.column_stack([t, pos[:, :2], sig]), delimiter=",",
                   header=header, comments="")
    with pytest.raises(ValueError, match=message):
        TrackData.from_csv(tmp_path / "t.csv")


def test_too_few_samples():
    d = synthetic_track(seed=0, duration=0.11, rate=100, thin=1)      # 11 samples < 3 x 4
    with pytest.raises(ValueError, match="needs at least 12"):
        build_posterior(d, initial_state=REFERENCE_THROW)


def test_unknown_parameter_names():
    with pytest.raises(ValueError, match="unknown parameter 'CX0'"):
        parse_free("CL0,CX0")
    with pytest.raises(ValueError, match="not fittable"):
        parse_free("alpha0")
    assert parse_free("PL0,PDa") == ("CL0", "CDa")            # the seed's spellings
    with pytest.raises(ValueError, match="unknown parameter 'bogus'"):
        load_priors({"bogus": [0, 1]})


# ------------------------------------------------------------------ priors
def test_prior_forms_and_values(tmp_path):
    (tmp_path / "p.json").write_text(json.dumps({
        "PL0": {"kind": "gaussian", "mean": 0.3, "sigma": 0.1},
        "CLa": [0.0, 5.0], "CDa": "flat:-2:2"}))
    pri = load_priors(tmp_path / "p.json")
    assert pri["CL0"] == Prior.gaussian(0.3, 0.1)
    assert pri["CLa"] == Prior.flat(0.0, 5.0) and pri["CDa"] == Prior.flat(-2, 2)
    assert parse_prior("gaussian:1:2") == Prior.gaussian(1, 2)
    with pytest.raises(ValueError, match="bad prior for CL0"):
        parse_prior({"kind": "gaussian", "mean": 0.0}, name="CL0")
    lp, *_ = build_posterior(synthetic_track(seed=0), initial_state=REFERENCE_THROW, priors=pri)
    x = np.array([[0.5, 2.0, 0.2, 0.7], [0.3, 2.0, 0.2, 0.7], [0.3, 6.0, 0.2, 0.7]])
    lpr = lp.priors.log_prob(x)
    assert lpr[0] == pytest.approx(-0.5 * 2.0**2) and lpr[1] == pytest.approx(0.0)
    assert lpr[2] == -np.inf                                    # CLa outside [0, 5]


def test_prior_excluding_the_start():
    d = synthetic_track(seed=0)
    with pytest.raises(ValueError, match="prior excludes the starting point: CDa=2.72"):
        fit(d, initial_state=REFERENCE_THROW, start="potts_crowther", prior_set="thesis",
            steps=10, progress=False)
    with pytest.raises(ValueError, match="not a free parameter"):
        fit(d, initial_state=REFERENCE_THROW, priors={"CM0": [-1, 1]}, steps=10, progress=False)


# ------------------------------------------------------------------ likelihood
def test_log_likelihood_value_and_landing_point():
    """ln L at the truth equals -chi^2/2 computed by hand from the scipy reference flight,
    with the samples after landing compared with the landing point."""
    d = synthetic_track(seed=4)
    lp, *_ = build_posterior(d, initial_state=REFERENCE_THROW)
    ref = simulate(REFERENCE_THROW, d.t, coefficients="seed", method="reference")
    model = np.empty_like(d.positions)
    n = len(ref)
    assert ref.landed and n < len(d)                         # the experiment has landed samples
    model[:n] = ref.positions
    model[n:] = ref.landing_state[:3]
    chi2 = np.sum(((d.positions - model) / d.sigma) ** 2)
    assert lp(TRUTH4[None, :])[0] == pytest.approx(-0.5 * chi2, rel=1e-8)
    pos, ok = lp.predict(TRUTH4[None, :])
    assert ok[0]
    np.testing.assert_allclose(pos[0, n:], np.broadcast_to(ref.landing_state[:3], (len(d) - n, 3)),
                               atol=1e-6)


def test_forward_model_tolerance_is_far_below_any_tracking_noise():
    """The likelihood's integrator tolerances (MODEL_RTOL/ATOL) keep the model within 1e-6 m
    of the scipy DOP853 reference at rtol = atol = 1e-12, in flight and at landing."""
    d = synthetic_track(seed=4)
    lp, *_ = build_posterior(d, initial_state=REFERENCE_THROW)
    ref = simulate(REFERENCE_THROW, d.t, coefficients="seed", method="reference")
    pos, ok = lp.predict(TRUTH4[None, :])
    n = len(ref)
    assert ok[0]
    assert np.max(np.abs(pos[0, :n] - ref.positions)) < 1e-6
    assert np.max(np.abs(pos[0, n:] - ref.landing_state[:3])) < 1e-6


def test_full_covariance_whitening_matches_diagonal():
    d = synthetic_track(seed=5)
    cov = np.einsum("ni,ij->nij", d.sigma**2, np.eye(3))
    d2 = TrackData(t=d.t, positions=d.positions, sigma=d.sigma, cov=cov)
    a, *_ = build_posterior(d, initial_state=REFERENCE_THROW, likelihood="smoothed")
    b, *_ = build_posterior(d2, initial_state=REFERENCE_THROW, likelihood="smoothed")
    x = TRUTH4[None, :] + np.array([[0.01, -0.02, 0.003, 0.01]])
    assert a(x)[0] == pytest.approx(b(x)[0], rel=1e-10)


def test_failing_walkers_get_minus_inf():
    """A model that crashes for some walkers returns -inf there (never nan), finite elsewhere."""
    d = synthetic_track(seed=0)
    lp, *_ = build_posterior(d, initial_state=REFERENCE_THROW)
    x = np.array([TRUTH4,
                  np.r_[TRUTH4[:3], np.nan],           # nan parameter
                  np.r_[5.0, TRUTH4[1:]]])             # outside the flat prior
    out = lp(x)
    assert np.isfinite(out[0])
    assert np.all(out[1:] == -np.inf) and not np.any(np.isnan(out))
    # footage mode: no spin (the disc tumbles into the Euler singularity mid-flight), an
    # initial state under the ground, one at the singularity
    lpf, *_ = build_posterior(d)
    s = lpf.space.nuisance_from_state(REFERENCE_THROW.to_array())
    x = np.tile(np.r_[TRUTH4, s], (4, 1))
    col = {n: i for i, n in enumerate(lpf.names)}
    x[1, col["dgamma0"]] = 0.0                         # no spin: integration fails
    x[2, col["z0"]] = -0.5                             # z0 under the ground
    x[3, col["theta0"]] = 1.56                         # theta0 beyond 89 degrees
    out = lpf(x)
    assert np.isfinite(out[0]) and np.all(out[1:] == -np.inf)
    assert lpf.predict(x[1:2])[1][0] == False  # noqa: E712  (the model itself reports failure)


def test_footage_prior_centre_from_quadratic_fit():
    """On a noise-free track the early quadratic fit recovers the true position and velocity."""
    t = np.arange(0, 0.3, 0.01)
    pos = true_positions(REFERENCE_THROW, t)
    p0, v0, e0, ev = quadratic_fit(t, pos, np.full(pos.shape, 0.01), t0=0.0)
    np.testing.assert_allclose(p0, REFERENCE_THROW.to_array()[:3], atol=5e-3)
    # the quadratic's bias from the unmodelled jerk is far inside the 1 m/s prior floor
    np.testing.assert_allclose(v0, REFERENCE_THROW.to_array()[3:6], atol=0.25)
    lp, _, _, centre = build_posterior(synthetic_track(seed=0))
    assert lp.names[4:] == FOOTAGE_NUISANCE and centre.shape == (12,)
    assert abs(centre[3] - 10.0) < 5 * lp.priors.sigma[4 + 3]


def test_fixed_coefficients_are_the_named_set():
    lp, *_ = build_posterior(synthetic_track(seed=0), initial_state=REFERENCE_THROW,
                             coefficients="hummel2003", free="CL0")
    _, coefs = lp.space.unpack(np.array([[0.4]]))
    expected = LITERATURE["hummel2003"].replace(CL0=0.4).to_array()
    np.testing.assert_array_equal(coefs[0], expected)
