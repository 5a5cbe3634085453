"""Rendered footage against its own ground truth: real H.264 files through PyAV and OpenCV."""

from __future__ import annotations

import csv
import tracemalloc

import av
import cv2
import numpy as np
import pytest
from rrdcheck import assert_rrd_verifies

from dynamics import REFERENCE_THROW, Disc, simulate
from dynamics.recording import (
    TRUTH,
    TRUTH_DISC,
    camera_overlay_path,
    camera_path,
    camera_video_path,
    quantity_plot_path,
    trajectory_line_path,
)
from synthetic_video import TRUTH_COLUMNS, render_background, render_throw, single_rig
from synthetic_video.disc_image import pixel_truth, rim_points
from synthetic_video.rrd import TRUTH_OVERLAY, rrd_contents
from tracking import Camera, Rig, load_rig

FPS = 120.0
#: A close camera (4.5 m) that sees the first 0.25 s of the reference throw, disc ~36 px wide.
CLOSE = Camera.look_at("cam0", position=(1.5, 4.0, 2.5), target=(1.5, 0.0, 1.05), hfov_deg=60,
                       image_size=(640, 360), fps=FPS, exposure=0.004)


def read_truth(path):
    with open(path, newline="") as fh:
        rows = list(csv.DictReader(fh))
    return rows


def decode_rgb(path):
    with av.open(str(path)) as c:
        return [f.to_ndarray(format="rgb24") for f in c.decode(video=0)]


def blob_centroid(rgb, threshold=205.0):
    """Intensity-weighted centroid (u, v) of the brightest blob: luma above ``threshold``."""
    g = rgb.astype(np.float64) @ [0.299, 0.587, 0.114]
    peak = np.unravel_index(np.argmax(g), g.shape)
    _, labels = cv2.connectedComponents((g > threshold).astype(np.uint8))
    mask = cv2.dilate((labels == labels[peak]).astype(np.uint8), np.ones((5, 5), np.uint8)) > 0
    w = np.clip(g - threshold, 0, None) * mask
    yy, xx = np.indices(g.shape)
    return np.array([(w * xx).sum() / w.sum(), (w * yy).sum() / w.sum()]), w


@pytest.fixture(scope="module")
def sharp(tmp_path_factory):
    out = tmp_path_factory.mktemp("sharp") / "render"
    return render_throw(REFERENCE_THROW, Rig((CLOSE,)), out, duration=0.25, blur=False, noise=0.0)


@pytest.fixture(scope="module")
def blurred(tmp_path_factory):
    out = tmp_path_factory.mktemp("blur") / "render"
    return render_throw(REFERENCE_THROW, Rig((CLOSE,)), out, duration=0.25, blur=True, noise=2.0)


@pytest.fixture(scope="module")
def blurred_clean(tmp_path_factory):
    out = tmp_path_factory.mktemp("blurclean") / "render"
    return render_throw(REFERENCE_THROW, Rig((CLOSE,)), out, duration=0.25, blur=True, noise=0.0,
                        write_rrd=False)


def test_output_folder_contents(sharp):
    names = sorted(p.name for p in sharp.out.iterdir())
    assert names == ["cam0.mp4", "render.rrd", "rig.json", "truth.csv"]
    rig = load_rig(sharp.out / "rig.json")
    assert rig.video_path("cam0") == sharp.out.resolve() / "cam0.mp4"
    np.testing.assert_allclose(rig["cam0"].K, CLOSE.K)
    assert not list(sharp.out.parent.glob(".*tmp*"))


