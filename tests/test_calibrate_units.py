"""Calibration building blocks against independent truths (no long renders).

* the camera model's inverse distortion reproduces the forward projection,
* the board renderer puts corners where the camera model projects them (OpenCV's own detector
  finds them there), for checkerboards and ChArUco boards,
* the sharpness measure matches the analytic 10-90 % width of a Gaussian-blurred edge,
* the saddle refinement finds a tilted ground target's centre from a clumsy click,
* the pose solver recovers an exact pose, and its stated covariance matches the scatter of
  poses over repeated pixel noise,
* the time offset of two cameras filming one simulated flight is recovered, its stated standard
  deviation matches the scatter over noise seeds, and a pose error is absorbed by the joint
  estimate with the poses' covariance.
"""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest

from dynamics import REFERENCE_THROW, simulate
from dynamics.cliutil import atomic_output_files
from synthetic_video import stereo_rig
from synthetic_video.board import render_board
from synthetic_video.markers import paint_markers
from tracking import Camera, Rig
from tracking.calibrate import (
    Board,
    PointSet,
    estimate_time_offsets,
    refine_points,
    rotation_error_deg,
    solve_pose,
)
from tracking.calibrate.pose import check_points
from tracking.video import iter_frames

LENS = [-0.28, 0.09, 0.0012, -0.0008, 0.0]  # a wide phone lens


def _camera(size=(640, 360), dist=LENS, **kw) -> Camera:
    w, h = size
    f = 0.5 * w / math.tan(math.radians(35))
    return Camera("cam0", size, K=[[f, 0, w / 2 + 3.2], [0, f * 1.001, h / 2 - 2.7], [0, 0, 1]],
                  dist=dist, **kw)


def test_inverse_distortion_reproduces_the_projection():
    cam = _camera((1920, 1080), dist=[-0.4, 0.2, 0.001, 0.001, -0.05])
    uv = np.random.default_rng(0).uniform([0, 0], [1919, 1079], (2000, 2))
    # through the rays and back: OpenCV's default 5 undistortion iterations leave ~3 px here
    back = cam.project(cam.center + 5.0 * cam.rays(uv))
    assert np.max(np.abs(back - uv)) < 1e-6
    assert np.max(np.abs(cam.undistort_pixels(uv) - uv)) > 50  # the lens moves the corners a lot


@pytest.mark.parametrize("spec,size", [("checkerboard:9x6:0.04", (640, 360)),
                                       ("charuco:5x4:0.06:0.045:DICT_4X4_50", (640, 360))])
def test_rendered_board_corners_are_where_the_camera_projects_them(tmp_path, spec, size):
    cam = _camera(size, fps=5.0, exposure=0.0)
    r = render_board(cam, tmp_path / "b", board=spec, duration=1.0, hold=1.0, noise=0.0, blur=False,
                     defocus=0.8, seed=1)
    errs = []
    for fr in iter_frames(r.video):
        found = r.board.detect(fr.image)
        assert found is not None, f"frame {fr.index}: board not found"
        ids, uv = found
        e = uv - r.corners[fr.index][ids]
        if r.board.kind == "checkerboard":  # a symmetric board may be read from either end
            e2 = uv - r.corners[fr.index][ids[::-1]]
            e = e if np.abs(e).max() < np.abs(e2).max() else e2
        errs.append(e)
    e = np.concatenate(errs)
    # cornerSubPix's own error on a sharp anti-aliased corner is ~0.05 px (phase dependent)
    assert np.sqrt(np.mean(np.sum(e**2, axis=1))) < 0.1
    assert np.abs(e.mean(axis=0)).max() < 0.03


def test_edge_width_is_the_10_90_width_of_a_gaussian_edge():
    board = Board.parse("checkerboard:7x5:0.05")
    img, _ = board.image(pixels_per_square=40)
    widths = {}
    for sigma in (1.5, 3.0):
        blurred = cv2.GaussianBlur(img, (0, 0), sigma)
        found = board.detect(blurred)
        assert found is not None
        widths[sigma] = board.edge_width(blurred, *found)
    for sigma, w in widths.items():
        assert w == pytest.approx(2.563 * sigma, rel=0.12)


