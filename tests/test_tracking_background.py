"""The background model's per-pixel median, and the back end's warm-up thread."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from synthetic_video import single_rig, stereo_rig
from tracking.back_end import smooth_measurements
from tracking.background import BackgroundModel
from tracking.order_statistics import median_image, order_statistics
from tracking.warmup import _synthetic_measurements


@pytest.mark.parametrize("n", range(1, 14))
def test_median_network_equals_numpy_partition(n):
    # the min/max sorting network must give exactly numpy's (lower) middle order statistic
    rng = np.random.default_rng(n)
    ims = [rng.integers(0, 256, (23, 41), dtype=np.uint8) for _ in range(n)]
    ims[0][:3] = 255  # ties and extremes
    ims[-1][:2] = 0
    before = [im.copy() for im in ims]
    k = (n - 1) // 2
    np.testing.assert_array_equal(median_image(ims), np.partition(np.stack(ims), k, axis=0)[k])
    # the pruned network gives every asked rank (the model's terciles, or all of them) exactly
    ranks = {k, n // 3, n - 1 - n // 3}, set(range(n))
    for want in ranks:
        got = order_statistics(ims, tuple(want))
        for r in want:
            np.testing.assert_array_equal(got[r], np.sort(np.stack(ims), axis=0)[r])
    assert all(np.array_equal(a, b) for a, b in zip(ims, before, strict=True))  # inputs untouched


def test_background_ignores_a_disc_passing_through():
    # a bright blob present in fewer than half the samples leaves the background unchanged
    rng = np.random.default_rng(0)
    base = rng.integers(40, 110, (60, 80), dtype=np.uint8)
    samples = []
    for k in range(7):
        s = base.copy()
        if k < 3:
            s[10 + 10 * k:18 + 10 * k, 20:30] = 250
        samples.append(s)
    np.testing.assert_array_equal(BackgroundModel(samples).image, base)


def test_median_rejects_mixed_sizes():
    with pytest.raises(ValueError, match="one size"):
        median_image([np.zeros((4, 4), np.uint8), np.zeros((4, 5), np.uint8)])


@pytest.mark.parametrize("make_rig", [single_rig, stereo_rig])
def test_warmup_track_is_in_view_and_smooths(make_rig):
    # the warm-up must run the real back end: its synthetic measurements are in every view and
    # smooth to the straight path they were made from (10 cm steps at 10 ms)
    rig = make_rig()
    meas = _synthetic_measurements(rig)
    for cam in rig:
        uv = np.array([[m.u, m.v] for m in meas if m.camera == cam.name])
        assert len(uv) >= 10 and cam.in_view(uv, margin=5).all()
    res = smooth_measurements(meas, rig)["result"]
    step = np.linalg.norm(np.diff(res.states[:, :3], axis=0), axis=1)
    np.testing.assert_allclose(np.median(step), 0.1, rtol=0.2)


def test_warmup_loads_the_compiled_kernels_once():
    code = (
        "from synthetic_video import stereo_rig\n"
        "from tracking import fast_batch, fast_filter, fast_points\n"
        "from tracking.warmup import start_warmup\n"
        "ks = (fast_batch.forward_many, fast_filter.forward, fast_points.raw_points)\n"
        "assert all(not k.signatures for k in ks)\n"
        "th = start_warmup(stereo_rig()); th.join()\n"
        "assert all(k.signatures for k in ks), [len(k.signatures) for k in ks]\n"
        "assert start_warmup(stereo_rig()) is None\n"
        "print('ok')\n")
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert res.returncode == 0 and res.stdout.strip() == "ok", res.stderr[-2000:]


def test_median_gradient_of_a_box_is_the_whole_images():
    # the registration slack reads the median's gradient box by box: it must be the whole
    # image's Sobel gradient there, at the image's edges and corners too (to OpenCV's float
    # rounding, which differs by an ulp between its vector and scalar loops)
    import cv2

    rng = np.random.default_rng(3)
    samples = [rng.integers(0, 256, (120, 160), dtype=np.uint8) for _ in range(3)]
    bg = BackgroundModel(samples)
    f = bg.image.astype(np.float32)
    full = cv2.magnitude(cv2.Sobel(f, cv2.CV_32F, 1, 0, ksize=3, scale=1 / 8),
                         cv2.Sobel(f, cv2.CV_32F, 0, 1, ksize=3, scale=1 / 8))
    # and that is the central difference smoothed across (an independent reference)
    p = np.pad(f.astype(np.float64), 1, mode="reflect")
    gx = (p[:-2, 2:] - p[:-2, :-2] + 2 * (p[1:-1, 2:] - p[1:-1, :-2]) + p[2:, 2:] - p[2:, :-2]) / 8
    gy = (p[2:, :-2] - p[:-2, :-2] + 2 * (p[2:, 1:-1] - p[:-2, 1:-1]) + p[2:, 2:] - p[:-2, 2:]) / 8
    np.testing.assert_allclose(full, np.hypot(gx, gy), rtol=1e-5, atol=1e-4)
    for rows, cols in [(slice(0, 5), slice(0, 7)), (slice(110, 120), slice(140, 160)),
                       (slice(10, 20), slice(0, 160)), (slice(4, 9), slice(20, 26))]:
        np.testing.assert_allclose(bg.y_grad(rows, cols), full[rows, cols], rtol=3e-7, atol=0)


def test_blob_measured_alike_in_any_box():
    # a blob's sub-pixel measurement reads only its own surroundings: the same in a tight box
    # and in a wide one (a lock's region, a person's component), and on the true centre
    from tracking.detect import measure_blobs

    rng = np.random.default_rng(5)
    base = (90 + 12 * rng.standard_normal((120, 160))).clip(0, 255)
    samples = [(base + rng.normal(0, 1.5, base.shape)).round().clip(0, 255).astype(np.uint8)
               for _ in range(5)]
    yy, xx = np.mgrid[0:120, 0:160]
    cu, cv, r = 71.3, 52.8, 7.0
    cover = np.zeros(base.shape)
    for dy in (np.arange(8) + 0.5) / 8 - 0.5:  # coverage of each pixel, 8 x 8 supersampled
        for dx in (np.arange(8) + 0.5) / 8 - 0.5:
            cover += ((xx + dx - cu) ** 2 + (yy + dy - cv) ** 2 < r * r) / 64
    frame = (samples[2] + 90.0 * cover).round().clip(0, 255).astype(np.uint8)
    fg = BackgroundModel(samples).compare(frame, register=False)
    tight = measure_blobs(fg, (60, 42, 83, 64))
    wide = measure_blobs(fg, (20, 10, 150, 110))
    assert len(tight) == 1 and len(wide) == 1
    a, b = tight[0], wide[0]
    for k in ("u", "v", "major", "minor", "area", "size", "contrast"):
        assert getattr(a, k) == pytest.approx(getattr(b, k), abs=1e-9), k
    assert (a.u, a.v) == pytest.approx((cu, cv), abs=0.05)
    assert a.major == pytest.approx(2 * r, abs=0.2)


def _shaken_field(dv: float, rng: np.random.Generator, *, sway: float = 0.0,
                  person_u: float = 0.0) -> np.ndarray:
    """Luma (384 x 640) of a camera moved by ``dv`` px along v (truth: none along u) looking at
    mowing stripes (they fix v only) and a tree line (rows 60-150: the only texture along u),
    its foliage displaced along u by ``sway`` (0.3 + sin(x / 40.7)) px, fully at the top,
    out of step along the image; a dark person with soft edges at (420, 250), moved by
    ``person_u`` px along u; sensor noise 1.5 DN. Drawn analytically at each pixel."""
    y, x = np.mgrid[0:384, 0:640].astype(np.float64)
    yy = y - dv
    img = 110 + 8 * np.sin(2 * np.pi * yy / 24)
    xs = x - sway * (0.3 + np.sin(2 * np.pi * x / 256)) * np.clip((150 - yy) / 90, 0, 1)
    tree = 12 * np.sin(2 * np.pi * xs / 37) + 8 * np.sin(2 * np.pi * xs / 23 + 1.0)
    img = np.where((yy > 60) & (yy < 150), img + tree, img)
    d = np.hypot((x - 420 - person_u) / 30, (yy - 250) / 70)
    img = img - 60 / (1 + np.exp((d - 1) * 8)) + rng.normal(0, 1.5, img.shape)
    return np.clip(img.round(), 0, 255).astype(np.uint8)


@pytest.mark.parametrize("what", [{"sway": 2.0}, {"person_u": 4.0}])
def test_camera_shift_is_the_cameras_not_the_sway_or_a_person(what):
    """A camera shaken by 0.8 px along v, with the scene's only texture along u swaying (out
    of step along the tree line), or a person's soft outline moving by 4 px: the comparison's
    translation follows them along u (0.3-0.7 px off the camera's motion); the camera's shift
    is the truth, 0 along u (an axis the swaying trees do not fix is not registered; the
    person's surroundings are left out) and 0.8 +- 0.1 px along v."""
    rng = np.random.default_rng(4)
    bg = BackgroundModel([_shaken_field(0.0, rng) for _ in range(7)])
    fg = bg.compare(_shaken_field(0.8, rng, **what))
    assert abs(fg.shift[0]) > 0.25  # what the texture says (the background is compared there)
    assert abs(fg.camera[0]) < 0.1 and abs(fg.camera[1] - 0.8) < 0.1
    still = bg.compare(_shaken_field(0.8, rng))  # nothing moves but the camera: both agree
    assert still.camera == pytest.approx(still.shift, abs=0.02)
    assert abs(still.camera[0]) < 0.1 and abs(still.camera[1] - 0.8) < 0.1