def test_decoded_video_has_frames_size_and_timestamps(sharp):
    n = 30  # 0.25 s at 120 fps
    with av.open(str(sharp.videos["cam0"])) as c:
        s = c.streams.video[0]
        assert s.codec_context.name == "h264"
        frames = list(c.decode(s))
    assert len(frames) == n
    assert {(f.width, f.height) for f in frames} == {(640, 360)}
    np.testing.assert_allclose([float(f.pts * f.time_base) for f in frames], np.arange(n) / FPS, atol=1e-9)
    cap = cv2.VideoCapture(str(sharp.videos["cam0"]))
    assert cap.get(cv2.CAP_PROP_FRAME_WIDTH) == 640 and cap.get(cv2.CAP_PROP_FRAME_HEIGHT) == 360
    msec = []
    while True:
        ok, _ = cap.read()
        if not ok:
            break
        msec.append(cap.get(cv2.CAP_PROP_POS_MSEC))
    cap.release()
    assert len(msec) == n
    np.testing.assert_allclose(msec, np.arange(n) / FPS * 1000, atol=1e-3)


@pytest.mark.parametrize("fps, duration, offset",
                         [(1.0, 3.0, 0.0), (1000.0, 0.012, 0.0), (29.97, 0.2, 0.0137)])
def test_any_frame_rate_samples_the_flight_at_its_own_timestamps(tmp_path, fps, duration, offset):
    cam = Camera.look_at("c", position=(1.5, 4.0, 2.5), target=(1.5, 0.0, 1.05), hfov_deg=60,
                         image_size=(160, 96), fps=fps, exposure=min(0.002, 1 / fps), time_offset=offset)
    res = render_throw(REFERENCE_THROW, Rig((cam,)), tmp_path / "o", duration=duration, write_rrd=False)
    n = round(duration * fps)
    rows = read_truth(res.truth_csv)
    t = np.array([float(r["t"]) for r in rows])
    np.testing.assert_allclose(t, offset + np.arange(n) / fps, atol=1e-9)
    # the states are the dynamics at exactly those times (one continuous trajectory)
    ref = simulate(REFERENCE_THROW, np.concatenate([[0.0], t[t > 0]] if offset > 0 else [t]))
    states = np.array([[float(r[c]) for c in TRUTH_COLUMNS[3:15]] for r in rows])
    k = min(len(ref), n)
    np.testing.assert_allclose(states[:k], ref.states[-k:] if offset > 0 else ref.states[:k],
                               rtol=1e-7, atol=1e-7)
    with av.open(str(res.videos["c"])) as c:
        frames = list(c.decode(video=0))
    assert len(frames) == n
    np.testing.assert_allclose([float(f.pts * f.time_base) for f in frames], np.arange(n) / fps, atol=1e-6)


def test_centroid_without_blur_or_noise_is_within_half_a_pixel(sharp):
    rows = read_truth(sharp.truth_csv)
    errs = []
    for row, rgb in zip(rows, decode_rgb(sharp.videos["cam0"]), strict=True):
        if row["visible"] == "1" and 25 < float(row["u"]) < 615:
            c, _ = blob_centroid(rgb)
            errs.append(np.hypot(*(c - [float(row["u"]), float(row["v"])])))
    assert len(errs) >= 20
    assert max(errs) < 0.5


def test_centroid_with_blur_and_noise_is_within_1p5_pixels(blurred):
    assert blurred.blur_samples["cam0"] > 2  # the disc moves several px per 4 ms exposure
    rows = read_truth(blurred.truth_csv)
    errs = []
    for row, rgb in zip(rows, decode_rgb(blurred.videos["cam0"]), strict=True):
        if row["visible"] == "1" and 25 < float(row["u"]) < 615:
            c, _ = blob_centroid(rgb)
            errs.append(np.hypot(*(c - [float(row["u"]), float(row["v"])])))
    assert len(errs) >= 20
    assert max(errs) < 1.5


def _u_variance(rgb, bg, centre):
    """Variance along u of the red the disc adds to the background (> 0 on body and rim)."""
    u0, v0 = (int(round(c)) for c in centre)
    win = (slice(v0 - 10, v0 + 11), slice(u0 - 26, u0 + 27))  # the blob and its smear, tight
    w = rgb[win][..., 0].astype(float) - bg[win][..., 0].astype(float)
    xx = np.indices(w.shape)[1]
    mu = (w * xx).sum() / w.sum()
    return (w * (xx - mu) ** 2).sum() / w.sum()


