"""The whole chain on rendered footage: board clip -> ``calibrate`` -> rig -> ``track``.

Two identical phones (one lens model, so one board clip calibrates both) film a throw at
640x360, the second started 12.3 ms after the first, with survey markers on the field. The
``calibrate`` command gets their intrinsics from the board clip, each pose from clicked marker
pixels (the truth plus 1.5 px of error, refined in the throw video), and the time offset from
the disc's tracks; every figure is checked against the renderer's truth, then ``track`` runs on
the calibrated rig and its 3D track is checked against the true flight. Poses from clicks used
as clicked (off by about their stated std) state their error in the rig (``rig_error_px``):
its size is checked against what the pose and lens errors do to the image, and ``track``'s
sigma with it against the true flight.
"""

from __future__ import annotations

import csv
import json
import math

import numpy as np
import pytest
from rrdcheck import assert_rrd_verifies

from dynamics import REFERENCE_THROW
from synthetic_video import render_throw, stereo_rig
from synthetic_video.board import render_board
from synthetic_video.markers import write_clicks
from synthetic_video.rrd import rrd_contents
from tracking import Rig, load_rig, save_rig, track
from tracking.calibrate import rotation_error_deg, seen_volume, undistortion_field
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
    points = root / "points.csv"  # a user's clicks: 1.5 px off the targets' centres
    write_clicks(scene["throw"].out / "markers.csv", points, click_px=1.5, seed=0)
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


def test_time_offset_matches_the_truth(scene, calibrated):
    rig = load_rig(calibrated["rig"])
    report = json.loads(calibrated["rig"].with_name("rig.calibrate.json").read_text())
    est = report["time_offset"]["cameras"]["cam1"]
    # its std enters cam1's stated projection error through the disc's image speed (truth: the
    # rendered centre's pixels, median over consecutive frames)
    stated = est["rig_error_px"]
    with (scene["throw"].out / "truth.csv").open() as fh:
        rows = [r for r in csv.DictReader(fh) if r["camera"] == "cam1" and r["u"] not in ("", "nan")]
    tuv = np.array([[float(r[k]) for k in ("t", "u", "v")] for r in rows])
    inside = scene["truth"]["cam1"].in_view(tuv[:, 1:])
    speed = np.hypot(*np.diff(tuv[:, 1:], axis=0).T) / np.diff(tuv[:, 0])
    speed = float(np.median(speed[inside[1:] & inside[:-1]]))
    assert stated["image_speed_px_s"] == pytest.approx(speed, rel=0.1)
    assert stated["time_px"] == pytest.approx(stated["image_speed_px_s"] * est["std_s"] / math.sqrt(2))
    assert stated["before_px"] == pytest.approx(report["pose"]["cam1"]["rig_error_px"]["total_px"])
    assert rig["cam1"].rig_error_px == pytest.approx(math.hypot(stated["before_px"], stated["time_px"]))
    assert rig["cam0"].rig_error_px == pytest.approx(report["pose"]["cam0"]["rig_error_px"]["total_px"])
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
        assert_rrd_verifies(rrd)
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


# ---- the calibration's stated error carried into the track's sigma (rig_error_px) -----------

def _volume_shift_px(got, true, xyz) -> float:
    """RMS per image coordinate of the image shift between two cameras over points ``xyz``."""
    d = got.project(xyz) - true.project(xyz)
    return float(np.sqrt(np.nanmean(d**2)))


@pytest.fixture(scope="module")
def stated(scene, calibrated):
    """Poses from clicks 1.5 px off the targets, used as clicked (``--no-refine``): each pose is
    off by about its stated std. cam1's clock is set to the truth so that the pose's (and the
    lens') stated error is the only rig error. Returns the rig with ``rig_error_px`` (and its
    file), the same rig without it (``plain``), the track of the videos with that one
    (``without``) and its detections."""
    root = scene["root"]
    points = root / "clicks.csv"
    write_clicks(scene["throw"].out / "markers.csv", points, click_px=1.5, seed=21)
    rig_path = root / "stated.json"
    base = load_rig(calibrated["rig"])
    save_rig(Rig(tuple(c.with_(time_offset=OFFSET if c.name == "cam1" else 0.0) for c in base)), rig_path)
    for name in ("cam0", "cam1"):
        assert main(["pose", "--intrinsics", str(calibrated["cam"]), "--camera", name, "--points",
                     str(points), "--video", str(scene["throw"].videos[name]), "--no-refine",
                     "--out", str(rig_path), "--no-rrd", "--quiet"]) == 0
    rig = load_rig(rig_path)
    plain = root / "plain.json"
    save_rig(Rig(tuple(c.with_(rig_error_px=0.0) for c in rig), base_dir=rig.base_dir), plain)
    without = track(rig=plain, out=root / "plain_track", recording=False)
    return {"rig": rig, "path": rig_path, "plain": plain, "without": without,
            "detections": root / "plain_track" / "measurements.csv"}


