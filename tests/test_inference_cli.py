"""``fit-throw`` end to end, ``run_fit`` into a caller's recording, and the command's bad inputs."""

from __future__ import annotations

import json
import subprocess

import numpy as np
import pytest
import rerun as rr
from rrdcheck import assert_rrd_verifies

from dynamics import REFERENCE_THROW, simulate
from dynamics import recording as names
from inference import load_chain, run_fit
from inference.cli import main
from inference.synthetic import synthetic_track


def _write_track(path, d):
    np.savetxt(path, np.column_stack([d.t, d.positions, d.sigma]), delimiter=",",
               header="t,x,y,z,sigma_x,sigma_y,sigma_z", comments="")


@pytest.fixture(scope="module")
def cli_run(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("fit")
    d = synthetic_track(seed=21)
    _write_track(tmp / "track.csv", d)
    # initial state as a dynamics CSV: its first row is used
    simulate(REFERENCE_THROW, np.linspace(0, 0.1, 5)).to_csv(tmp / "init.csv")
    code = main([str(tmp / "track.csv"), "--initial-state", str(tmp / "init.csv"), "--steps", "200",
                 "--walkers", "16", "--seed", "3", "--out", str(tmp / "out"), "--quiet"])
    return tmp, code


def test_cli_writes_all_outputs(cli_run):
    tmp, code = cli_run
    out = tmp / "out"
    assert code == 0
    assert sorted(p.name for p in out.iterdir()) == [
        "chain.npz", "corner.png", "fit.rrd", "posterior.json", "predictive.png"]
    post = json.loads((out / "posterior.json").read_text())
    assert post["names"] == ["CL0", "CLa", "CD0", "CDa"]
    for n in post["names"]:
        p = post["parameters"][n]
        assert p["p2.5"] < p["p16"] < p["median"] < p["p84"] < p["p97.5"] and p["std"] > 0
    corr = np.array(post["correlation"])
    np.testing.assert_allclose(np.diag(corr), 1.0)
    assert post["diagnostics"]["converged"] is False          # 200 steps are < 50 tau
    assert post["settings"]["seed"] == 3 and post["settings"]["mode"] == "known_throw"
    # the default refits the error model; the track's 5 cm iid errors are right, so it keeps them
    assert post["settings"]["errors"] == "refit"
    np.testing.assert_allclose(post["settings"]["error_model"]["scales"], 1.0, atol=0.1)
    assert post["settings"]["error_model"]["fraction"] < 0.2
    chain = load_chain(out / "chain.npz")
    assert chain["chain"].shape == (200, 16, 4)
    for png in ("corner.png", "predictive.png"):
        assert (out / png).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert not list(tmp.glob(".out.*"))                   # the staging folder is gone


def test_fit_rrd_verifies_and_holds_traces(cli_run):
    tmp, _ = cli_run
    rrd = tmp / "out" / "fit.rrd"
    assert_rrd_verifies(rrd)
    printed = subprocess.run(["rerun", "rrd", "print", "-vv", str(rrd)], capture_output=True,
                             text=True, timeout=120).stdout
    for n in ("CL0", "CLa", "CD0", "CDa"):
        assert names.posterior_trace_path(n) in printed
    assert names.posterior_predictive_path("paths") in printed
    assert f"index_name: {names.STEP}" in printed            # traces on the step timeline
    assert "200 rows" in printed                               # one trace point per step


def test_existing_output_needs_overwrite(cli_run, capsys):
    tmp, _ = cli_run
    args = [str(tmp / "track.csv"), "--initial-state", str(tmp / "init.csv"), "--steps", "20",
            "--walkers", "8", "--out", str(tmp / "out"), "--quiet"]
    assert main(args) == 2
    assert capsys.readouterr().err.startswith("error: output folder")
    assert main(args + ["--overwrite"]) == 0
    assert load_chain(tmp / "out" / "chain.npz")["chain"].shape == (20, 8, 4)


@pytest.mark.parametrize("extra, message", [
    (["--free", "CL0,Cfoo"], "unknown parameter 'Cfoo'"),
    (["--prior", "thesis", "--start", "potts_crowther"], "prior excludes the starting point: CDa=2.72"),
    (["--prior", "wide"], "--prior 'wide': use a prior set (default, thesis)"),
    (["--start", "hummel2003", "--prior", "CL0=flat:0.5:1"], "prior excludes the starting point: CL0=0.3331"),
    (["--walkers", "4"], "at least 2 * ndim"),
    (["--errors", "guess"], "invalid choice: 'guess'"),
])
def test_cli_bad_arguments(tmp_path, capsys, extra, message):
    d = synthetic_track(seed=0)
    _write_track(tmp_path / "track.csv", d)
    (tmp_path / "init.json").write_text(json.dumps(REFERENCE_THROW.as_dict()))
    code = main([str(tmp_path / "track.csv"), "--initial-state", str(tmp_path / "init.json"),
                 "--steps", "5", "--out", str(tmp_path / "out"), "--quiet", *extra])
    err = capsys.readouterr().err
    assert code == 2
    assert err.startswith("error: ") and message in err and "Traceback" not in err
    assert len(err.strip().splitlines()) == 1
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("content, message", [
    ("t,x,y,z,sigma_x,sigma_y\n0,0,0,1,0.1,0.1\n", "missing column(s) sigma_z"),
    ("t,x,y,z,sigma_x,sigma_y,sigma_z\n" + "".join(f"{k/100},0,0,1,0.05,nan,0.05\n" for k in range(20)),
     "NaN or non-positive sigma"),
    ("t,x,y,z,sigma_x,sigma_y,sigma_z\n" + "".join(f"{k/100},0,0,1,0.05,0.05,0.05\n" for k in range(5)),
     "needs at least 12"),
])
def test_cli_bad_track(tmp_path, capsys, content, message):
    (tmp_path / "track.csv").write_text(content)
    (tmp_path / "init.json").write_text(json.dumps(REFERENCE_THROW.as_dict()))
    code = main([str(tmp_path / "track.csv"), "--initial-state", str(tmp_path / "init.json"),
                 "--out", str(tmp_path / "out"), "--quiet"])
    err = capsys.readouterr().err
    assert code == 2 and err.startswith("error: ") and message in err
    assert "Traceback" not in err


def test_console_script_help():
    res = subprocess.run(["fit-throw", "--help"], capture_output=True, text=True, timeout=60)
    assert res.returncode == 0 and "--likelihood" in res.stdout


def test_run_fit_into_a_callers_recording(tmp_path):
    """``track --fit`` passes its own open stream: traces go there, no fit.rrd is written."""
    rec = names.open_recording("test_fit", tmp_path / "track.rrd")
    d = synthetic_track(seed=5)
    with pytest.warns(RuntimeWarning, match="not converged"):
        post = run_fit(d, out_dir=tmp_path / "fit", initial_state=REFERENCE_THROW, steps=30,
                       walkers=8, recording=rec, progress=False)
    names.close_recording(rec)
    assert sorted(p.name for p in (tmp_path / "fit").iterdir()) == [
        "chain.npz", "corner.png", "posterior.json", "predictive.png"]
    assert post.samples.shape[1] == 4
    res = subprocess.run(["rerun", "rrd", "print", "-v", str(tmp_path / "track.rrd")],
                         capture_output=True, text=True, timeout=120)
    assert res.returncode == 0 and names.posterior_trace_path("CL0") in res.stdout
    assert isinstance(rec, rr.RecordingStream)
