"""The attitude terms of the likelihood (``inference.attitude``), against independent truths.

Truths: the dense Gaussian of all attitude residuals (correlated in time, with errors common to
the clip); the Laplace width of a fit given the true attitude noise, which a fit whose stated
attitude errors are half the true ones must reach by re-estimating them from its residuals; and
the simulated flight's own attitude.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from dynamics import REFERENCE_THROW, simulate
from inference import (
    AttitudeData,
    AttitudeTerm,
    ErrorCorrelation,
    TrackData,
    build_posterior,
    optimize,
    refit_errors,
    starting_points,
)
from inference.cli import build_parser, main
from inference.synthetic import true_positions

FREE = ("CM0", "CMa", "CRr", "CRp")


def test_attitude_whitening_is_the_dense_gaussian():
    """Per-sample, temporal and common-direction whitening: its squared norm is the dense
    Gaussian's quadratic form ``r^T (B (C kron I2) B^T + sum_r c_r c_r^T)^-1 r``."""
    rng = np.random.default_rng(11)
    m = 16
    t = np.cumsum(rng.uniform(0.006, 0.01, m))
    a = rng.normal(0.0, 0.01, (m, 2, 2))
    other = a @ np.transpose(a, (0, 2, 1)) + 1e-5 * np.eye(2)
    common = rng.normal(0.0, 0.004, (m, 2, 2))
    cov = other + np.einsum("kir,kjr->kij", common, common)
    corr = ErrorCorrelation(0.6, 0.02)
    y = rng.normal(0.0, 0.2, (m, 2))
    term = AttitudeTerm(AttitudeData(t, y, cov, corr, common))
    B = np.zeros((2 * m, 2 * m))
    for i, L in enumerate(np.linalg.cholesky(other)):
        B[2 * i:2 * i + 2, 2 * i:2 * i + 2] = L
    full = B @ np.kron(corr.matrix(t), np.eye(2)) @ B.T
    for r in range(common.shape[2]):
        d = common[:, :, r].reshape(-1)
        full += np.outer(d, d)
    model = y[None] - rng.normal(0.0, 0.01, (3, m, 2))
    res = (y[None] - model).reshape(3, -1)
    w = term.whitened(model)
    np.testing.assert_allclose(np.sum(w * w, axis=1),
                               np.einsum("ni,ij,nj->n", res, np.linalg.inv(full), res), rtol=1e-9)
    # a common share larger than the stated covariance is counted per sample, as stated
    loose = AttitudeTerm(AttitudeData(t, y, other, corr, common * 10))
    assert not loose._marginals


def _synthetic(sigma_deg: float, stated_deg: float, seed: int) -> TrackData:
    """A known-throw track (1.2 s at 100 Hz, 2 mm white position noise) with its attitude
    (noise ``sigma_deg``, stated as ``stated_deg``)."""
    t = np.arange(120) / 100.0
    rng = np.random.default_rng(seed)
    pos = true_positions(REFERENCE_THROW, t) + rng.normal(0.0, 0.002, (len(t), 3))
    ang = simulate(REFERENCE_THROW, t).states[:, 6:8]
    s, s0 = np.radians(sigma_deg), np.radians(stated_deg)
    att = AttitudeData(t, ang + rng.normal(0.0, s, ang.shape), np.tile(np.eye(2) * s0**2, (len(t), 1, 1)))
    sig = np.full((len(t), 3), 0.002)
    return TrackData(t=t, positions=pos, sigma=sig, raw_t=t, raw_positions=pos, raw_sigma=sig,
                     raw_attitude=att)


def _laplace(data: TrackData, *, attitude: bool, refit: bool) -> tuple[np.ndarray, np.ndarray, object]:
    # the thesis's symmetric box: the default bounds the damping CRp < 0, within 2 sigma here
    lp, _, _, _ = build_posterior(data, initial_state=REFERENCE_THROW, free=FREE, attitude=attitude,
                                  prior_set="thesis")
    opt = optimize(lp, starting_points(lp, start=None, centre=None))
    if refit:
        for _ in range(2):
            lp, _ = refit_errors(lp, opt.x)
            opt = optimize(lp, [opt.x])
    return opt.x, np.sqrt(np.diag(opt.cov)), lp


