"""The ``field`` scene against independent measurements of its own decoded frames.

Each effect's truth column (``held``, ``occluded``, ``jitter_u/v``, ``gain``) and knob is
checked by measuring the real H.264 frames: colour masks, phase correlation, brightness
ratios, and analytic models (the flicker's exposure-averaging sinc, the swing's release state).
"""

from __future__ import annotations

import csv
import json

import av
import cv2
import numpy as np
import pytest

from dynamics import REFERENCE_THROW
from dynamics.state import STATE_NAMES
from synthetic_video import (
    DISC_COLOURS,
    FieldScene,
    Thrower,
    background_layers,
    contrast,
    luma,
    render_throw,
    single_rig,
)
from synthetic_video.cli import main
from synthetic_video.disc_image import shade
from tracking import Camera, Rig

#: 4.5 m from the first 0.25 s of the reference throw, looking down on the grass.
CLOSE = Camera.look_at("cam0", position=(1.5, 4.0, 2.5), target=(1.5, 0.0, 1.05), hfov_deg=60,
                       image_size=(640, 360), fps=120, exposure=0.004)
#: A person walking +x on y = 0.5 m, between CLOSE and the flight, across the disc at t ~ 0.1 s.
CROSSER = (0.94, 0.5, 1.2, 0.0)
#: No thrower, nobody, no shake, steady light: the static field only.
STILL = FieldScene(thrower=False, people=0, jitter=0, flicker=0, exposure_drift=0, foliage_sway=0)
ORANGE = np.array(DISC_COLOURS["orange"][0])


def decode(path):
    with av.open(str(path)) as c:
        return np.array([f.to_ndarray(format="rgb24") for f in c.decode(video=0)]).astype(np.float64)


def truth(path, camera="cam0"):
    with open(path, newline="") as fh:
        rows = [r for r in csv.DictReader(fh) if r["camera"] == camera]
    return {k: np.array([float(r[k]) for r in rows]) for k in rows[0] if k != "camera"}


def ellipse_mask(shape, tr, k, grow=0.0):
    """Pixels inside the truth ellipse of frame ``k``, its axes changed by ``grow`` px."""
    m = np.zeros(shape[:2], np.uint8)
    axes = (max(tr["minor"][k] + grow, 1.0), max(tr["major"][k] + grow, 1.0))
    cv2.ellipse(m, ((tr["u"][k], tr["v"][k]), axes, tr["angle"][k]), 255, -1)
    return m > 0


def whole_disc_in_view(tr, k, shape, pad=4):
    r = 0.5 * tr["major"][k] + pad
    return r < tr["u"][k] < shape[1] - r and r < tr["v"][k] < shape[0] - r


def disc_shade(tr, k):
    """The painter's brightness factor of the disc body in frame ``k`` (seen by CLOSE)."""
    return shade(CLOSE, np.array([[tr[c][k] for c in STATE_NAMES]]))[0]


def ring_and_inside(shape, tr, k):
    """The ellipse's interior (4 px in) and a ring 3-8 px outside it."""
    ring = ellipse_mask(shape, tr, k, grow=16.0) & ~ellipse_mask(shape, tr, k, grow=6.0)
    return ellipse_mask(shape, tr, k, grow=-4.0), ring


def is_skin(f):
    """Skin-coloured pixels (the figures' RGB 205, 150, 120 under any light gain)."""
    r = np.maximum(f[..., 0], 1.0)
    g, b = f[..., 1] / r, f[..., 2] / r
    return (g > 0.62) & (g < 0.85) & (b > 0.45) & (b < 0.75) & (f[..., 0] > 80)


@pytest.fixture(scope="module")
def main_scene(tmp_path_factory):
    """Thrower, a person crossing in front of the disc, flicker, drift, jitter; sharp, no noise."""
    look = FieldScene(hold=0.3, people=[CROSSER], flicker=0.3, exposure_drift=0.05, jitter=0.6,
                      foliage_sway=0.2)
    res = render_throw(REFERENCE_THROW, Rig((CLOSE,)), tmp_path_factory.mktemp("main") / "r",
                       duration=0.25, noise=0.0, blur=False, scene="field", field=look, write_rrd=False)
    return res, decode(res.videos["cam0"]), truth(res.truth_csv)


