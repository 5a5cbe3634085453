"""``track --detections``: 3D recovery and smoothing of external 2D detections, with outliers.

Truth is independent of the tracker: the reference throw from :func:`dynamics.simulate`,
projected through the rig's cameras, plus white pixel noise; then outliers and a jump to
another object are injected.
"""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest

from dynamics import REFERENCE_THROW, simulate
from synthetic_video import stereo_rig
from tracking import Track
from tracking.cli import main
from tracking.rig import save_rig

FPS = 120.0
N = 72
SIGMA = 0.3  # px


@pytest.fixture(scope="module")
def scene(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("dets")
    rig = stereo_rig(resolution=(1280, 720))
    save_rig(rig, tmp / "rig.json")
    t = np.arange(N) / FPS
    traj = simulate(REFERENCE_THROW, t)
    rng = np.random.default_rng(3)
    rows, injected = [], set()
    for cam in rig:
        uv = cam.project(traj.positions) + rng.normal(0, SIGMA, (N, 2))
        for k in range(N):
            rows.append([k, t[k], cam.name, uv[k, 0], uv[k, 1]])
    # isolated outliers: 20-60 px off
    for i in rng.choice(len(rows), 6, replace=False):
        ang = rng.uniform(0, 2 * np.pi)
        rows[i][3] += rng.uniform(20, 60) * np.cos(ang)
        rows[i][4] += rng.uniform(20, 60) * np.sin(ang)
        injected.add((rows[i][2], rows[i][0]))
    # cam1 jumps to another object for the last 12 frames (35 px away, drifting)
    for r in rows:
        if r[2] == "cam1" and r[0] >= N - 12:
            r[3] += 35.0 + 2.0 * (r[0] - (N - 12))
            r[4] -= 10.0
            injected.add((r[2], r[0]))
    return tmp, rig, traj, rows, injected


def _write(path, header, rows):
    with path.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(header)
        w.writerows(rows)


def _check(out, traj, injected):
    summary = json.loads((out / "track.json").read_text())
    dropped = {(d["camera"], int(round(d["t"] * FPS))) for d in summary["dropped"]}
    assert injected <= dropped, injected - dropped  # every injected outlier reported
    assert len(dropped - injected) <= 3  # and hardly any good measurement
    assert summary["dropped_outliers"] == len(summary["dropped"])
    tr = Track.from_csv(out / "track.csv")
    truth = traj.positions[np.round(tr.t * FPS).astype(int)]
    e = truth - tr.positions
    assert np.sqrt(np.mean(np.sum(e**2, axis=1))) < 0.01
    assert 0.7 <= np.std(e / tr.sigma) <= 1.4
    return summary


def test_detections_with_outliers_and_a_jump(scene, capsys):
    tmp, _, traj, rows, injected = scene
    path = tmp / "dets_t.csv"
    _write(path, ["t", "camera", "u", "v"], [r[1:] for r in rows])
    out = tmp / "out_t"
    rc = main(["--detections", str(path), "--rig", str(tmp / "rig.json"), "--out", str(out),
               "--no-rrd"])
    assert rc == 0, capsys.readouterr().err
    summary = _check(out, traj, injected)
    # one camera jumping to another object ends nothing: the other carries the track on
    assert "track_ended_early" not in [w["code"] for w in summary["warnings"]]
    # the white pixel noise is recovered by the likelihood (within 30 %)
    total = np.hypot(summary["noise"]["sigma_px"], summary["noise"]["sigma_bias_px"])
    assert 0.7 * SIGMA < total < 1.3 * SIGMA


def test_a_track_that_ends_long_before_its_detections_is_warned(scene, tmp_path):
    """Both cameras' detections jump to another object for the last 40 % of the frames: the
    smoother ends the track where they leave the flight, and ``track`` says so
    (``track_ended_early``) rather than handing over the first 60 % as the whole flight."""
    tmp, _, _, rows, _ = scene
    cut = int(0.6 * N)
    moved = [[r[1], r[2], r[3] + (40.0 + 3.0 * (r[0] - cut) if r[0] >= cut else 0.0),
              r[4] - (15.0 if r[0] >= cut else 0.0)] for r in rows]
    path = tmp_path / "dets.csv"
    _write(path, ["t", "camera", "u", "v"], moved)
    out = tmp_path / "out"
    assert main(["--detections", str(path), "--rig", str(tmp / "rig.json"), "--out", str(out),
                 "--no-rrd"]) == 0
    summary = json.loads((out / "track.json").read_text())
    ended = [w for w in summary["warnings"] if w["code"] == "track_ended_early"]
    assert len(ended) == 1, summary["warnings"]
    assert ended[0]["dropped_times"] >= N - cut - 1 and ended[0]["times"] == N
    assert ended[0]["t_end_s"] < cut / FPS
    assert Track.from_csv(out / "track.csv").t[-1] < cut / FPS


def test_cameras_of_different_accuracy(scene, tmp_path):
    """cam1's pixel noise is 3x cam0's: the likelihood finds the ratios, the track is as honest, and
    the gate drops no good measurement (with one shared pixel std it would trust cam1 too much,
    or reject its good measurements, as on clean 1080p footage)."""
    _, rig, traj, _, _ = scene
    t = np.arange(N) / FPS
    rng = np.random.default_rng(5)
    rows = []
    for cam, sigma in zip(rig, (0.1, 0.3), strict=True):
        uv = cam.project(traj.positions) + rng.normal(0, sigma, (N, 2))
        rows += [[t[k], cam.name, uv[k, 0], uv[k, 1]] for k in range(N)]
    path = tmp_path / "dets.csv"
    _write(path, ["t", "camera", "u", "v"], rows)
    out = tmp_path / "out"
    assert main(["--detections", str(path), "--rig", str(scene[0] / "rig.json"), "--out", str(out),
                 "--no-rrd"]) == 0
    summary = json.loads((out / "track.json").read_text())
    assert summary["dropped_outliers"] == 0
    # per camera and image axis, relative to cam0's u; within 40 % of the truth (over 12 noise
    # seeds: 0.89-1.34 for cam0's v, 2.6-4.0 for cam1's u and v)
    scale = summary["noise"]["axis_scale"]
    assert scale["cam0"]["u"] == 1.0 and 0.6 < scale["cam0"]["v"] < 1.4, scale
    assert 1.8 < scale["cam1"]["u"] < 4.2 and 1.8 < scale["cam1"]["v"] < 4.2, scale
    total = np.hypot(summary["noise"]["sigma_px"], summary["noise"]["sigma_bias_px"])
    assert 0.075 < total < 0.125
    tr = Track.from_csv(out / "track.csv")
    e = traj.positions[np.round(tr.t * FPS).astype(int)] - tr.positions
    assert 0.7 <= np.std(e / tr.sigma) <= 1.4


def test_detections_by_frame_need_fps(scene, capsys):
    tmp, _, traj, rows, injected = scene
    path = tmp / "dets_f.csv"
    _write(path, ["frame", "camera", "u", "v"], [[r[0], r[2], r[3], r[4]] for r in rows])
    rc = main(["--detections", str(path), "--rig", str(tmp / "rig.json"), "--out", str(tmp / "x")])
    err = capsys.readouterr().err
    assert rc == 2 and err.startswith("error: ") and "--fps" in err
    assert not (tmp / "x").exists()
    out = tmp / "out_f"
    rc = main(["--detections", str(path), "--rig", str(tmp / "rig.json"), "--fps", "120",
               "--out", str(out)])
    assert rc == 0, capsys.readouterr().err
    _check(out, traj, injected)
    assert (out / "track.rrd").stat().st_size > 0


@pytest.mark.parametrize("header,rows,words", [
    (["t", "camera", "u"], [[0.0, "cam0", 1.0]], ["missing column", "v"]),
    (["t", "camera", "u", "v"], [[0.0, "camX", 1.0, 2.0]], ["camX"]),
    (["t", "camera", "u", "v"], [[0.0, "cam0", "abc", 2.0]], ["line 2"]),
])
def test_bad_detection_files(scene, capsys, header, rows, words):
    tmp = scene[0]
    path = tmp / "bad.csv"
    _write(path, header, rows)
    rc = main(["--detections", str(path), "--rig", str(tmp / "rig.json"), "--out", str(tmp / "b")])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and err.startswith("error: ") and "\n" not in err
    for w in words:
        assert w in err
    assert not (tmp / "b").exists()


@pytest.mark.parametrize("value", ["-0.01", "0.5", "nan"])
def test_bad_size_systematic(scene, capsys, value):
    tmp = scene[0]
    rc = main(["--detections", str(tmp / "dets_t.csv"), "--rig", str(tmp / "rig.json"),
               "--out", str(tmp / "s"), "--size-systematic", value])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and err.startswith("error: ") and "size_systematic" in err and "\n" not in err
    assert not (tmp / "s").exists()


def test_detections_need_a_rig(scene, capsys):
    tmp = scene[0]
    rc = main(["--detections", str(tmp / "dets_t.csv"), "--out", str(tmp / "c")])
    err = capsys.readouterr().err
    assert rc == 2 and "--rig" in err


def test_unsynchronised_cameras_use_the_same_path(scene, capsys):
    # cam1 samples half a frame later than cam0: no two measurements share a time, yet each
    # camera's pixels are fused through the projection and the track is as accurate
    tmp, rig, _, _, _ = scene
    t = np.arange(N) / FPS
    shifted = t + 0.5 / FPS
    rng = np.random.default_rng(8)
    rows = []
    both = simulate(REFERENCE_THROW, np.sort(np.concatenate([t, shifted]))).positions
    for i, (cam, times) in enumerate(zip(rig, (t, shifted), strict=True)):
        pos = both[i::2]  # (simulate starts the throw at its first time: simulate once)
        uv = cam.project(pos) + rng.normal(0, SIGMA, (N, 2))
        rows += [[times[k], cam.name, uv[k, 0], uv[k, 1]] for k in range(N)]
    path = tmp / "dets_unsync.csv"
    _write(path, ["t", "camera", "u", "v"], rows)
    out = tmp / "out_unsync"
    rc = main(["--detections", str(path), "--rig", str(tmp / "rig.json"), "--out", str(out),
               "--no-rrd"])
    assert rc == 0, capsys.readouterr().err
    tr = Track.from_csv(out / "track.csv")
    assert len(tr) == 2 * N  # one sample per measurement time
    e = both - tr.positions
    assert np.sqrt(np.mean(np.sum(e[2:-2] ** 2, axis=1))) < 0.01
    assert 0.7 <= np.std(e / tr.sigma) <= 1.4


def test_size_gate_survives_degenerate_blob_sizes():
    """A blob whose moments give a zero or nan major axis (a one-pixel speck, seen in rendered
    footage with walking people) once crashed the association with ZeroDivisionError; such a
    size never matches and the gate does not raise."""
    from tracking.detect import Blob
    from tracking.hypothesis import Detection, Hypothesis

    def blob(major):
        return Blob(u=100.0, v=50.0, major=major, minor=major, angle=0.0, m_uu=1.0, m_uv=0.0,
                    m_vv=1.0, area=10.0, solidity=1.0, touches_border=False)

    h = Hypothesis(Detection(0, 0.0, blob(0.0)), sigma_px=1.0, q_px=1e7)
    assert h.size_ok(blob(20.0)) is False
    good = Hypothesis(Detection(0, 0.0, blob(20.0)), sigma_px=1.0, q_px=1e7)
    assert good.size_ok(blob(21.0)) and not good.size_ok(blob(40.0))
    assert not good.size_ok(blob(0.0)) and not good.size_ok(blob(float("nan")))