def test_blur_smears_the_disc_along_its_motion(sharp, blurred_clean):
    """Averaging over the exposure convolves the disc with a box: u-variance grows by smear^2 / 12."""
    rows = read_truth(sharp.truth_csv)
    bg = render_background(CLOSE, seed=0)
    fa, fb = decode_rgb(sharp.videos["cam0"]), decode_rgb(blurred_clean.videos["cam0"])
    extra, expect = [], []
    for k in range(8, 22):
        du = (float(rows[k + 1]["u"]) - float(rows[k - 1]["u"])) / 2  # px per frame
        smear = abs(du) * FPS * CLOSE.exposure  # px moved while the shutter is open
        centre = (float(rows[k]["u"]), float(rows[k]["v"]))
        extra.append(_u_variance(fb[k], bg, centre) - _u_variance(fa[k], bg, centre))
        expect.append(smear**2 / 12)
    assert min(expect) > 1.5  # > 4 px of motion per exposure
    # exact for a linear pipeline (no noise: it would clip at the bright body); 4:2:0 chroma
    # (red mixes in half-resolution Cr) and CRF 18 perturb it; the painter alone is tested below
    assert 0.6 * np.mean(expect) < np.mean(extra) < 1.8 * np.mean(expect)


def test_blur_painter_averages_over_the_exposure():
    """Before encoding, the painted blur adds exactly the sample spread's variance along u."""
    from synthetic_video import DiscPainter
    from synthetic_video.timing import subframe_offsets

    bg = render_background(CLOSE, seed=0)
    painter = DiscPainter(CLOSE, Disc().diameter)
    t = 15 / FPS
    offsets = subframe_offsets(CLOSE.exposure, 19)
    samples = simulate(REFERENCE_THROW, np.concatenate([[0.0], t + offsets])).states[1:]
    sharp = simulate(REFERENCE_THROW, [0.0, t]).states[1:]
    images = []
    for states in (sharp, samples):
        img = bg.copy()
        (x0, y0, x1, y1), pix = painter.paint(bg, states)
        img[y0:y1, x0:x1] = pix
        images.append(img)
    centre = CLOSE.project(sharp[:, :3])[0]
    extra = _u_variance(images[1], bg, centre) - _u_variance(images[0], bg, centre)
    spread = CLOSE.project(samples[:, :3])[:, 0].var()
    assert spread > 1.5
    assert extra == pytest.approx(spread, rel=0.15)


@pytest.mark.parametrize("seed", range(5))
def test_truth_ellipse_axis_ratio_is_cos_of_tilt(seed):
    """A disc at the image centre, 10 m away: minor / major = |cos(normal, line of sight)|."""
    rng = np.random.default_rng(seed)
    state = np.zeros(12)
    state[:3] = rng.uniform(-5, 5, 3)
    state[6], state[7] = rng.uniform(-1.2, 1.2, 2)
    view = rng.normal(size=3)
    view /= np.linalg.norm(view)
    cam = Camera.look_at("c", position=state[:3] + 10 * view, target=state[:3], hfov_deg=30,
                         image_size=(640, 480), up=(0.3, -0.2, 1.0))
    truth = pixel_truth(cam, state[None], Disc().diameter)
    phi, theta = state[6], state[7]
    normal = np.array([np.sin(theta), -np.sin(phi) * np.cos(theta), np.cos(phi) * np.cos(theta)])
    assert truth["minor"][0] / truth["major"][0] == pytest.approx(abs(normal @ view), abs=2e-3)
    # and the major axis is the disc diameter seen from 10 m
    assert truth["major"][0] == pytest.approx(cam.K[0, 0] * Disc().diameter / 10, rel=2e-3)