@pytest.fixture(scope="module")
def shaken(tmp_path_factory):
    """The static field with camera shake (and drift, sway, noise), rendered twice, and with seed 1."""
    look = STILL.with_(jitter=0.8, exposure_drift=0.05, foliage_sway=0.3)
    rig = single_rig(resolution=(480, 270), fps=120)
    d = tmp_path_factory.mktemp("shaken")
    out = {}
    for name, seed, lk, noise in (("a", 0, look, 2.0), ("again", 0, look, 2.0), ("seed1", 1, look, 2.0),
                                  ("swaying", 0, STILL.with_(foliage_sway=0.3), 0.0)):
        res = render_throw(REFERENCE_THROW, rig, d / name, duration=0.3, noise=noise, seed=seed,
                           scene="field", field=lk, write_rrd=False)
        out[name] = (decode(res.videos["cam0"]), truth(res.truth_csv))
    out["rig"] = rig
    return out


# ---- the thrower ------------------------------------------------------------------------------
def test_held_disc_moves_smoothly_into_the_release_state(main_scene):
    res, _, tr = main_scene
    t = tr["t"]
    assert res.hold == 0.3 and t[0] == pytest.approx(-0.3) and len(t) == round(0.55 * 120)
    assert json.loads((res.out / "rig.json").read_text())["cameras"][0]["time_offset"] == pytest.approx(-0.3)
    held = tr["held"] == 1
    assert np.array_equal(held, t < 0)
    pos = np.column_stack([tr["x"], tr["y"], tr["z"]])
    vel = np.column_stack([tr["vx"], tr["vy"], tr["vz"]])
    # the stated velocity is the derivative of the stated path, also across the release
    fd = np.gradient(pos, t, axis=0)
    speed = np.linalg.norm(vel, axis=1)
    assert np.all(np.linalg.norm(fd - vel, axis=1)[1:-1] < 0.06 * speed.max())
    # the held path, extrapolated to t = 0 from its last 4 frames, reaches the throw's state
    s0 = REFERENCE_THROW.to_array()
    last = np.flatnonzero(held)[-4:]
    for cols, want, tol in ((pos, s0[0:3], 0.003), (vel, s0[3:6], 0.02 * np.linalg.norm(s0[3:6]))):
        at0 = [np.polyval(np.polyfit(t[last], cols[last, i], 2), 0.0) for i in range(3)]
        assert np.linalg.norm(np.subtract(at0, want)) < tol
    assert speed[0] < 0.05 * speed.max()  # still in the wind-up at the start of the clip
    assert np.all(np.diff(speed[held]) >= -1e-9)  # the swing only speeds up
    # the held disc keeps the release attitude and does not spin
    assert np.ptp(tr["phi"][held]) == 0 and np.ptp(tr["theta"][held]) == 0
    assert np.all(tr["dgamma"][held] == 0)


def test_held_disc_sits_in_the_thrower_hand(main_scene):
    """Skin (the hand) touches the disc in every held frame; after release it does not."""
    _, frames, tr = main_scene
    skin = is_skin(frames)
    yy, xx = np.indices(frames.shape[1:3])
    near = []
    for k in range(len(frames)):
        r = np.hypot(xx - tr["u"][k], yy - tr["v"][k])
        near.append(int((skin[k] & (r < 0.5 * tr["major"][k] + 4)).sum()))
    near = np.array(near)
    held = tr["held"] == 1
    flying = (tr["t"] > 0.13) & (tr["occluded"] == 0)  # the hand has followed through
    assert held.sum() >= 30 and flying.sum() >= 8
    assert np.all(near[held] >= 50), near[held]  # the hand: ~110 px at this range
    assert np.all(near[flying] <= 5), near[flying]  # at most a few skin-like rim pixels


