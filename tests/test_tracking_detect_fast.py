"""The compiled kernels of a blob's measurement (tracking/detect_fast.py) equal their numpy
references to the bit, on blobs of each kind (outlined by luma, by colour with luma close to
the background's, keyed, blurred with a rim of another colour) and the key's coverage: the
tracker's results do not depend on which path ran."""

from __future__ import annotations

import numpy as np
import pytest

import tracking.detect as D
from tracking import detect_fast
from tracking.background import BackgroundModel
from tracking.background_fast import pairwise_sum

H, W = 96, 160


def test_pairwise_sum_is_numpys_float32_sum():
    # float32 added in float32 (as numpy does; a float64 sum rounded once differs)
    rng = np.random.default_rng(4)
    wide = 0
    for n in [*range(0, 270), 1000, 4097, 9001]:
        a = (rng.standard_normal(n) * 10.0 ** rng.uniform(-2, 4, n)).astype(np.float32)
        assert pairwise_sum(a, 0, n) == np.sum(a), n
        wide += np.float32(np.sum(a.astype(np.float64))) != np.sum(a)
    assert wide > 50


def _scene(seed: int):
    """A textured colour background of 7 samples and a frame with blobs of each kind: a bright
    disc, a dark blurred one with a bright rim, a disc of another colour whose luma is the
    background's, a half-coloured one (luma contrast on one half only), a thin streak."""
    rng = np.random.default_rng(seed)
    yy, xx = np.mgrid[0:H, 0:W].astype(np.float64)
    cy, cx = yy[::2, ::2], xx[::2, ::2]

    def texture(x, y, k):
        return 110 + 30 * np.sin(x / (6.0 + k) + k) * np.cos(y / (8.0 - k) - k)

    luma0 = texture(xx, yy, 0)
    uv0 = [128 + 0.5 * (texture(cx, cy, k) - 110) for k in (1, 2)]
    samples, chroma = [], []
    for _ in range(7):
        samples.append((luma0 + rng.normal(0, 1.5, luma0.shape)).round().clip(0, 255).astype(np.uint8))
        chroma.append([(c + rng.normal(0, 1.0, c.shape)).round().clip(0, 255).astype(np.uint8)
                       for c in uv0])
    luma, (u, v) = luma0.copy(), [c.copy() for c in uv0]

    def disc(x, y, r):  # anti-aliased disc of radius r (full-resolution px) at (x0, y0)
        return np.clip(r + 0.5 - np.hypot(x - x0, y - y0), 0.0, 1.0)

    x0, y0 = 20.3 + rng.uniform(-1, 1), 22.6 + rng.uniform(-1, 1)
    luma += 70.0 * disc(xx, yy, 7.0)  # bright, outlined by luma
    x0, y0 = 55.7 + rng.uniform(-1, 1), 25.2
    a = disc(xx, yy, 9.0)
    luma += -55.0 * a + 40.0 * (a > 0) * (np.hypot(xx - x0, yy - y0) > 7.0)  # dark body, bright rim
    luma = (luma + np.roll(luma, 1, axis=1) + np.roll(luma, 2, axis=1)) / 3.0  # blurred along u
    x0, y0 = 100.4 + rng.uniform(-1, 1), 30.8
    u += 45.0 * disc(cx, cy, 8.0)  # colour only (its luma the background's)
    v -= 25.0 * disc(cx, cy, 8.0)
    x0, y0 = 30.2, 70.5 + rng.uniform(-1, 1)
    a = disc(xx, yy, 8.0)
    luma += 35.0 * a * (xx < x0)  # luma contrast on its left half only, colour on all of it
    u += 40.0 * disc(cx, cy, 8.0)
    luma[66:69, 80:120] += 50.0  # a thin streak (no core)
    x0, y0 = 140.6, 70.3
    u -= 40.0 * disc(cx, cy, 9.0)  # the keyed disc
    frame = (luma + rng.normal(0, 1.5, luma.shape)).round().clip(0, 255).astype(np.uint8)
    cframe = np.stack([c.round().clip(0, 255).astype(np.uint8) for c in (u, v)])
    bg = BackgroundModel(samples, chroma=chroma, low_scale=2)
    key = (float(luma0[70, 140]), float(uv0[0][35, 70]) - 40.0, float(uv0[1][35, 70]), 30.0)
    return bg.compare(frame, cframe), key


