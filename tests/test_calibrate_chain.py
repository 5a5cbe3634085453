"""The whole chain on rendered footage: board clip -> ``calibrate`` -> rig -> ``track``.

Two identical phones (one lens model, so one board clip calibrates both) film a throw at
640x360, the second started 12.3 ms after the first, with survey markers on the field. The
``calibrate`` command gets their intrinsics from the board clip, each pose from clicked marker
pixels (the truth plus 1.5 px of error, refined in the throw video), and the time offset from
the disc's tracks; every figure is checked against the renderer's truth, then ``track`` runs on
the calibrated rig and its 3D track is checked against the true flight.
"""

from __future__ import annotations

import csv
import json
import math
import subprocess

import numpy as np
import pytest

from dynamics import REFERENCE_THROW
from synthetic_video import render_throw, stereo_rig
from synthetic_video.board import render_board
from synthetic_video.rrd import rrd_contents
from tracking import Rig, load_rig, track
from tracking.calibrate import rotation_error_deg, undistortion_field
from tracking.calibrate.cli import main
from tracking.calibrate.covariance import image_grid

SIZE = (640, 360)
OFFSET = 0.0123  # s: cam1's frame 0 is this much later in flight time than cam0's
LENS = dict(dist=[-0.12, 0.05, 0.0008, -0.0005, 0.0])


@pytest.fixture(scope="module")
def scene(tmp_path_factory):
    """Renders: the throw (markers, both cameras) and the board clip of the phones' lens."""
    root = tmp_path_factory.mktemp("chain")
    base = stereo_rig(resolution=SIZE)
    K = base[0].K.copy()
    K[0, 2] += 4.0
    K[1, 2] -= 3.0
    rig = Rig((base[0].with_(K=K, **LENS), base[1].with_(K=K, time_offset=OFFSET, **LENS)))
    throw = render_throw(REFERENCE_THROW, rig, root / "throw", duration=1.5, markers=True, seed=5,
                         write_rrd=False, preset="slow")
    board = render_board(rig[0].with_(fps=6.0, exposure=0.01), root / "board", duration=7.0, seed=6)
    return {"root": root, "truth": throw.rig, "throw": throw, "board": board}


def _run(capsys, *argv) -> tuple[int, str]:
    status = main([*map(str, argv), "--quiet"])
    return status, capsys.readouterr().err


