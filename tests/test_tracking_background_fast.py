"""The compiled per-pixel kernels of the background (tracking/background_fast.py) and the
coarse labelling in the foreground's bounding box equal their numpy / OpenCV references to
the bit: the tracker's results do not depend on which path ran."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from tracking.background import BackgroundModel
from tracking.background_fast import median, pairwise_sum, select
from tracking.candidates import components
from tracking.registration import _smooth

H, W = 96, 128


def test_pairwise_sum_is_numpys_sum():
    # numpy's pairwise order (8 accumulators, blocks of 128, halves a multiple of 8 long)
    rng = np.random.default_rng(0)
    for n in [*range(0, 300), 1023, 4097, 8191, 8192, 8193, 12960, 50001]:
        a = rng.standard_normal(n) * 10.0 ** rng.uniform(-3, 6, n)
        assert pairwise_sum(a, 0, n) == np.sum(a), n
    a = rng.standard_normal(1000)
    assert pairwise_sum(a, 37, 500) == np.sum(a[37:537])
    # and not a plain running sum (which differs in the last bits)
    run = 0.0
    for x in a:
        run += x
    assert np.sum(a) != run


def test_median_and_select_are_numpys_order_statistics():
    # np.median's value (the mean of the two middle values in the array's float type) and
    # np.partition's k-th value, on float32 and float64 vectors with and without ties
    rng = np.random.default_rng(1)
    for t in range(400):
        n = int(rng.integers(1, 2000))
        x = rng.normal(0, 1, n) * 10.0 ** rng.uniform(-3, 3)
        x = (np.round(x) if t % 4 == 0 else x).astype(np.float32 if t % 2 else np.float64)
        if t % 7 == 0:
            x[: n // 2 + 1] = x[0]  # most values equal (a uniform disc's core, a still frame's gain)
        assert median(x) == float(np.median(x)), (t, n)
        k = int(rng.integers(0, n))
        s = x.copy()
        v = select(s, k)
        assert v == np.partition(x, k)[k] and np.all(s[:k] <= v) and np.all(s[k + 1:] >= v)
        assert np.array_equal(np.sort(s), np.sort(x))  # a permutation of the values


def _scene(seed: int, shift: tuple[float, float], gain: float):
    """A textured colour background of 7 samples, and a frame of it shifted by ``shift`` px
    with a gain, a bright disc, a dark one, a coloured one and a shadow (luma darker by 0.7
    with the background's chroma scaled alike)."""
    rng = np.random.default_rng(seed)
    yy, xx = np.mgrid[0:H, 0:W].astype(np.float64)

    def texture(x, y, k):
        return 110 + 40 * np.sin(x / (5.0 + k) + k) * np.cos(y / (7.0 - k) - k)

    def planes(dx, dy):
        luma = texture(xx - dx, yy - dy, 0)
        uv = [128 + 0.5 * (texture(xx[::2, ::2] - dx, yy[::2, ::2] - dy, k) - 110) for k in (1, 2)]
        return luma, uv

    samples, chroma = [], []
    for _ in range(7):
        luma, uv = planes(0.0, 0.0)
        samples.append((luma + rng.normal(0, 1.5, luma.shape)).round().clip(0, 255).astype(np.uint8))
        chroma.append([(c + rng.normal(0, 1.0, c.shape)).round().clip(0, 255).astype(np.uint8)
                       for c in uv])
    luma, (u, v) = planes(*shift)
    luma = gain * luma
    for cu, cv, r, dl in [(30.4, 40.2, 6.0, 70.0), (80.7, 30.1, 5.0, -60.0)]:
        luma = np.where((xx - cu) ** 2 + (yy - cv) ** 2 < r * r, luma + dl, luma)
    disc = (xx[::2, ::2] - 100.3) ** 2 + (yy[::2, ::2] - 70.6) ** 2 < 36.0
    u = np.where(disc, u + 45.0, u)
    shade = (xx > 40) & (xx < 70) & (yy > 60) & (yy < 85)
    luma = np.where(shade, 0.7 * luma, luma)
    sh2 = shade[::2, ::2]
    u, v = (np.where(sh2, 128 + 0.7 * (c - 128), c) for c in (u, v))
    frame = (luma + rng.normal(0, 1.5, luma.shape)).round().clip(0, 255).astype(np.uint8)
    cframe = np.stack([c.round().clip(0, 255).astype(np.uint8) for c in (u, v)])
    return BackgroundModel(samples, chroma=chroma, low_scale=2), frame, cframe


@pytest.mark.parametrize("seed, shift, gain", [(1, (0.0, 0.0), 1.0), (2, (1.3, -0.8), 1.04),
                                               (3, (-0.9, 0.6), 0.97)])
def test_compiled_patch_and_registration_equal_the_numpy_reference(seed, shift, gain):
    bg, frame, chroma = _scene(seed, shift, gain)
    fg = bg.compare(frame, chroma)
    low = cv2.resize(cv2.resize(frame, (W // 2, H // 2), interpolation=cv2.INTER_AREA),
                     (W // 2, H // 2), interpolation=cv2.INTER_AREA)
    assert bg._shift(low, fg.gain) == bg._shift(low, fg.gain, compiled=False)
    # the shift's standard error (the camera's axes) from the compiled sums, to the bit
    reg = bg._registration
    fp = _smooth(low).ravel().take(reg._lk_flat)
    b, gx, gy = reg._lk_points[2:]
    r = fp - fg.gain * b
    still = np.abs(r) < 2 * bg.low_thr_y
    args = (r, fg.gain * gx, fg.gain * gy, still, bg.low_thr_y)
    sd = reg._shift_sd(*args)
    assert sd.tobytes() == reg._shift_sd(*args, compiled=False).tobytes() and np.all(np.isfinite(sd))
    if shift != (0.0, 0.0):  # the frames are registered (the compiled sums took part)
        assert fg.registered and fg.shift == pytest.approx(shift, abs=0.35)
    kinds = 0
    for box in [(0, 0, W, H), (20, 28, 44, 52), (90, 60, 112, 82), (38, 58, 74, 88), (5, 7, 9, 30)]:
        for s in (1.0, 0.6, 0.35):
            a = fg.patch(box, sensitivity=s)
            b = fg.patch(box, sensitivity=s, compiled=False)
            for k in ("diff", "luma", "colour", "frame"):
                x, y = getattr(a, k), getattr(b, k)
                assert x.dtype == y.dtype and x.shape == y.shape, k
                np.testing.assert_array_equal(x, y, err_msg=f"{k} {box} {s}")
            kinds |= 1 * bool(a.luma.any()) | 2 * bool((a.colour > a.luma).any())
    assert kinds == 3  # luma foreground and colour-only foreground were both compared
    mask = fg.coarse_mask()
    fg._mask = None  # the frame keeps its mask: compute the reference's afresh
    np.testing.assert_array_equal(mask, fg.coarse_mask(compiled=False))
    assert 0 < mask.mean() < 0.5
    # the shadow test takes part: the shaded rectangle is not foreground at full sensitivity
    shaded = fg.patch((44, 62, 66, 83)).luma
    assert shaded.mean() < 0.05


def test_components_in_the_foreground_box_equal_the_whole_images():
    rng = np.random.default_rng(4)
    for _ in range(60):
        m = np.zeros((135, 240), np.uint8)
        for _ in range(rng.integers(0, 10)):
            y, x = rng.integers(0, 135), rng.integers(0, 240)
            m[y:y + rng.integers(1, 25), x:x + rng.integers(1, 30)] = 1
        m &= (rng.random(m.shape) < 0.85).astype(np.uint8)
        n, _, stats, cents = cv2.connectedComponentsWithStats(m, connectivity=8)
        n2, stats2, cents2 = components(m)
        assert n2 == n
        # the same components (their labels' order may differ), to the last bit
        assert sorted(zip(stats[1:].tolist(), cents[1:].tolist(), strict=True)) == sorted(
            zip(stats2[1:].tolist(), cents2[1:].tolist(), strict=True))