def test_attitude_constrains_the_moments_with_errors_from_the_data():
    """Attitudes measured to 0.3 deg but stated as 0.15 deg: the refit finds the true noise (its
    whitened scale ~2), and the fit's widths are within 25 % of those of a fit told the true
    noise. The attitude narrows the moment coefficients against positions alone (2-4x), and the
    estimates stay within a few sigma of the truth."""
    truth = np.array([-0.082, 0.43, 0.0017, -0.013])
    x_true, sd_true, _ = _laplace(_synthetic(0.3, 0.3, 4), attitude=True, refit=False)
    x_ref, sd_ref, lp = _laplace(_synthetic(0.3, 0.15, 4), attitude=True, refit=True)
    summary = lp.likelihood.attitude.summary(AttitudeTerm(_synthetic(0.3, 0.15, 4).raw_attitude))
    assert summary["scales"] == pytest.approx([2.0, 2.0], rel=0.15)
    np.testing.assert_allclose(sd_ref, sd_true, rtol=0.25)    # (a chance correlation: ~1.2)
    assert np.all(np.abs(x_ref - x_true) < 0.3 * sd_true)
    assert np.all(np.abs(x_ref - truth) < 4 * sd_ref)
    _, sd_pos, lp_pos = _laplace(_synthetic(0.3, 0.3, 4), attitude=False, refit=False)
    assert lp_pos.likelihood.attitude is None
    assert np.all(sd_pos / sd_true > 1.5), sd_pos / sd_true


@pytest.fixture(scope="module")
def track_folder(tmp_path_factory):
    """A track folder as ``track`` writes it (track.csv, measurements.csv, attitude.csv,
    track.json) from the synthetic track, and a known initial state."""
    from tracking import Track

    tmp = tmp_path_factory.mktemp("att_cli")
    d = _synthetic(0.3, 0.3, 5)
    a = d.raw_attitude
    tr = Track(t=d.t, positions=d.positions, velocities=np.zeros_like(d.positions),
               cov=np.einsum("ki,ij->kij", d.sigma**2, np.eye(3)), raw_t=d.raw_t,
               raw_positions=d.raw_positions, raw_cov=np.einsum("ki,ij->kij", d.raw_sigma**2, np.eye(3)),
               attitude=a.angles, attitude_cov=a.cov, raw_attitude_t=a.t, raw_attitude=a.angles,
               raw_attitude_cov=a.cov)
    tr.to_csv(tmp / "track.csv")
    tr.attitude_to_csv(tmp / "attitude.csv")
    with (tmp / "measurements.csv").open("w") as fh:
        fh.write("t,camera,frame,u,v,X,Y,Z,sigma_X,sigma_Y,sigma_Z,used\n")
        for k in range(len(d.raw_t)):
            fh.write(f"{d.raw_t[k]:.9g},cam0,{k},0,0," + ",".join(f"{v:.9g}" for v in d.raw_positions[k])
                     + "," + ",".join(f"{v:.9g}" for v in d.raw_sigma[k]) + ",1\n")
    (tmp / "init.json").write_text(json.dumps(REFERENCE_THROW.as_dict()))
    return tmp


def test_fit_throw_uses_the_attitude_when_asked(track_folder, capsys):
    out = track_folder / "out"
    code = main([str(track_folder / "track.csv"), "--measurements", str(track_folder / "measurements.csv"),
                 "--initial-state", str(track_folder / "init.json"), "--free", ",".join(FREE),
                 "--steps", "20", "--walkers", "8", "--out", str(out), "--quiet", "--attitude"])
    assert code == 0
    att = json.loads((out / "posterior.json").read_text())["settings"]["attitude"]
    assert att["samples"] == 120 and "attitude fitted: 120 samples" in capsys.readouterr().out
    assert att["median_sigma_deg"]["phi"] == pytest.approx(0.3, rel=0.3)
    assert build_parser().parse_args(["t.csv", "--attitude"]).attitude
    assert not build_parser().parse_args(["t.csv"]).attitude
    # by default (and so in the CLI without --attitude) the positions only
    data = TrackData.from_csv(track_folder / "track.csv", track_folder / "measurements.csv")
    lp, *_ = build_posterior(data, initial_state=REFERENCE_THROW, free=FREE)
    assert lp.likelihood.attitude is None and data.raw_attitude is not None