def test_truth_ellipse_follows_fitellipse_conventions(sharp):
    rows = read_truth(sharp.truth_csv)
    d = Disc().diameter
    for r in rows[::5]:
        s = np.array([[float(r[c]) for c in TRUTH_COLUMNS[3:15]]])
        rim = CLOSE.project(rim_points(s, d)[0]).astype(np.float32)
        (_, _), (w, h), ang = cv2.fitEllipse(rim)
        if w > h:  # fitEllipse may report the major axis first; normalise to (minor, major)
            w, h, ang = h, w, ang - 90
        assert w == pytest.approx(float(r["minor"]), abs=0.02)
        assert h == pytest.approx(float(r["major"]), abs=0.02)
        assert (ang - float(r["angle"]) + 90) % 180 - 90 == pytest.approx(0, abs=0.05)


def test_image_ellipse_matches_truth(sharp):
    """The bright body in the decoded frame has the truth's axis ratio and orientation."""
    rows = read_truth(sharp.truth_csv)
    for row, rgb in list(zip(rows, decode_rgb(sharp.videos["cam0"]), strict=True))[5:25:5]:
        c, w = blob_centroid(rgb)
        yy, xx = np.indices(w.shape)
        cov = np.cov(np.vstack([xx.ravel(), yy.ravel()]), aweights=w.ravel())
        ev, vec = np.linalg.eigh(cov)
        ratio = np.sqrt(ev[0] / ev[1])
        assert ratio == pytest.approx(float(row["minor"]) / float(row["major"]), abs=0.05)
        minor_dir = np.degrees(np.arctan2(vec[1, 0], vec[0, 0])) % 180
        assert (minor_dir - float(row["angle"]) + 90) % 180 - 90 == pytest.approx(0, abs=4)


def test_disc_rests_on_the_ground_after_landing(tmp_path):
    cam = Camera.look_at("c", position=(14, 6, 2.5), target=(14, -1.7, 0), hfov_deg=50,
                         image_size=(160, 96), fps=30, exposure=0.002)
    res = render_throw(REFERENCE_THROW, Rig((cam,)), tmp_path / "o", duration=3.0, write_rrd=False)
    rows = read_truth(res.truth_csv)
    after = [r for r in rows if float(r["t"]) > res.landing_time]
    assert 2.1 < res.landing_time < 2.25 and len(after) >= 20
    xy = {(r["x"], r["y"]) for r in after}
    assert len(xy) == 1  # it stays put
    for r in after:
        assert float(r["z"]) == 0 and float(r["vx"]) == 0 and float(r["theta"]) == 0
        assert r["visible"] == "1"


def test_rolling_shutter_delays_the_disc_by_its_row(tmp_path):
    rs = 0.006
    res = render_throw(REFERENCE_THROW, Rig((CLOSE,)), tmp_path / "o", duration=0.1, blur=False,
                       noise=0.0, rolling_shutter=rs, write_rrd=False)
    rows = read_truth(res.truth_csv)
    for k, row in enumerate(rows):
        expect = k / FPS + rs * (float(row["v"]) / (CLOSE.height - 1) - 0.5)
        assert float(row["t"]) == pytest.approx(expect, abs=2e-6)
    c, _ = blob_centroid(decode_rgb(res.videos["cam0"])[6])
    assert np.hypot(*(c - [float(rows[6]["u"]), float(rows[6]["v"])])) < 0.5


def test_render_rrd_verifies_and_holds_the_expected_entities(sharp):
    assert_rrd_verifies(sharp.rrd)
    got = rrd_contents(sharp.rrd)
    expect = {
        camera_path("cam0"): {"Transform3D:translation", "Transform3D:mat3x3", "Pinhole:image_from_camera"},
        camera_video_path("cam0"): {"AssetVideo:blob", "VideoFrameReference:timestamp"},
        camera_overlay_path("cam0", TRUTH_OVERLAY): {"Points2D:positions"},
        trajectory_line_path(TRUTH): {"LineStrips3D:strips"},
        TRUTH_DISC: {"Transform3D:translation", "Transform3D:quaternion"},
        quantity_plot_path("z", TRUTH): {"Scalars:scalars"},
    }
    for entity, columns in expect.items():
        assert columns <= got.get(entity, set()), entity
    assert any(k.startswith("view/") for k in got)  # a blueprint is stored


