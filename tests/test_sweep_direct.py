"""Direct mode, the thesis setup: reference throw, 5 cm noise, known throw, free CL0 CLa CD0 CDa.

Independent truths: white noise on N ~ fps * 2.16 s in-flight frames gives posterior sigma
proportional to fps^(-1/2); a single ``inference.fit`` on the thesis's own data (300 Hz
thinned to 100 Hz, other noise) gives the same sigma at 100 fps; both agree with the
Cramer-Rao bound from the model's Jacobian at the truth.
"""

import csv

import matplotlib.image as mpimg
import numpy as np
import pytest
import rerun.chunk as rrc
from rrdcheck import assert_rrd_verifies

import inference
from dynamics import LITERATURE, REFERENCE_THROW, simulate
from synthetic_video.sweep import SweepConfig, load_summary, read_rows, run_sweep
from synthetic_video.sweep.plots import FIG6, FIG7, HEATMAP

FPS = (300.0, 100.0, 30.0)
FREE = ("CL0", "CLa", "CD0", "CDa")
WALKERS, STEPS = 32, 500


@pytest.fixture(scope="module")
def thesis_sweep(tmp_path_factory):
    out = tmp_path_factory.mktemp("sweep") / "thesis"
    cfg = SweepConfig(fps=FPS, sigma_cm=(5.0,), free=FREE, walkers=WALKERS, steps=STEPS, seed=11)
    result = run_sweep(cfg, out, workers=2, progress=False)
    return result, {float(r["fps"]): r for r in read_rows(out / "runs.csv")}


def fisher_sigma(fps: float, sigma: float = 0.05) -> np.ndarray:
    """Cramer-Rao sigma of the free four: (J^T J / sigma^2)^-1/2, J by central differences."""
    c0 = LITERATURE["seed"]
    t = np.arange(int(3.0 * fps) + 1) / fps
    n = len(simulate(REFERENCE_THROW, t, coefficients=c0))
    cols = []
    for p in FREE:
        h = 1e-4 * max(1.0, abs(getattr(c0, p)))
        up = simulate(REFERENCE_THROW, t[:n], coefficients=c0.replace(**{p: getattr(c0, p) + h}))
        dn = simulate(REFERENCE_THROW, t[:n], coefficients=c0.replace(**{p: getattr(c0, p) - h}))
        cols.append(((up.positions - dn.positions) / (2 * h)).ravel())
    J = np.array(cols).T
    return np.sqrt(np.diag(np.linalg.inv(J.T @ J / sigma**2)))


def test_sigma_of_CL0_falls_as_fps_to_minus_one_half(thesis_sweep):
    result, rows = thesis_sweep
    assert all(r["status"] == "ok" for r in rows.values())
    fps = np.array(FPS)
    sig = np.array([float(rows[f]["CL0_std"]) for f in FPS])
    slope = np.polyfit(np.log(fps), np.log(sig), 1)[0]
    print(f"sigma(CL0) vs fps: {dict(zip(FPS, sig.round(5), strict=True))}; exponent {slope:.3f}")
    assert abs(slope + 0.5) < 0.1
    # the summary reports the same exponent over 30-300 fps
    assert result.summary["sigma_fps_exponent"]["sigma=5cm"]["CL0"] == pytest.approx(slope, rel=1e-9)
    for f in FPS:  # every posterior covers the truth within 3 sigma (no bias at any frame rate)
        for p in FREE:
            r = rows[f]
            assert abs(float(r[f"{p}_mean"]) - float(r[f"{p}_true"])) < 3 * float(r[f"{p}_std"])