def test_occluded_matches_the_hidden_share_of_the_disc(main_scene):
    """``occluded`` against the share of the ellipse's interior that is not disc-coloured."""
    _, frames, tr = main_scene
    checked = []
    for k in range(len(frames)):
        if tr["minor"][k] < 7 or not whole_disc_in_view(tr, k, frames.shape[1:3]):
            continue
        inside = ellipse_mask(frames.shape[1:3], tr, k, grow=-3.0)
        colour = np.minimum(ORANGE * disc_shade(tr, k) * tr["gain"][k], 255)
        disc_like = np.linalg.norm(frames[k][inside] - colour, axis=1) < 45
        hidden = 1.0 - disc_like.mean()
        checked.append((tr["occluded"][k], hidden))
    occ, hidden = np.array(checked).T
    assert len(occ) >= 25
    assert occ.max() > 0.8 and np.sum((occ > 0.1) & (occ < 0.7)) >= 4  # hidden by hand and by person
    assert np.all(np.abs(hidden - occ) < 0.1), np.column_stack([occ, hidden])


def test_forehand_body_is_between_camera_and_wind_up():
    """Seen from +y, a forehand thrower's pivot is on the camera's side of the disc."""
    back, fore = (Thrower(REFERENCE_THROW.to_array(), style=s) for s in ("backhand", "forehand"))
    assert back.c[1] < 0 < fore.c[1]
    assert np.allclose(back.states([0.0])[0], fore.states([0.0])[0])


# ---- camera, light, colour --------------------------------------------------------------------
def test_brightness_follows_the_light_gain(main_scene):
    """Median pixel ratio of each frame to the first equals the truth's gain ratio."""
    _, frames, tr = main_scene
    ref = frames[0].mean(axis=2)
    ok = (ref > 20) & (ref < 190)
    ratio = np.array([np.median(f.mean(axis=2)[ok] / ref[ok]) for f in frames])
    gain = tr["gain"] / tr["gain"][0]
    assert np.ptp(gain) > 0.3  # 30 % flicker at 100 Hz light aliased at 120 fps
    assert np.all(np.abs(ratio / gain - 1) < 0.02)


def test_flicker_is_averaged_over_each_rows_exposure(tmp_path):
    """120 Hz light, 5 ms exposure, 8 ms rolling shutter: amplitude m sinc(2 f e), row timing."""
    rig = single_rig(resolution=(320, 180), fps=100, exposure=0.005)
    look = STILL.with_(mains_hz=60.0)
    kw = dict(duration=0.3, noise=0.0, scene="field", rolling_shutter=0.008, crf=0, write_rrd=False)
    lit = decode(render_throw(REFERENCE_THROW, rig, tmp_path / "f", field=look.with_(flicker=0.4), **kw)
                 .videos["cam0"]).mean(axis=3)
    steady = decode(render_throw(REFERENCE_THROW, rig, tmp_path / "s", field=look, **kw)
                    .videos["cam0"]).mean(axis=3)
    times, ratios = [], []
    for k in range(len(lit)):
        for r0 in range(0, 180, 8):
            a, b = lit[k, r0:r0 + 8], steady[k, r0:r0 + 8]
            ok = (b > 15) & (b < 160)
            if ok.sum() > 50:
                ratios.append(a[ok].sum() / b[ok].sum())
                times.append(k / 100 + 0.008 * ((r0 + 3.5) / 179 - 0.5))
    t, y = np.array(times), np.array(ratios) - 1
    w = 2 * np.pi * 120.0
    basis = np.column_stack([np.ones_like(t), np.cos(w * t), np.sin(w * t)])
    coef, *_ = np.linalg.lstsq(basis, y, rcond=None)
    # the light's modulation 0.4, averaged over 5 ms of a 120 Hz cosine: sin(pi x) / (pi x), x = 0.6
    expected = 0.4 * np.sin(np.pi * 0.6) / (np.pi * 0.6)
    assert np.hypot(*coef[1:]) == pytest.approx(expected, rel=0.04)
    assert np.std(y - basis @ coef) < 0.005  # each band of rows at its own time