@pytest.fixture(scope="module")
def calibrated(scene):
    """Run the three steps through the command line; returns the files written."""
    root = scene["root"]
    cam = root / "phone.json"
    assert main(["intrinsics", str(scene["board"].video), "--board", "checkerboard:9x6:0.04",
                 "--out", str(cam), "--quiet"]) == 0
    rng = np.random.default_rng(0)
    with (scene["throw"].out / "markers.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    points = root / "points.csv"
    with points.open("w", newline="") as fh:  # a user's clicks: 1.5 px off the targets' centres
        w = csv.writer(fh)
        w.writerow(["camera", "u", "v", "X", "Y", "Z"])
        for r in rows:
            w.writerow([r["camera"], float(r["u"]) + rng.normal(0, 1.5), float(r["v"]) + rng.normal(0, 1.5),
                        r["X"], r["Y"], r["Z"]])
    rig = root / "rig.json"
    for name in ("cam0", "cam1"):
        assert main(["pose", "--intrinsics", str(cam), "--camera", name, "--points", str(points),
                     "--video", str(scene["throw"].videos[name]), "--out", str(rig), "--quiet"]) == 0
    assert main(["time-offset", "--rig", str(rig), "--quiet"]) == 0
    return {"cam": cam, "rig": rig}


def test_intrinsics_match_the_lens(scene, calibrated):
    truth = scene["truth"][0]
    cam = load_rig(calibrated["cam"])[0]
    report = json.loads(calibrated["cam"].with_name("phone.calibrate.json").read_text())["intrinsics"]["cam0"]
    assert abs(cam.K[0, 0] / truth.K[0, 0] - 1) < 0.005
    assert abs(cam.K[1, 1] / truth.K[1, 1] - 1) < 0.005
    assert np.max(np.abs(cam.K[:2, 2] - truth.K[:2, 2])) < 2.0
    for i, k in enumerate(("fx", "cx", "cy")):  # within the stated uncertainty
        value, true = cam.K.ravel()[[0, 2, 5][i]], truth.K.ravel()[[0, 2, 5][i]]
        assert abs(value - true) < 4 * report["std"][k] + 1e-9
    grid = image_grid(SIZE, n=33)
    err = np.linalg.norm(undistortion_field(cam, grid) - undistortion_field(truth, grid), axis=1)
    assert np.percentile(err, 90) < 0.3
    # blurred views were seen and rejected: no used view moved more than 2.5 px in its exposure
    blur = scene["board"].blur_px
    used = [v["frame"] for v in report["views"]]
    assert report["rejected_blurred"] > 0
    assert max(blur[used]) < 2.5


def test_poses_match_the_truth(scene, calibrated):
    rig = load_rig(calibrated["rig"])
    report = json.loads(calibrated["rig"].with_name("rig.calibrate.json").read_text())
    for cam in scene["truth"]:
        got = rig[cam.name]
        pose = report["pose"][cam.name]
        rot = rotation_error_deg(got.R, cam.R)
        centre = float(np.linalg.norm(got.center - cam.center))
        assert rot < 0.2
        assert centre < 0.03
        assert centre < 4 * float(np.linalg.norm(pose["std_centre_m"])) + 0.005
        assert got.video is not None and rig.video_path(got).is_file()
        assert got.fps == pytest.approx(cam.fps)


def test_time_offset_matches_the_truth(calibrated):
    rig = load_rig(calibrated["rig"])
    report = json.loads(calibrated["rig"].with_name("rig.calibrate.json").read_text())
    est = report["time_offset"]["cameras"]["cam1"]
    assert rig["cam0"].time_offset == 0.0
    err = rig["cam1"].time_offset - OFFSET
    # at 640x360 only 4-5 targets refine and the poses are ~0.06 deg uncertain, which the
    # offset's standard deviation carries (~2 ms; at 1280x720 it is ~0.8 ms)
    assert est["std_poses_s"] > est["std_data_s"] > 0
    assert est["std_s"] < 0.5 / 120
    assert abs(err) < 3.5 * est["std_s"]


def test_recordings_hold_the_calibration(calibrated):
    for rrd, expect in ((calibrated["cam"].with_name("phone.calibrate.rrd"),
                         ["world/cameras/cam0/video/board_corners",
                          "world/cameras/cam0/video/board_reprojected",
                          "plots/calibration/cam0/edge_width_px", "world/calibration/boards/cam0/outline"]),
                        (calibrated["rig"].with_name("rig.calibrate.rrd"),
                         ["world/cameras/cam1", "world/calibration/points",
                          "world/cameras/cam1/video/points_reprojected",
                          "plots/calibration/cam1/offset_scan_px2", "plots/calibration/cam1/epipolar_px"])):
        res = subprocess.run(["rerun", "rrd", "verify", str(rrd)], capture_output=True, text=True)
        assert res.returncode == 0, res.stderr
        found = rrd_contents(rrd)
        for path in expect:
            assert path in found, (rrd.name, path, sorted(found))


def test_track_with_the_calibrated_rig_follows_the_flight(scene, calibrated, tmp_path):
    tr = track(rig=calibrated["rig"], out=tmp_path / "track", recording=False)
    with (scene["throw"].out / "truth.csv").open() as fh:
        rows = [r for r in csv.DictReader(fh) if r["camera"] == "cam0"]
    t = np.array([float(r["t"]) for r in rows])
    xyz = np.array([[float(r[k]) for k in "xyz"] for r in rows])
    flying = tr.t < 1.4  # the disc's flight within the clip (cam0's times are the truth's)
    truth = np.column_stack([np.interp(tr.t[flying], t, xyz[:, i]) for i in range(3)])
    err = np.sqrt(np.mean(np.sum((tr.positions[flying] - truth) ** 2, axis=1)))
    assert flying.sum() > 100
    assert err < 0.05, err
    assert math.isfinite(float(np.median(tr.sigma)))
    # the same offset again from that run's measurements.csv (made with this rig) instead of videos
    synced = tmp_path / "synced.json"
    assert main(["time-offset", "--rig", str(calibrated["rig"]), "--detections",
                 str(tmp_path / "track" / "measurements.csv"), "--out", str(synced), "--quiet"]) == 0
    again = load_rig(synced)
    assert again["cam1"].time_offset == pytest.approx(load_rig(calibrated["rig"])["cam1"].time_offset,
                                                      abs=2e-4)
    assert again.video_path(again["cam0"]).is_file()  # videos re-anchored at the new file
