"""The background model's per-pixel median, and the back end's warm-up thread."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from synthetic_video import single_rig, stereo_rig
from tracking.background import BackgroundModel, median_image, order_statistics
from tracking.pipeline import smooth_measurements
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