def test_phase_correlation_recovers_the_jitter(shaken):
    frames, tr = shaken["a"]
    gray = [cv2.cvtColor(f.astype(np.float32), cv2.COLOR_RGB2GRAY) for f in frames]
    win = cv2.createHanningWindow(gray[0].shape[::-1], cv2.CV_32F)
    shift = np.array([cv2.phaseCorrelate(gray[0], g, win)[0] for g in gray])
    true = np.column_stack([tr["jitter_u"] - tr["jitter_u"][0], tr["jitter_v"] - tr["jitter_v"][0]])
    assert np.ptp(true, axis=0).min() > 1.0  # the camera does shake
    err = shift - true
    assert np.abs(err).max() < 0.25 and np.sqrt((err**2).mean()) < 0.1


def test_same_seed_same_frames_another_seed_differs(shaken):
    (a, ta), (b, tb), (c, tc) = shaken["a"], shaken["again"], shaken["seed1"]
    assert np.array_equal(a, b) and all(np.array_equal(ta[k], tb[k]) for k in ta)
    assert np.abs(a - c).mean() > 2.0
    assert not np.allclose(ta["jitter_u"], tc["jitter_u"])


def test_orange_disc_is_close_to_the_grass_in_luma_far_in_colour(main_scene):
    """The disc's measured contrast against its surroundings is the requested colour's."""
    _, frames, tr = main_scene
    n = 0
    for k in range(len(frames)):
        free = tr["t"][k] > 0.13 and tr["occluded"][k] == 0  # away from the thrower and the crosser
        if not free or not whole_disc_in_view(tr, k, frames.shape[1:3], pad=10):
            continue
        inner, ring = ring_and_inside(frames.shape[1:3], tr, k)
        disc, around = frames[k][inner].mean(axis=0), frames[k][ring].mean(axis=0)
        want = contrast(ORANGE * disc_shade(tr, k) * tr["gain"][k], around)
        got = contrast(disc, around)
        assert got[0] == pytest.approx(want[0], abs=5.0) and got[1] == pytest.approx(want[1], abs=12.0)
        assert abs(got[0]) < 20 and got[1] / tr["gain"][k] > 100  # luma ~ grass, colour far from it
        n += 1
    assert n >= 5
    grass = np.array((72.0, 118.0, 48.0))
    lum, dist = contrast(ORANGE * 0.96, grass)
    assert 10 <= lum <= 15 and dist > 100 and luma(ORANGE) > luma(grass)


def test_disc_against_the_sky_is_darker_than_it(tmp_path):
    """A phone-height camera: the rising disc leaves the grass for the sky, far darker than it."""
    low = Camera.look_at("cam0", position=(1.0, 3.0, 1.1), target=(1.0, 0.0, 1.4), hfov_deg=60,
                         image_size=(640, 360), fps=120, exposure=0.004)
    throw = [0.0, 0.0, 0.75, 10.0, 0.0, 3.0, 0.7, -0.1, 0.0, 0.0, 0.0, 50.0]  # banked, rising
    res = render_throw(throw, Rig((low,)), tmp_path / "r", duration=0.3, noise=0.0, blur=False,
                       scene="field", field=STILL.with_(tree_cover=0.0), write_rrd=False)
    frames, tr = decode(res.videos["cam0"]), truth(res.truth_csv)
    seen = {"grass": [], "sky": []}
    for k in range(len(frames)):
        if not whole_disc_in_view(tr, k, frames.shape[1:3], pad=10):
            continue
        inner, ring = ring_and_inside(frames.shape[1:3], tr, k)
        around = frames[k][ring]
        blue = around[:, 2] > around[:, 1]
        where = "sky" if blue.all() else "grass" if not blue.any() else None
        if where:
            seen[where].append(contrast(frames[k][inner].mean(axis=0), around.mean(axis=0)))
    assert len(seen["grass"]) >= 3 and len(seen["sky"]) >= 3
    assert all(abs(lum) < 25 and dist > 100 for lum, dist in seen["grass"])
    assert all(lum < -50 and dist > 100 for lum, dist in seen["sky"])


