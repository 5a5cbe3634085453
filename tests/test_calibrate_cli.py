"""The ``calibrate`` command: bad input gives one line, exit 2, and nothing written.

Cases of the issue: no board found, too few frames, collinear or fewer than 4 points, a camera
missing from the rig or the points, a video whose size differs from the intrinsics; and the
usual ones (bad board spec, existing output, one-camera rig for a time offset).
"""

from __future__ import annotations

import csv

import numpy as np
import pytest

from dynamics import REFERENCE_THROW
from synthetic_video import render_throw, single_rig, stereo_rig
from synthetic_video.board import render_board
from tracking import Rig, save_rig
from tracking.calibrate.cli import main

SMALL = (320, 180)


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    """Tiny inputs: a throw video without a board, a board clip with one pose, rigs, points."""
    root = tmp_path_factory.mktemp("cli")
    throw = render_throw(REFERENCE_THROW, single_rig(resolution=SMALL), root / "throw", duration=0.05,
                         write_rrd=False)
    cam = stereo_rig(resolution=(640, 360))[0]
    few = render_board(cam.with_(fps=5.0, exposure=0.0), root / "few", board="checkerboard:7x5:0.05",
                       duration=1.0, hold=1.0, blur=False)
    save_rig(Rig((cam,)), root / "cam.json")
    save_rig(stereo_rig(resolution=(640, 360)), root / "two.json")
    xyz = np.array([[0, 0, 0], [4, 0, 0], [8, -3, 0], [12, 1, 0], [6, -6, 0], [2, -4, 1]], dtype=float)
    uv = cam.project(xyz)

    def points(name, rows):
        path = root / name
        with path.open("w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(["camera", "u", "v", "X", "Y", "Z"])
            w.writerows(rows)
        return path

    rows = [["cam0", *p, *x] for p, x in zip(uv, xyz, strict=True)]
    line = np.column_stack([np.linspace(0, 12, 5), np.zeros(5), np.zeros(5)])
    return {"root": root, "throw": throw.videos["cam0"], "few": few.video, "cam": root / "cam.json",
            "two": root / "two.json", "good": points("good.csv", rows),
            "three": points("three.csv", rows[:3]),
            "collinear": points("line.csv", [["cam0", *p, *x] for p, x in zip(cam.project(line), line,
                                                                               strict=True)]),
            "other": points("other.csv", [["cam9", *r[1:]] for r in rows])}


def _case(f, name):
    out = f["root"] / "out" / "x.json"
    return {
        "no board": (["intrinsics", f["throw"], "--board", "checkerboard:9x6:0.04", "--out", out],
                     "no checkerboard:9x6:0.04 board found"),
        "too few frames": (["intrinsics", f["few"], "--board", "checkerboard:7x5:0.05", "--out", out],
                           "sharp board view(s)"),
        "bad board spec": (["intrinsics", f["few"], "--board", "checkerboard:9by6:0.04", "--out", out],
                           "size must be COLSxROWS"),
        "fewer than 4 points": (["pose", "--intrinsics", f["cam"], "--points", f["three"], "--out", out],
                                "at least 4"),
        "collinear points": (["pose", "--intrinsics", f["cam"], "--points", f["collinear"], "--out", out],
                             "one line"),
        "camera not in points": (["pose", "--intrinsics", f["cam"], "--points", f["other"], "--out", out],
                                 "has no rows for camera 'cam0'"),
        "camera not in intrinsics": (["pose", "--intrinsics", f["two"], "--camera", "cam7", "--points",
                                      f["good"], "--out", out], "camera 'cam7' is not in"),
        "video size differs": (["pose", "--intrinsics", f["cam"], "--points", f["good"], "--video",
                                f["throw"], "--out", out], "is 320x180 but the intrinsics"),
        "reference not in rig": (["time-offset", "--rig", f["two"], "--reference", "cam5", "--out", out],
                                 "reference camera 'cam5' is not in"),
        "one-camera rig": (["time-offset", "--rig", f["cam"], "--out", out], "has one camera"),
        "missing video": (["intrinsics", f["root"] / "nope.mp4", "--board", "checkerboard:9x6:0.04",
                           "--out", out], "does not exist"),
    }[name]


@pytest.mark.parametrize("name", ["no board", "too few frames", "bad board spec", "fewer than 4 points",
                                  "collinear points", "camera not in points", "camera not in intrinsics",
                                  "video size differs", "reference not in rig", "one-camera rig",
                                  "missing video"])
def test_bad_input_one_line_exit_2_nothing_written(files, capsys, name):
    argv, message = _case(files, name)
    before = sorted(p.name for p in files["root"].rglob("*"))
    status = main([str(a) for a in argv] + ["--quiet"])
    err = capsys.readouterr().err.strip().splitlines()
    assert status == 2
    assert len(err) == 1 and err[0].startswith("error: "), err
    assert message in err[0]
    assert sorted(p.name for p in files["root"].rglob("*")) == before


def test_existing_camera_file_is_kept_without_overwrite(files, capsys):
    status = main(["intrinsics", str(files["few"]), "--board", "checkerboard:7x5:0.05", "--out",
                   str(files["cam"]), "--quiet"])
    assert status == 2 and "--overwrite" in capsys.readouterr().err
    assert "cam0" in files["cam"].read_text()


def test_pose_adds_and_replaces_cameras_by_name(files, capsys, tmp_path):
    rig = tmp_path / "rig.json"
    for name in ("cam0", "left", "cam0"):
        pts = files["good"]
        if name == "left":  # the same clicks under another camera name
            pts = tmp_path / "left.csv"
            pts.write_text(files["good"].read_text().replace("cam0,", "left,"))
        assert main(["pose", "--intrinsics", str(files["cam"]), "--camera", name, "--points", str(pts),
                     "--out", str(rig), "--no-rrd", "--quiet"]) == 0
    from tracking import load_rig

    got = load_rig(rig)
    assert got.names == ["cam0", "left"]
    truth = stereo_rig(resolution=(640, 360))[0]
    assert np.allclose(got["left"].R, truth.R, atol=1e-6) and np.allclose(got["cam0"].t, truth.t, atol=1e-6)
    assert "no --video" in capsys.readouterr().err  # fps from the intrinsics: said so


def test_pose_from_a_charuco_board_lying_on_the_ground(tmp_path, capsys):
    """A board 0.72 x 0.6 m at a known spot, seen from 2.5 m: the pose from its corners alone."""
    import cv2

    from synthetic_video.encode import VideoWriter
    from synthetic_video.planar import SampleRays, box_of, render_plane
    from tracking import Camera, load_rig
    from tracking.calibrate import Board, rotation_error_deg

    cam = Camera.look_at("cam0", position=(-0.6, 1.0, 1.9), target=(0.8, -0.5, 0.0), hfov_deg=55,
                         image_size=(1280, 720), dist=[-0.05, 0.02, 0, 0, 0], fps=30.0)
    board = Board.parse("charuco:6x5:0.12:0.09:DICT_4X4_50")
    origin, yaw = np.array([0.5, -0.3, 0.0]), 20.0
    img, board_to_px = board.image(pixels_per_square=64)
    c, s = np.cos(np.radians(yaw)), np.sin(np.radians(yaw))
    to_board = np.array([[c, s], [s, -c]])  # rows: the board's x and y axes in the field
    A = np.column_stack([board_to_px[:, :2] @ to_board, board_to_px[:, :2] @ (-to_board @ origin[:2])
                         + board_to_px[:, 2]])
    frame = np.full((720, 1280, 3), 100.0, dtype=np.float32)
    ext = np.array(board.squares_extent) + [-0.12, -0.12, 0.12, 0.12]  # with the white margin
    corners = np.array([[x, y] for x in ext[[0, 2]] for y in ext[[1, 3]]]) @ to_board + origin[:2]
    box = box_of(cam.project(np.column_stack([corners, np.zeros(4)])), cam.image_size, pad=4)
    pre, cov = render_plane(SampleRays(cam, supersample=3, box=box), box, [(cam.R, cam.t)],
                            (25 + 200 * (img.astype(np.float32) / 255))[..., None].repeat(3, 2), A)
    x0, y0, x1, y1 = box
    frame[y0:y1, x0:x1] = pre + (1 - cov)[..., None] * frame[y0:y1, x0:x1]
    frame = cv2.GaussianBlur(frame, (0, 0), 0.7)
    with VideoWriter(tmp_path / "v.mp4", (1280, 720), 30.0, crf=12) as w:
        w.write(np.clip(frame + 0.5, 0, 255).astype(np.uint8))
    bare = tmp_path / "cam.json"
    save_rig(Rig((cam.with_(R=np.eye(3), t=np.zeros(3)),)), bare)
    rig = tmp_path / "rig.json"
    at = ",".join(f"{v:g}" for v in (*origin, yaw))
    assert main(["pose", "--intrinsics", str(bare), "--board", board.spec, "--board-at", at,
                 "--video", str(tmp_path / "v.mp4"), "--out", str(rig), "--quiet"]) == 0, \
        capsys.readouterr().err
    got = load_rig(rig)["cam0"]
    assert rotation_error_deg(got.R, cam.R) < 0.1
    assert np.linalg.norm(got.center - cam.center) < 0.01
    # a checkerboard is refused: its origin is ambiguous under a half turn
    assert main(["pose", "--intrinsics", str(bare), "--board", "checkerboard:9x6:0.04", "--board-at", at,
                 "--video", str(tmp_path / "v.mp4"), "--out", str(tmp_path / "x.json"), "--quiet"]) == 2
    assert "ChArUco" in capsys.readouterr().err


def test_render_throw_writes_board_clips_and_markers(tmp_path, capsys):
    from synthetic_video.cli import main as render

    assert render(["--out", str(tmp_path / "b"), "--board", "checkerboard:7x5:0.05", "--rig", "stereo",
                   "--resolution", "320x180", "--fps", "5", "--duration", "0.4",
                   "--distortion=-0.1,0.02,0,0,0", "--quiet"]) == 0
    for name in ("cam0", "cam1"):
        cam = load_rig_file(tmp_path / "b" / name / "camera.json")
        assert cam.dist[0] == -0.1 and (tmp_path / "b" / name / "board.mp4").is_file()
    assert render(["--out", str(tmp_path / "m"), "--markers", "--rig", "single", "--resolution",
                   "320x180", "--duration", "0.02", "--quiet"]) == 0
    with (tmp_path / "m" / "markers.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) >= 6 and {r["camera"] for r in rows} == {"cam0"}
    assert render(["--out", str(tmp_path / "x"), "--board", "checkerboard:7x5:0.05", "--markers",
                   "--quiet"]) == 2
    assert "do not apply" in capsys.readouterr().err
    assert render(["--out", str(tmp_path / "y"), "--markers", "--scene", "field", "--quiet"]) == 2
    assert "clean scene only" in capsys.readouterr().err
    assert not (tmp_path / "y").exists()


def load_rig_file(path):
    from tracking import load_rig

    return load_rig(path)[0]
