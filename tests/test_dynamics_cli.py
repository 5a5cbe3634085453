"""The ``simulate-throw`` command, run in-process; its .rrd checked with the rerun CLI."""

import json
import re
import shutil
import subprocess

import numpy as np
import pytest
from rrdcheck import assert_rrd_verifies

import dynamics as dy
from dynamics import recording as names
from dynamics.cli import CSV_NAME, RRD_NAME, main

RERUN = shutil.which("rerun")


def _rrd_chunks(path):
    """(entity path, rows, columns) of every chunk in an .rrd, via ``rerun rrd print``."""
    out = subprocess.run([RERUN, "rrd", "print", str(path)], capture_output=True, text=True,
                         check=True, timeout=120).stdout
    pattern = re.compile(r"with (\d+) rows .* - (\S+) - data columns: \[(.*)\]")
    return [(m.group(2), int(m.group(1)), m.group(3)) for m in pattern.finditer(out)]


def test_simulate_throw_writes_csv_and_verified_rrd(tmp_path, capsys):
    out = tmp_path / "run"
    code = main(["--out", str(out), "--throw", "x=0,z=1.2,vx=11,theta=-0.2,dgamma=-60",
                 "--duration", "2", "--fps", "120", "--coefficients", "hummel2003"])
    assert code == 0
    assert "wrote" in capsys.readouterr().out
    csv = out / CSV_NAME
    assert csv.read_text().splitlines()[0] == "t,x,y,z,vx,vy,vz,phi,theta,gamma,dphi,dtheta,dgamma"
    traj = dy.Trajectory.from_csv(csv)
    expected = dy.simulate(dy.InitialState(z=1.2, vx=11.0, theta=-0.2, dgamma=-60.0),
                           np.arange(241) / 120.0, coefficients="hummel2003")
    assert len(traj) == len(expected)
    np.testing.assert_allclose(traj.t, expected.t, rtol=1e-11)
    np.testing.assert_allclose(traj.states, expected.states, rtol=1e-10, atol=1e-11)
    # Nothing but the two outputs, and no temporary folder left beside them.
    assert sorted(p.name for p in out.iterdir()) == sorted([CSV_NAME, RRD_NAME])
    assert [p.name for p in tmp_path.iterdir()] == ["run"]

    rrd = out / RRD_NAME
    assert_rrd_verifies(rrd)
    chunks = _rrd_chunks(rrd)
    by_path = {}
    for path, rows, cols in chunks:
        by_path.setdefault(path, []).append((rows, cols))
    disc = names.disc_path(names.TRUTH)
    assert disc == names.TRUTH_DISC
    timed = [r for r, c in by_path["/" + disc] if "Transform3D:translation" in c]
    assert timed == [len(traj)]  # one pose per sample on the time timeline
    assert any("Ellipsoids3D" in c for _, c in by_path["/" + disc])
    assert any("LineStrips3D:strips" in c
               for _, c in by_path["/" + names.trajectory_line_path(names.TRUTH)])
    assert "/" + names.disc_marker_path(names.TRUTH) in by_path
    for q in ("z", "speed", "alpha"):
        rows = [r for r, c in by_path["/" + names.quantity_plot_path(q, names.TRUTH)]
                if "Scalars:scalars" in c]
        assert rows == [len(traj)]
    assert any(p.startswith("/view/") for p in by_path)  # a blueprint was sent


def test_initial_state_from_json_and_csv(tmp_path):
    state = dy.InitialState(z=1.5, vx=9.0, vy=0.5, theta=-0.1, dgamma=40.0)
    js = tmp_path / "s.json"
    js.write_text(json.dumps(state.as_dict()))
    assert main(["--out", str(tmp_path / "a"), "--initial-state", str(js),
                 "--duration", "0.5"]) == 0
    a = dy.Trajectory.from_csv(tmp_path / "a" / CSV_NAME)
    np.testing.assert_allclose(a.states[0], state.to_array(), rtol=1e-12)
    # The CSV just written, as an initial state: the first row is used.
    assert main(["--out", str(tmp_path / "b"), "--initial-state", str(tmp_path / "a" / CSV_NAME),
                 "--duration", "0.5"]) == 0
    b = dy.Trajectory.from_csv(tmp_path / "b" / CSV_NAME)
    np.testing.assert_allclose(b.states, a.states, rtol=1e-9, atol=1e-10)


def test_overwrite(tmp_path):
    out = tmp_path / "run"
    assert main(["--out", str(out), "--duration", "0.2"]) == 0
    assert main(["--out", str(out), "--duration", "0.2"]) == 2
    assert main(["--out", str(out), "--duration", "0.5", "--fps", "10", "--overwrite"]) == 0
    assert len(dy.Trajectory.from_csv(out / CSV_NAME)) == 6
    assert [p.name for p in tmp_path.iterdir()] == ["run"]


@pytest.mark.parametrize("args, words", [
    (["--throw", "vq=3"], "vq"),
    (["--throw", "vx=fast"], "vx"),
    (["--throw", "theta=1.6"], "theta"),
    (["--throw", "z=-1"], "z"),
    (["--duration", "0"], "--duration"),
    (["--fps", "nan"], "--fps"),
    (["--coefficients", "nope"], "coefficients"),
    (["--initial-state", "missing.json"], "does not exist"),
    (["--throw", "vx=1", "--initial-state", "x.json"], "not allowed"),
])
def test_bad_input_is_one_line_error_exit_2(tmp_path, capsys, args, words):
    code = main(["--out", str(tmp_path / "run"), *args])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2
    assert len(err) == 1 and err[0].startswith("error: ") and words in err[0]
    assert "Traceback" not in err[0]
    assert not (tmp_path / "run").exists() and list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("content, words", [
    ('{"x": 0}', "missing"),
    ('[1, 2]', "object"),
    ('{"x": 0, "y": 0, "z": 1, "vx": 1, "vy": 0, "vz": 0, "phi": 0, "theta": 0, "gamma": 0,'
     ' "dphi": 0, "dtheta": 0, "dgamma": "fast"}', "dgamma"),
    ('{not json', "JSON"),
])
def test_bad_initial_state_file(tmp_path, capsys, content, words):
    path = tmp_path / "s.json"
    path.write_text(content)
    assert main(["--out", str(tmp_path / "run"), "--initial-state", str(path)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("error: ") and words in err and "\n" not in err


def test_module_entry_point_help():
    proc = subprocess.run(["python", "-m", "dynamics", "--help"], capture_output=True, text=True,
                          timeout=120)
    assert proc.returncode == 0 and "--throw" in proc.stdout and "--initial-state" in proc.stdout
