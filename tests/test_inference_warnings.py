"""A fit's warnings: a truth outside the prior, a track with wrong errors, the track's own
warnings, and how they reach ``posterior.json``, the console, ``fit.rrd`` and the corner plot.

Truths: synthetic tracks whose coefficients, noise and stated errors are known; the controls
(truth inside the prior, errors as stated) must give no such warning.
"""

from __future__ import annotations

import json

import matplotlib.pyplot as plt
import numpy as np
import pytest
import rerun.chunk as rrc
from rrdcheck import assert_rrd_verifies

from dynamics import REFERENCE_THROW
from dynamics import recording as names
from inference import (
    FitWarning,
    TrackData,
    assess_errors,
    build_posterior,
    fit,
    least_squares_fit,
    track_warnings,
)
from inference.cli import main
from inference.plots import corner_figure
from inference.synthetic import synthetic_track, true_positions

QUICK = dict(initial_state=REFERENCE_THROW, walkers=8, steps=300, threads=1, progress=False)
TRACK_WARNING = {"code": "rig_disagreement", "message": "cameras disagree by 3.1 px: check the rig",
                 "rms_px": 3.1}


def _codes(entries) -> list[str]:
    return [w["code"] for w in entries]


@pytest.mark.filterwarnings("ignore:emcee chain not converged")
def test_truth_outside_a_user_prior_warns_and_the_corner_plot_marks_the_bound():
    data = synthetic_track(seed=31)                       # seed set: CDa = 0.69
    with pytest.warns(FitWarning, match="CDa: the prior's upper bound 0.6 cuts the posterior"):
        cut = fit(data, priors={"CDa": "flat:0:0.6"}, seed=1, **QUICK)
    edge = [w for w in cut.warnings if w["code"] == "prior_edge"]
    assert len(edge) == 1 and edge[0]["parameter"] == "CDa" and edge[0]["side"] == "upper"
    assert edge[0]["optimum_on_bound"] and edge[0]["bound"] == 0.6 and edge[0]["source"] == "fit"
    fig, drawn = corner_figure(cut)
    assert ("CDa", 0.6) in drawn and all(n == "CDa" for n, _ in drawn)
    # the dashed line sits at the bound in the CDa histogram (diagonal panel 3)
    lines = [ln for ln in fig.axes[3 * 4 + 3].get_lines() if ln.get_linestyle() == "--"]
    assert any(np.allclose(ln.get_xdata(), 0.6) for ln in lines)
    # control: the same data with the default prior give no prior or misfit warning
    free = fit(data, seed=1, **QUICK)
    assert _codes(free.warnings) == ["not_converged"]
    fig_free, drawn_free = corner_figure(free)
    assert drawn_free == []
    plt.close(fig)
    plt.close(fig_free)


def _track(stated: float, true: float, seed: int = 5) -> TrackData:
    """The reference throw at 100 Hz for 3 s with ``true`` m iid noise, stating ``stated`` m."""
    t = np.arange(0, 3.0, 0.01)
    obs = true_positions(REFERENCE_THROW, t) + np.random.default_rng(seed).normal(0, true, (t.size, 3))
    sig = np.full(obs.shape, stated)
    return TrackData(t=t, positions=obs, sigma=sig, raw_t=t, raw_positions=obs, raw_sigma=sig)


def _assess(data: TrackData, errors: str) -> tuple[dict, list[dict]]:
    logpost, *_ = build_posterior(data, initial_state=REFERENCE_THROW)
    lsq = least_squares_fit(logpost, errors=errors)
    return assess_errors(lsq.stated, lsq.stated_optimum, lsq.logpost, lsq.optimum, errors=errors)


@pytest.mark.filterwarnings("ignore:emcee chain not converged")
def test_wrong_error_scale_warns():
    # the track says 2 cm, the errors are 5 cm: the refit must inflate them 2.5x
    with pytest.warns(FitWarning, match="does not fit the track within its stated errors"):
        post = fit(_track(0.02, 0.05), seed=2, **QUICK)
    misfit = [w for w in post.warnings if w["code"] == "misfit"]
    assert len(misfit) == 1 and misfit[0]["max_scale"] == pytest.approx(2.5, rel=0.1)
    assert misfit[0]["chi2_per_dof"] == pytest.approx(6.25, rel=0.15)
    # as stated (--errors track) the residual tests reject them
    record, found = _assess(_track(0.02, 0.05), "track")
    assert _codes(found) == ["residuals_inconsistent"]
    assert record["stated"]["p_chi2"] < 1e-10 and record["widening"]["CL0"] == 1.0
    # stated 10 cm for 5 cm: the refit narrows them and says the track overstates its sigma
    record, found = _assess(_track(0.10, 0.05), "refit")
    assert _codes(found) == ["errors_overstated"]
    assert found[0]["min_scale"] == pytest.approx(0.5, rel=0.1)
    # control: errors as stated, both modes: no warning, white residuals, chi2 / dof ~ 1
    for errors in ("refit", "track"):
        record, found = _assess(_track(0.05, 0.05), errors)
        assert found == []
        assert abs(record["stated"]["chi2_per_dof"] - 1.0) < 0.15
        assert record["stated"]["p_white"] > 1e-3
        assert all(0.85 < r < 1.15 for r in record["widening"].values())