def test_saddle_refinement_finds_a_ground_target_from_a_clumsy_click():
    cam = Camera.look_at("c", position=(0, 8, 3), target=(6, 0, 0.5), hfov_deg=70, image_size=(1280, 720),
                         dist=[-0.1, 0.03, 0, 0, 0])
    from synthetic_video.markers import FieldMarker

    markers = [FieldMarker("a", 3.0, 1.0, yaw=20), FieldMarker("b", 8.0, -2.0, yaw=-10)]
    img = np.full((720, 1280, 3), 90, dtype=np.uint8)
    paint_markers(img, cam, markers)
    gray = cv2.cvtColor(img, cv2.COLOR_RGB2GRAY)
    truth = cam.project(np.array([m.point for m in markers]))
    rng = np.random.default_rng(3)
    for _ in range(5):
        click = truth + rng.uniform(-3, 3, truth.shape)
        got, ok = refine_points(gray, click)
        assert ok.all()
        assert np.max(np.linalg.norm(got - truth, axis=1)) < 0.08


def _field_points(cam: Camera, n: int = 8, seed: int = 0) -> PointSet:
    rng = np.random.default_rng(seed)
    xyz = np.column_stack([rng.uniform(0, 14, n), rng.uniform(-6, 2, n), np.zeros(n)])
    xyz[-1, 2] = 1.5  # a pole top
    return PointSet(cam.name, cam.project(xyz), xyz)


def test_pose_is_exact_and_its_covariance_matches_the_scatter():
    cam = stereo_rig(resolution=(1280, 720))[0].with_(dist=[-0.1, 0.04, 0, 0, 0])
    bare = cam.with_(R=np.eye(3), t=np.zeros(3))
    pts = _field_points(cam)
    exact = solve_pose(bare, pts)
    assert rotation_error_deg(exact.camera.R, cam.R) < 1e-6
    assert np.linalg.norm(exact.camera.center - cam.center) < 1e-6
    # 0.3 px noise: the stated covariance (residuals with 2n - 6 dof) against the scatter
    rng = np.random.default_rng(1)
    errs, stated = [], []
    for _ in range(200):
        noisy = PointSet(cam.name, pts.uv + rng.normal(0, 0.3, pts.uv.shape), pts.xyz)
        res = solve_pose(bare, noisy, min_sigma_px=0.0)
        errs.append(res.camera.center - cam.center)
        stated.append(res.std_centre_m)
    ratio = np.std(errs, axis=0) / np.sqrt(np.mean(np.square(stated), axis=0))
    assert np.all((ratio > 0.75) & (ratio < 1.3)), ratio


@pytest.mark.parametrize("case,message", [
    ("three", "at least 4"), ("collinear", "one line"), ("repeated", "same field coordinates")])
def test_bad_point_sets_are_refused(case, message):
    xyz = {"three": [[0, 0, 0], [1, 0, 0], [0, 1, 0]],
           "collinear": [[0, 0, 0], [1, 0, 0], [2, 0, 0], [3, 0, 0], [5, 0, 0]],
           "repeated": [[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0], [1, 1, 0]]}[case]
    uv = np.random.default_rng(0).uniform(0, 500, (len(xyz), 2))
    with pytest.raises(ValueError, match=message):
        check_points(PointSet("c", uv, np.array(xyz, dtype=float), tuple(range(2, 2 + len(xyz)))))


class _M:
    """A 2D measurement (the fields the time-offset estimate reads)."""

    def __init__(self, t, camera, u, v):
        self.t, self.camera, self.u, self.v = t, camera, u, v
        self.major = self.minor = self.angle = float("nan")


def _tracks(rig: Rig, offset: float, noise: float, seed: int) -> list[_M]:
    """Two cameras film one flight at 120 fps, camera 1 started ``offset`` s later."""
    t_a = np.arange(0, 2.2, 1 / 120)
    t_b = offset + t_a
    traj = simulate(REFERENCE_THROW, np.unique(np.concatenate([t_a, t_b[t_b >= 0]])))
    rng = np.random.default_rng(seed)
    out = []
    for cam, times, off in ((rig[0], t_a, 0.0), (rig[1], t_b, offset)):
        times = times[(times >= 0) & (times <= traj.t[-1])]
        xyz = np.column_stack([np.interp(times, traj.t, traj.states[:, i]) for i in range(3)])
        uv = cam.project(xyz) + rng.normal(0, noise, (len(times), 2))
        # what a track run under a rig without offsets reports: t = pts (frame time)
        out += [_M(t - off, cam.name, u, v) for t, (u, v) in zip(times, uv, strict=True)]
    return out


def test_time_offset_is_recovered_with_an_honest_standard_deviation():
    rig = stereo_rig(resolution=(1280, 720))
    z = []
    for seed in range(8):
        true = 0.31 + 0.0113 * seed  # 37-48 frames from the guess 0: the coarse scan finds it
        _, (est,) = estimate_time_offsets(rig, _tracks(rig, true, 0.15, seed))
        assert est.std < 5e-4
        assert abs(est.time_offset - true) < 4 * est.std
        z.append((est.time_offset - true) / est.std)
    # 8 seeds: the RMS of z is within 0.55-1.45 for an exact standard deviation (95 %)
    assert 0.5 < float(np.sqrt(np.mean(np.square(z)))) < 1.6