def _z_rms(scene, tr) -> float:
    """RMS of the smoothed track's normalised errors (truth - estimate) / sigma, axes pooled."""
    with (scene["throw"].out / "truth.csv").open() as fh:
        rows = [r for r in csv.DictReader(fh) if r["camera"] == "cam0"]
    t = np.array([float(r["t"]) for r in rows])
    xyz = np.array([[float(r[k]) for k in "xyz"] for r in rows])
    flying = tr.t < 1.4
    truth = np.column_stack([np.interp(tr.t[flying], t, xyz[:, i]) for i in range(3)])
    return float(np.sqrt(np.mean(((truth - tr.positions[flying]) / tr.sigma[flying]) ** 2)))


def test_pose_states_its_projection_error(scene, stated):
    """``rig_error_px`` is filled, with its parts in the report, and is the size of what the
    pose (and lens) errors actually do to the image over the volume above the markers."""
    report = json.loads(stated["path"].with_name("stated.calibrate.json").read_text())["pose"]
    stated_px, actual_px = [], []
    for true in scene["truth"]:
        got = stated["rig"][true.name]
        parts = report[true.name]["rig_error_px"]
        assert got.rig_error_px == pytest.approx(parts["total_px"])
        assert parts["pose_px"] > 0 and parts["intrinsics_px"] > 0  # the intrinsics came from a board
        assert parts["total_px"] == pytest.approx(math.hypot(parts["pose_px"], parts["intrinsics_px"]))
        vol = seen_volume(np.array(report[true.name]["xyz"]))
        stated_px.append(got.rig_error_px)
        actual_px.append(_volume_shift_px(got, true, vol))  # the calibrated camera against the truth
    ratio = math.sqrt(np.mean(np.square(actual_px)) / np.mean(np.square(stated_px)))
    print(f"stated {stated_px} px, actual {actual_px} px, ratio {ratio:.2f}")
    assert 0.25 < ratio < 4.0, (stated_px, actual_px)


def test_track_carries_the_stated_error(scene, stated, tmp_path):
    """The track of the rig with ``rig_error_px`` includes it (and says so) and is not
    overconfident against the truth; the field acts exactly as ``--rig-error`` of its RMS, and
    a rig without it tracks as before (no stated rig error)."""
    rig, det = stated["rig"], stated["detections"]
    tr = track(detections=det, rig=stated["path"], recording=False)
    block = tr.summary["rig_error"]
    rms = math.sqrt(np.mean([c.rig_error_px**2 for c in rig]))
    assert block["stated_from"] == "rig"
    assert block["stated_px"] == pytest.approx(rms) == pytest.approx(rig.stated_rig_error)
    assert block["sigma_px"] >= rms * (1 - 1e-9)
    assert _z_rms(scene, tr) <= 1.5
    as_option = track(detections=det, rig=stated["plain"], rig_error=rms, recording=False)
    assert np.array_equal(as_option.positions, tr.positions)
    assert np.array_equal(as_option.cov, tr.cov)
    assert as_option.summary["rig_error"]["stated_from"] == "option"
    without = stated["without"]
    assert without.summary["rig_error"] is None or without.summary["rig_error"]["stated_from"] is None
    print(f"z RMS with the stated rig error {_z_rms(scene, tr):.2f}, without {_z_rms(scene, without):.2f}; "
          f"stated {[round(c.rig_error_px, 3) for c in rig]} px, sigma_rig {block['sigma_px']:.3f} px")
