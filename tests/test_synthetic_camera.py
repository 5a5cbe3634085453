"""The camera model, rig files and standard rigs used by the renderer (tracking.camera / rig)."""

from __future__ import annotations

import json
import math

import cv2
import numpy as np
import pytest

from dynamics import REFERENCE_THROW, simulate
from synthetic_video import RIG_NAMES, single_rig, standard_rig, stereo_rig
from synthetic_video.rigs import rig_angle_deg
from tracking import Camera, Rig, load_rig, save_rig
from tracking.rrlog import to_rerun_pixels


def _rot(axis, angle):
    return cv2.Rodrigues(np.asarray(axis, float) / np.linalg.norm(axis) * angle)[0]


@pytest.fixture
def camera():
    K = [[1500.0, 0.0, 640.5], [0.0, 1490.0, 359.25], [0.0, 0.0, 1.0]]
    return Camera(name="c", image_size=(1280, 720), K=K, dist=[0.08, -0.02, 0.001, -0.002, 0.004],
                  R=_rot([0.3, -1.0, 0.2], 0.7), t=[0.4, -0.3, 6.0], fps=240.0, exposure=0.001)


def test_projection_matches_hand_computation(camera):
    X = np.array([[0.5, -0.2, 1.1], [-1.0, 0.7, 0.3], [2.0, 1.0, -0.5]])
    uv = camera.project(X)
    k1, k2, p1, p2, k3 = camera.dist
    for x_world, (u, v) in zip(X, uv, strict=True):
        xc = camera.R @ x_world + camera.t  # x_cam = R x_world + t
        a, b = xc[0] / xc[2], xc[1] / xc[2]
        r2 = a * a + b * b
        radial = 1 + k1 * r2 + k2 * r2**2 + k3 * r2**3
        ad = a * radial + 2 * p1 * a * b + p2 * (r2 + 2 * a * a)
        bd = b * radial + p1 * (r2 + 2 * b * b) + 2 * p2 * a * b
        assert u == pytest.approx(camera.K[0, 0] * ad + camera.K[0, 2], abs=1e-9)
        assert v == pytest.approx(camera.K[1, 1] * bd + camera.K[1, 2], abs=1e-9)


def test_points_behind_camera_are_nan(camera):
    behind = camera.center - 2.0 * camera.R[2]  # 2 m behind the optical centre
    assert np.all(np.isnan(camera.project(behind[None])))


def test_solvepnp_recovers_pose():
    cam = stereo_rig(resolution=(1280, 720))[1]
    rng = np.random.default_rng(3)
    X = np.column_stack([rng.uniform(0, 14, 20), rng.uniform(-3, 1, 20), rng.uniform(0, 3, 20)])
    uv = cam.project(X)
    ok, rvec, tvec = cv2.solvePnP(X, uv, cam.K, cam.dist, flags=cv2.SOLVEPNP_ITERATIVE)
    assert ok
    np.testing.assert_allclose(cv2.Rodrigues(rvec)[0], cam.R, atol=1e-7)
    np.testing.assert_allclose(tvec.ravel(), cam.t, atol=1e-6)


def test_look_at_centres_the_target_and_keeps_up_up():
    cam = Camera.look_at("c", position=(1, 8, 3), target=(5, 0, 1), hfov_deg=70, image_size=(800, 600))
    np.testing.assert_allclose(cam.project([(5, 0, 1)])[0], [399.5, 299.5], atol=1e-9)
    lo, hi = cam.project([(5, 0, 1), (5, 0, 2)])
    assert hi[1] < lo[1]  # world up is image up (v decreases)
    assert cam.K[0, 0] == pytest.approx(400 / math.tan(math.radians(35)))


def test_rig_json_round_trip(tmp_path):
    rig = Rig(tuple(c.with_(video=f"{c.name}.mp4", time_offset=0.01 * i)
                    for i, c in enumerate(stereo_rig(fps=240, resolution=(640, 360)))))
    save_rig(rig, tmp_path / "rig.json")
    back = load_rig(tmp_path / "rig.json")
    assert back.names == rig.names
    for a, b in zip(rig, back, strict=True):
        for f in ("K", "dist", "R", "t"):
            np.testing.assert_array_equal(getattr(a, f), getattr(b, f))
        assert (a.image_size, a.fps, a.exposure, a.time_offset, a.video) == \
            (b.image_size, b.fps, b.exposure, b.time_offset, b.video)
    assert back.video_path("cam1") == tmp_path.resolve() / "cam1.mp4"


def _bad(tmp_path, mutate):
    d = single_rig(resolution=(640, 360)).to_dict()
    mutate(d["cameras"][0])
    p = tmp_path / "bad.json"
    p.write_text(json.dumps(d))
    return p


@pytest.mark.parametrize("mutate, message", [
    (lambda c: c.pop("K"), "missing field(s) K"),
    (lambda c: c.__setitem__("R", [[1, 0, 0], [0, 1, 0.2], [0, 0, 1]]), "R must be a rotation"),
    (lambda c: c.__setitem__("K", [[1, 0, 0], [0, 1, 0]]), "K must have shape (3, 3)"),
    (lambda c: c.__setitem__("t", [1, 2]), "t must have shape (3,)"),
    (lambda c: c.__setitem__("dist", [0, 0, 0]), "dist must have 5 values"),
    (lambda c: c.__setitem__("fps", 0), "fps must be > 0"),
])
def test_bad_rig_json_is_refused(tmp_path, mutate, message):
    with pytest.raises(ValueError, match=None) as err:
        load_rig(_bad(tmp_path, mutate))
    assert message in str(err.value)


def test_rig_file_that_is_not_json(tmp_path):
    p = tmp_path / "r.json"
    p.write_text("{cameras: nope")
    with pytest.raises(ValueError, match="not valid JSON"):
        load_rig(p)


def test_standard_rigs_frame_the_reference_throw():
    traj = simulate(REFERENCE_THROW, np.linspace(0, 2.16, 60))
    for name in RIG_NAMES:
        rig = standard_rig(name, resolution=(1920, 1080))
        for cam in rig:
            uv = cam.project(traj.positions)
            assert cam.in_view(uv, margin=20).all(), (name, cam.name)
            rng = np.linalg.norm(traj.positions - cam.center, axis=1)
            assert 7 < rng.min() and rng.max() < 18
    assert len(stereo_rig()) == 2 and len(single_rig()) == 1
    assert rig_angle_deg(stereo_rig(), (7, -0.85, 1.0)) > 60  # wide baseline angle


def test_unknown_rig_name_lists_the_names():
    with pytest.raises(ValueError, match="single, stereo"):
        standard_rig("triple")


def test_standard_rig_options():
    rig = stereo_rig(fps=1000, resolution=(640, 360))
    assert all(c.fps == 1000 and c.image_size == (640, 360) and c.exposure == pytest.approx(0.001)
               for c in rig)
    with pytest.raises(ValueError, match="even"):
        single_rig(resolution=(641, 360))


def test_rerun_pixels_are_half_a_pixel_shifted():
    np.testing.assert_array_equal(to_rerun_pixels([[0, 0], [10.25, 3]]), [[0.5, 0.5], [10.75, 3.5]])