def test_track_warnings_travel_into_the_fit_data():
    class Duck:         # a tracking Track's duck type, with the summary i16's track writes
        t = np.arange(0, 1.0, 0.01)
        positions = true_positions(REFERENCE_THROW, t)
        sigma = np.full(positions.shape, 0.01)
        summary = {"warnings": [TRACK_WARNING]}

    data = TrackData.from_track(Duck())
    assert data.warnings == (TRACK_WARNING,)
    assert track_warnings(data) == [{**TRACK_WARNING, "source": "track"}]
    Duck.summary = {}                                     # a track.json without warnings
    assert TrackData.from_track(Duck()).warnings == ()
    with pytest.raises(ValueError, match="track warnings must be objects with a 'code' and a"):
        TrackData(t=Duck.t, positions=Duck.positions, sigma=Duck.sigma, warnings=["rig off"])


def _write_track(folder, data: TrackData) -> None:
    np.savetxt(folder / "track.csv", np.column_stack([data.t, data.positions, data.sigma]),
               delimiter=",", header="t,x,y,z,sigma_x,sigma_y,sigma_z", comments="")
    (folder / "track.json").write_text(json.dumps({"warnings": [TRACK_WARNING]}))


def test_fit_throw_prints_writes_and_records_every_warning_once(tmp_path, capsys):
    """The issue's run: Potts & Crowther data fitted inside the thesis's box (``--prior
    thesis``), from a track whose track.json carries a warning."""
    _write_track(tmp_path, synthetic_track(coefficients="potts_crowther", seed=3))
    (tmp_path / "init.json").write_text(json.dumps(REFERENCE_THROW.as_dict()))
    out = tmp_path / "fit"
    code = main([str(tmp_path / "track.csv"), "--initial-state", str(tmp_path / "init.json"),
                 "--coefficients", "potts_crowther", "--prior", "thesis", "--steps", "300",
                 "--walkers", "8", "--seed", "1", "--threads", "1", "--out", str(out), "--quiet"])
    assert code == 0
    post = json.loads((out / "posterior.json").read_text())
    listed = post["warnings"]
    assert _codes(listed)[0] == "rig_disagreement" and listed[0]["source"] == "track"
    assert listed[0]["rms_px"] == 3.1
    assert {"smoothed_likelihood", "misfit", "prior_edge", "not_converged"} <= set(_codes(listed))
    edge = [w for w in listed if w["code"] == "prior_edge"]
    assert [(w["parameter"], w["bound"]) for w in edge] == [("CDa", 1.0)]
    assert post["settings"]["prior_set"] == "thesis"
    assert post["diagnostics"]["residual_tests"]["stated"]["chi2_per_dof"] > 3.0
    # the console: one "warning:" line per entry, none twice, nothing else warned
    err = [ln for ln in capsys.readouterr().err.splitlines() if ln.strip()]
    assert err == [f"warning: {w['message']}" for w in listed]
    # fit.rrd: valid, with the same warnings as a text document
    rrd = out / "fit.rrd"
    assert_rrd_verifies(rrd)
    texts = [t for ch in rrc.RrdReader(rrd).stream()
             if ch.entity_path == "/" + names.POSTERIOR_WARNINGS
             for t in ch.to_record_batch().column("TextDocument:text").to_pylist()]
    assert len(texts) == 1
    for w in listed:
        assert f"**{w['code']}** ({w['source']}): {w['message']}" in texts[0][0]


def test_not_converged_warning_is_one_line_for_a_footage_fit_s_thirteen_parameters():
    """numpy wraps a 13-value array over two lines by default; a warning must stay one line
    (``dynamics.userwarnings.warning`` refuses others, which once failed a 19-minute
    ``track --fit`` at its end)."""
    from dynamics.userwarnings import warning
    from inference.sampler import not_converged_message

    tau = np.linspace(3609.6, 5172.3, 13)
    msg = not_converged_message(50_000, tau)
    assert "\n" not in msg and msg.count(".") >= 13
    assert warning("not_converged", msg)["message"] == msg