def test_foliage_sways_and_the_grass_stays(shaken):
    """Only the tree line (and the disc) changes between frames of a still camera."""
    frames, tr = shaken["swaying"]
    cam = shaken["rig"]["cam0"]
    _, trees, _ = background_layers(cam, seed=0, look=STILL.look())
    edge = trees & ~cv2.erode(trees.astype(np.uint8), np.ones((3, 3), np.uint8)).astype(bool)
    ground = np.zeros_like(trees)
    ground[int(trees.nonzero()[0].max()) + 20:] = True  # below the codec blocks at the tree line
    for k in (12, 24, 35):
        diff = np.abs(frames[k] - frames[0]).max(axis=2)
        away = ground & (np.hypot(*np.subtract(np.indices(trees.shape)[::-1],
                                               np.array([tr["u"][k], tr["v"][k]])[:, None, None])) > 40)
        away &= np.hypot(*np.subtract(np.indices(trees.shape)[::-1],
                                      np.array([tr["u"][0], tr["v"][0]])[:, None, None])) > 40
        assert diff[edge].mean() > 4.0 * max(diff[away].mean(), 0.25)
        assert np.percentile(diff[away], 99.9) <= 4


# ---- the command --------------------------------------------------------------------------------
def test_render_throw_field_stereo_with_a_bitrate_cap(tmp_path):
    """``render-throw --scene field``: stereo truth, the hold in rig.json, a capped bitrate."""
    args = ["--resolution", "320x180", "--fps", "30", "--duration", "0.6", "--hold", "0.2", "--quiet",
            "--scene", "field", "--people", "1", "--seed", "4"]
    assert main(["--out", str(tmp_path / "capped"), *args, "--bitrate", "60"]) == 0
    assert main(["--out", str(tmp_path / "free"), *args]) == 0
    rig = json.loads((tmp_path / "capped" / "rig.json").read_text())
    assert [c["time_offset"] for c in rig["cameras"]] == pytest.approx([-0.2, -0.2])
    cams = [truth(tmp_path / "capped" / "truth.csv", c) for c in ("cam0", "cam1")]
    for tr in cams:
        assert len(tr["t"]) == 24 and tr["t"][0] == pytest.approx(-0.2)
        assert np.array_equal(tr["held"] == 1, tr["t"] < 0)
    assert not np.allclose(cams[0]["jitter_u"], cams[1]["jitter_u"])  # a tripod each
    assert np.array_equal(cams[0]["x"], cams[1]["x"])  # one disc
    for cam in ("cam0", "cam1"):
        capped, free = ((tmp_path / d / f"{cam}.mp4").stat().st_size * 8 / 1000 for d in ("capped", "free"))
        assert capped < 60 * (0.8 + 0.5) + 12  # kbit: 0.8 s of clip, the 0.5 s buffer, the MP4 boxes
        assert free > 2 * capped


@pytest.mark.parametrize(("args", "message"), [
    (["--jitter", "1"], "--jitter need --scene field"),
    (["--no-thrower", "--people", "2"], "--people, --no-thrower need --scene field"),
    (["--scene", "field", "--disc-colour", "pink"], "--disc-colour must be"),
    (["--scene", "field", "--flicker", "2"], "flicker must be in [0, 1]"),
    (["--scene", "field", "--bitrate", "0"], "bitrate must be > 0"),
    (["--camera-height", "0"], "camera height must be in"),
])
def test_bad_field_options_give_one_line_errors(tmp_path, capsys, args, message):
    out = tmp_path / "out"
    code = main(["--out", str(out), "--resolution", "160x96", "--duration", "0.1", "--quiet", *args])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and err[0].startswith("error: ") and message in err[0], err
    assert not out.exists()