def test_a_pose_error_is_covered_by_the_stated_uncertainty():
    rig = stereo_rig(resolution=(1280, 720))
    meas = _tracks(rig, 0.0123, 0.1, 0)
    cov = np.diag([3e-4**2] * 3 + [3e-3**2] * 3)  # ~0.02 deg, 3 mm: what the markers give
    # a pose 1 sigma off in the direction the offset is most sensitive to
    wrong = rig[1].with_(R=cv2.Rodrigues(rig[1].rvec + np.array([3e-4, 3e-4, -2e-4]))[0])
    off = Rig((rig[0], wrong))
    _, (bare,) = estimate_time_offsets(off, meas)
    _, (est,) = estimate_time_offsets(off, meas, pose_cov={"cam0": cov, "cam1": cov})
    assert est.time_offset == bare.time_offset  # the covariances change the error bar only
    assert abs(bare.time_offset - 0.0123) > 4 * bare.std  # the detections alone: overconfident
    assert abs(est.time_offset - 0.0123) < 3 * est.std
    assert est.std_poses > est.std_data


def test_atomic_output_files_write_all_or_nothing(tmp_path):
    a, b = tmp_path / "a.json", tmp_path / "b.json"
    a.write_text("old")
    with pytest.raises(RuntimeError), atomic_output_files(a, b) as (ta, tb):
        ta.write_text("new")
        raise RuntimeError("boom")
    assert a.read_text() == "old" and not b.exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.json"]
    with atomic_output_files(a, b) as (ta, tb):
        ta.write_text("new")
        tb.write_text("B")
    assert a.read_text() == "new" and b.read_text() == "B"


def _synthetic_views(cam: Camera, board: Board, n: int, noise: float, seed: int):
    """Board views of ``cam`` (projected corners plus noise) at random held poses."""
    from tracking.calibrate import BoardView

    rng = np.random.default_rng(seed)
    views = []
    while len(views) < n:
        tilt = rng.uniform(0, 0.8) * np.array([math.cos(a := rng.uniform(0, 6.3)), math.sin(a), 0])
        R = cv2.Rodrigues(tilt)[0]
        t = np.array([rng.uniform(-0.25, 0.25), rng.uniform(-0.15, 0.15), rng.uniform(0.6, 1.0)])
        uv = cam.project(board.corners @ R.T + t - R @ board.corners.mean(axis=0))
        if np.all(np.isfinite(uv)) and np.all(cam.in_view(uv, margin=2)):
            views.append(BoardView(frame=len(views), t=0.0, ids=np.arange(board.n_corners),
                                   uv=uv + rng.normal(0, noise, uv.shape), edge_width=2.0))
    return views


def test_covariance_is_opencvs_and_the_fisheye_start_reaches_the_same_lens():
    from tracking.calibrate.covariance import intrinsic_covariance
    from tracking.calibrate.intrinsics import _calibrate

    board = Board.parse("checkerboard:9x6:0.04")
    cam = _camera((1280, 720))
    views = _synthetic_views(cam, board, 20, 0.1, 0)
    K, dist, rms, _ = _calibrate(views, board, cam.image_size, k3=False, fisheye=False)
    fitted = cam.with_(K=K, dist=dist)
    cov = intrinsic_covariance(fitted, board, views, free=[True] * 8 + [False])
    obj = [board.corners.astype(np.float32)] * len(views)
    img = [v.uv.astype(np.float32) for v in views]
    std_cv = cv2.calibrateCameraExtended(obj, img, cam.image_size, None, None, flags=cv2.CALIB_FIX_K3)[5]
    assert np.allclose(np.sqrt(np.diag(cov))[:8], std_cv.ravel()[:8], rtol=0.02)
    z = (np.array([K[0, 0], K[0, 2], K[1, 2]]) - cam.K.ravel()[[0, 2, 5]]) / np.sqrt(np.diag(cov)[[0, 2, 3]])
    assert np.all(np.abs(z) < 4)
    assert rms == pytest.approx(0.1 * math.sqrt(2), rel=0.15)  # the corner noise, per point
    # the fisheye start ends on the rig's model fitted to the same views (k3 free there)
    Kf, distf, _, extra = _calibrate(views, board, cam.image_size, k3=False, fisheye=True)
    assert abs(Kf[0, 0] / cam.K[0, 0] - 1) < 0.005 and extra["conversion_max_px"] < 5.0
