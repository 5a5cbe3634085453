"""The ``render-throw`` command: bad inputs give one-line errors and leave nothing behind."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from synthetic_video import single_rig
from synthetic_video.cli import main
from tracking import Camera, Rig, load_rig, save_rig


def _rig_file(tmp_path, mutate):
    d = single_rig(resolution=(160, 96)).to_dict()
    mutate(d["cameras"][0])
    p = tmp_path / "rig.json"
    p.write_text(json.dumps(d))
    return str(p)


def _set(key, value):
    return lambda c: c.__setitem__(key, value)


def _not_json(tp):
    (tp / "x.json").write_text("{")
    return str(tp / "x.json")


STANDARD = ["--resolution", "160x96", "--fps", "30", "--duration", "0.2", "--quiet"]
FILE = ["--fps", "30", "--duration", "0.2", "--quiet"]
BAD = {
    "unknown rig": (lambda tp: [*STANDARD, "--rig", "triple"],
                    "unknown rig 'triple'; standard rigs are: single, stereo"),
    "missing K": (lambda tp: [*FILE, "--rig", _rig_file(tp, lambda c: c.pop("K"))], "missing field(s) K"),
    "non-orthonormal R": (lambda tp: [*FILE, "--rig", _rig_file(tp, _set("R", [[1, 0, 0], [0, 2, 0],
                                                                              [0, 0, 1]]))],
                          "R must be a rotation matrix"),
    "wrong K shape": (lambda tp: [*FILE, "--rig", _rig_file(tp, _set("K", [1, 2, 3]))],
                      "K must have shape (3, 3)"),
    "wrong t shape": (lambda tp: [*FILE, "--rig", _rig_file(tp, _set("t", [1, 2, 3, 4]))],
                      "t must have shape"),
    "rig not JSON": (lambda tp: [*FILE, "--rig", _not_json(tp)], "not valid JSON"),
    "rig file missing": (lambda tp: [*FILE, "--rig", str(tp / "nope.json")], "does not exist"),
    "fps zero": (lambda tp: [*STANDARD, "--fps", "0"], "--fps must be > 0"),
    "fps negative": (lambda tp: [*STANDARD, "--fps", "-5"], "--fps must be > 0"),
    "resolution": (lambda tp: [*STANDARD, "--resolution", "1920by1080"], "--resolution must be WxH"),
    "odd resolution": (lambda tp: [*STANDARD, "--resolution", "161x96"], "even"),
    "bad throw": (lambda tp: [*STANDARD, "--throw", "vx=fast"], "throw field vx must be a number"),
    "exposure too long": (lambda tp: [*STANDARD, "--exposure", "0.1"], "exposure must be in [0, 1/fps]"),
    "duration": (lambda tp: [*STANDARD, "--duration", "0"], "duration must be > 0"),
    "coefficients": (lambda tp: [*STANDARD, "--coefficients", "nonsense"], "nonsense"),
    "rolling shutter": (lambda tp: [*STANDARD, "--rolling-shutter", "0.5"], "exceeds camera"),
    "throw underground": (lambda tp: [*STANDARD, "--throw", "z=-1"], "under the ground"),
}


@pytest.mark.parametrize("case", list(BAD))
def test_bad_input_gives_one_line_error_and_no_folder(tmp_path, capsys, case):
    build, message = BAD[case]
    out = tmp_path / "out"
    code = main(["--out", str(out), *build(tmp_path)])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2
    assert len(err) == 1 and err[0].startswith("error: ") and message in err[0], err
    assert not out.exists()
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".out")]


def test_resolution_with_a_rig_file_is_refused(tmp_path, capsys):
    rig = tmp_path / "r.json"
    save_rig(single_rig(resolution=(160, 96)), rig)
    assert main(["--out", str(tmp_path / "o"), "--rig", str(rig), "--resolution", "320x240"]) == 2
    assert "standard rigs only" in capsys.readouterr().err


def test_non_empty_output_is_refused(tmp_path, capsys):
    out = tmp_path / "out"
    out.mkdir()
    (out / "x").write_text("keep")
    assert main(["--out", str(out), *STANDARD]) == 2
    assert "not empty" in capsys.readouterr().err
    assert [p.name for p in out.iterdir()] == ["x"]


def test_console_script_renders_with_progress_bar(tmp_path):
    out = tmp_path / "out"
    argv = ["render-throw", "--out", str(out), "--rig", "single", "--resolution", "160x96", "--fps", "30",
            "--duration", "0.3", "--seed", "3", "--throw", "z=1.2,vx=9,dgamma=40"]
    res = subprocess.run(argv, capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr
    assert "render-throw" in res.stderr and "frame" in res.stderr  # tqdm bar on stderr
    rig = load_rig(out / "rig.json")
    assert rig["cam0"].fps == 30 and rig.video_path("cam0").is_file()
    rows = (out / "truth.csv").read_text().splitlines()
    assert len(rows) == 1 + 9
    assert rows[1].split(",")[3:6] == ["0", "0", "1.2"]  # the given throw's first state


def test_help_exits_zero():
    res = subprocess.run([sys.executable, "-m", "synthetic_video.cli", "--help"], capture_output=True,
                         text=True, timeout=60)
    assert res.returncode == 0 and "--rig" in res.stdout and "--overwrite" in res.stdout


def test_disc_never_in_view_warns_but_writes_truth(tmp_path, capsys):
    away = Camera.look_at("c", position=(0, 0, 2), target=(-10, 0, 2), hfov_deg=40, image_size=(160, 96))
    rig = tmp_path / "away.json"
    save_rig(Rig((away,)), rig)
    out = tmp_path / "o"
    assert main(["--out", str(out), "--rig", str(rig), "--fps", "30", "--duration", "0.2", "--quiet"]) == 0
    err = capsys.readouterr().err
    assert "warning: the disc never enters any camera's view" in err
    assert len((out / "truth.csv").read_text().splitlines()) == 1 + 6