def test_disc_never_in_view_warns_and_still_writes_truth(tmp_path):
    away = Camera.look_at("c", position=(0, 0, 2), target=(-10, 0, 2), hfov_deg=40,
                          image_size=(160, 96), fps=30)
    with pytest.warns(UserWarning, match="never enters any camera's view"):
        res = render_throw(REFERENCE_THROW, Rig((away,)), tmp_path / "o", duration=0.5, write_rrd=False)
    rows = read_truth(res.truth_csv)
    assert len(rows) == 15 and all(r["visible"] == "0" for r in rows)


def test_refuses_non_empty_output_and_overwrites_on_request(tmp_path):
    out = tmp_path / "o"
    out.mkdir()
    (out / "keep.txt").write_text("mine")
    rig = single_rig(resolution=(160, 96), fps=30)
    with pytest.raises(ValueError, match="not empty"):
        render_throw(REFERENCE_THROW, rig, out, duration=0.1)
    assert (out / "keep.txt").read_text() == "mine"
    render_throw(REFERENCE_THROW, rig, out, duration=0.1, overwrite=True, write_rrd=False)
    assert not (out / "keep.txt").exists() and (out / "cam0.mp4").is_file()


def test_failure_mid_render_leaves_nothing_behind(tmp_path, monkeypatch):
    from synthetic_video import encode

    real = encode.VideoWriter.write

    def failing(self, rgb):
        if self.count == 3:
            raise RuntimeError("disk full")
        real(self, rgb)

    monkeypatch.setattr(encode.VideoWriter, "write", failing)
    with pytest.raises(RuntimeError, match="disk full"):
        render_throw(REFERENCE_THROW, single_rig(resolution=(160, 96), fps=30), tmp_path / "o", duration=0.5)
    assert list(tmp_path.iterdir()) == []


def test_distractors_walk(tmp_path):
    rig = single_rig(resolution=(320, 180), fps=10)
    a = render_throw(REFERENCE_THROW, rig, tmp_path / "a", duration=1.0, noise=0, blur=False,
                     write_rrd=False)
    b = render_throw(REFERENCE_THROW, rig, tmp_path / "b", duration=1.0, noise=0, blur=False,
                     distractors=3, write_rrd=False)
    fa, fb = decode_rgb(a.videos["cam0"]), decode_rgb(b.videos["cam0"])
    diff = [np.abs(x.astype(int) - y.astype(int)).sum(axis=2) > 40 for x, y in zip(fa, fb, strict=True)]
    assert all(d.sum() > 20 for d in diff)  # people are drawn in every frame
    first, last = (np.flatnonzero(d.any(axis=0)) for d in (diff[0], diff[-1]))
    assert set(first) != set(last)  # ...and they move


def test_memory_does_not_grow_with_duration(tmp_path):
    rig = single_rig(resolution=(320, 180), fps=120)
    peaks = []
    for i, duration in enumerate((0.25, 1.0)):
        tracemalloc.start()
        render_throw(REFERENCE_THROW, rig, tmp_path / f"m{i}", duration=duration, write_rrd=False)
        peaks.append(tracemalloc.get_traced_memory()[1])
        tracemalloc.stop()
    assert peaks[1] < 1.15 * peaks[0] + 1e6  # 4x the frames, (almost) the same peak


def test_a_trajectory_renders_like_its_throw(tmp_path, sharp):
    """A precomputed Trajectory (500 Hz, spline-interpolated) gives the throw's own truth."""
    traj = simulate(REFERENCE_THROW, np.arange(0, 0.4, 0.002))
    res = render_throw(traj, Rig((CLOSE,)), tmp_path / "o", duration=0.25, blur=False, noise=0.0,
                       write_rrd=False)
    a, b = read_truth(sharp.truth_csv), read_truth(res.truth_csv)
    for ra, rb in zip(a, b, strict=True):
        for col in ("x", "y", "z", "theta"):
            assert float(rb[col]) == pytest.approx(float(ra[col]), abs=1e-7)
        for col in ("u", "v"):
            assert float(rb[col]) == pytest.approx(float(ra[col]), abs=1e-3)