@pytest.mark.parametrize("seed", [1, 2])
def test_compiled_blob_measurement_equals_the_numpy_reference(seed, monkeypatch):
    fg, key = _scene(seed)
    seen = {"coverages": 0, "luma_only": 0, "projected": 0, "even_core": 0, "colours": 0,
            "mix": 0, "mixed": 0}
    kernel, colours, mix = detect_fast.coverages, detect_fast.blob_colours, D.mix_coverage

    def coverages(diff, frame, filled, core, zone, labels, ref_dn, alpha_max):
        alpha, linear = kernel(diff, frame, filled, core, zone, labels, ref_dn, alpha_max)
        # each coverage equals its numpy reference, every bit of every pixel
        assert alpha.tobytes() == D._local_coverage(diff, filled, core, zone, labels).tobytes()
        assert linear.tobytes() == D._linear_coverage(diff, frame, filled, core, zone).tobytes()
        seen["coverages"] += 1
        seen["luma_only"] += diff.shape[2] == 1
        seen["even_core"] += int(np.count_nonzero(core)) % 2 == 0
        seen["projected"] += diff.shape[2] == 3 and bool(np.any(zone & (np.abs(diff[..., 0]) <= ref_dn)))
        return alpha, linear

    def blob_colours(diff, frame, inside):
        contrast, colour, key = colours(diff, frame, inside)
        d_in = diff[inside]
        assert contrast == np.mean(np.sqrt(np.einsum("ij,ij->i", d_in, d_in)))
        assert colour.tobytes() == frame[inside].mean(axis=0).tobytes()
        if diff.shape[2] == 3:
            assert key.tobytes() == D._key_colour(d_in, frame[inside]).tobytes()
        else:
            assert key.size == 0
        seen["colours"] += 1
        return contrast, colour, key

    def mix_coverage(frame, back, key, *, thr_y, compiled=True):
        cover = mix(frame, back, key, thr_y=thr_y, compiled=compiled)
        # the key's coverage (the keyed outline, a keyed blob's rim zone), every bit
        assert cover.tobytes() == mix(frame, back, key, thr_y=thr_y, compiled=False).tobytes()
        seen["mix"] += compiled
        seen["mixed"] += int(np.count_nonzero((cover > 0) & (cover < 1)))
        return cover

    monkeypatch.setattr(detect_fast, "coverages", coverages)
    monkeypatch.setattr(D, "mix_coverage", mix_coverage)
    monkeypatch.setattr(detect_fast, "blob_colours", blob_colours)
    blobs = 0
    calls = [dict(box=(0, 0, W, H)), dict(box=(0, 0, W, H), split=True, sensitivity=0.7),
             dict(box=(8, 8, 45, 40)), dict(box=(38, 8, 80, 45)), dict(box=(85, 15, 118, 48)),
             dict(box=(125, 55, 158, 88), key=key)]
    for kw in calls:
        got = D.measure_blobs(fg, **kw)
        ref = D.measure_blobs(fg, **kw, compiled=False)
        assert repr(got) == repr(ref)  # every field of every blob, to the last digit
        blobs += len(got)
    assert blobs >= 10 and any(b.keyed for b in D.measure_blobs(fg, **calls[-1]))
    # every kind of blob took part: luma-only, the colour projection, an even core (median
    # of two values), and the key colour of luma-outlined blobs
    assert seen["coverages"] >= 8 and seen["luma_only"] >= 2 and seen["projected"] >= 2
    assert seen["even_core"] >= 1 and seen["colours"] >= 10
    # the key's coverage ran on the keyed box and on a keyed blob's rim, with partial mixes
    assert seen["mix"] >= 2 and seen["mixed"] >= 100