def test_sweep_at_100fps_matches_a_single_inference_fit_and_cramer_rao(thesis_sweep):
    _, rows = thesis_sweep
    # the thesis's way: 300 Hz over 3 s, every 3rd sample -> 100 Hz, 5 cm noise (another seed)
    t300 = np.arange(901) / 300.0
    traj = simulate(REFERENCE_THROW, t300)
    rng = np.random.default_rng(2024)
    noisy = traj.positions + rng.normal(0.0, 0.05, traj.positions.shape)
    data = inference.TrackData(t=traj.t[::3], positions=noisy[::3],
                               sigma=np.full((len(traj.t[::3]), 3), 0.05))
    post = inference.fit(data, free=FREE, coefficients="seed", initial_state=REFERENCE_THROW,
                         walkers=WALKERS, steps=STEPS, seed=5, progress=False)
    single = dict(zip(post.names, post.std, strict=True))
    crb = dict(zip(FREE, fisher_sigma(100.0), strict=True))
    for p in FREE:
        swept = float(rows[100.0][f"{p}_std"])
        print(f"{p}: sweep sigma {swept:.5f}, single fit {single[p]:.5f}, Cramer-Rao {crb[p]:.5f}")
        assert swept == pytest.approx(single[p], rel=0.15)
        assert swept == pytest.approx(crb[p], rel=0.2)


def _series(path, entity):
    """(frame interval s, value) pairs of one scalar series in an .rrd file."""
    out = []
    for ch in rrc.RrdReader(path).stream():
        if ch.entity_path == entity and not ch.is_static:
            rb = ch.to_record_batch()
            ti = rb.column("frame_interval").cast("int64").to_pylist()
            vals = rb.column("Scalars:scalars").to_pylist()
            out += [(t * 1e-9, v[0]) for t, v in zip(ti, vals, strict=True)]
    return sorted(out)


def test_outputs_summary_pngs_and_rrd(thesis_sweep):
    result, rows = thesis_sweep
    out = result.out
    summary = load_summary(out)
    assert summary["required_fps"]["sigma=5cm"].keys() == set(FREE)
    pts = {q["fps"]: q for q in summary["points"]}
    for f in FPS:
        e = pts[f]["parameters"]["CL0"]
        assert e["sigma"] == pytest.approx(float(rows[f]["CL0_std"]))
        assert e["rel_sigma"] == pytest.approx(e["sigma"] / 0.33)
    for name in (FIG6, FIG7, HEATMAP):
        img = mpimg.imread(out / name)
        assert img.ndim == 3 and img.shape[0] > 200 and img.std() > 0.01
    rrd = out / "sweep.rrd"
    assert_rrd_verifies(rrd)
    got = _series(rrd, "/plots/sweep/sigma_5cm/CL0/mean")  # ascending frame interval = 1 / fps
    assert [1 / t for t, _ in got] == pytest.approx(sorted(FPS, reverse=True), rel=1e-6)
    assert [v for _, v in got] == pytest.approx([pts[f]["parameters"]["CL0"]["mean"]
                                                 for f in sorted(FPS, reverse=True)])
    with open(out / "runs.csv", newline="") as fh:
        assert len(list(csv.DictReader(fh))) == len(FPS)


def test_direct_mode_with_attitude_constrains_the_moments():
    """``attitude``: the moment coefficients, which positions at 2 cm constrain weakly, are
    fitted to the attitude (0.3 deg) as well, and their posterior is narrower; the truth is
    inside it."""
    from synthetic_video.sweep import expand
    from synthetic_video.sweep.runner import execute_run

    free = ("CM0", "CRr")
    rows = {}
    for att in (False, True):
        cfg = SweepConfig(fps=(30.0,), sigma_cm=(2.0,), free=free, walkers=8, steps=100, seed=5,
                          duration=1.5, attitude=att)
        assert SweepConfig(**{**cfg.__dict__}).to_json()["attitude"] is att
        rows[att] = execute_run(expand(cfg)[0])
        assert rows[att]["status"] == "ok", rows[att]["message"]
    for p in free:
        ratio = float(rows[False][f"{p}_std"]) / float(rows[True][f"{p}_std"])
        print(f"{p}: sigma without / with attitude {ratio:.1f}")
        assert ratio > 1.4
        z = (float(rows[True][f"{p}_mean"]) - float(rows[True][f"{p}_true"])) / float(rows[True][f"{p}_std"])
        assert abs(z) < 3.0
