"""Tracking with a rig that is wrong: the noise model stays physical, sigma carries the rig error
the data show (or one the user states), and ``track.json`` warns.

Every truth here is the rendered flight (:class:`synthetic_video.timing.FlightSampler`, the
trajectory the renderer films) or the geometry of the true rig, never the tracker's output. The
clips are re-tracked from their detections with deliberately wrong rigs (detection does not
depend on the rig), ``t`` recomputed from the frame index and each camera's ``time_offset``.
The wrong rigs and the figures are those of ``scripts/rig_errors.py`` (the table of
``docs/rig_errors.md``), imported from it.
"""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import cv2
import numpy as np
import pytest

from dynamics import REFERENCE_THROW
from dynamics.userwarnings import print_warnings, warning
from synthetic_video import render_throw, stereo_rig
from tracking import Camera, Rig, Track, check_rig, load_rig, save_rig, track
from tracking.back_end import make_smoother
from tracking.checks import NEES_RATIO_MAX, raw_consistency, track_warnings
from tracking.cli import main
from tracking.noise_fit import bounds, fit_noise, parameter_names, rig_sigma_from_residuals
from tracking.rig import distortion_fold_px
from tracking.smoother import NoiseModel, TrackSmoother
from tracking.triangulate import Observation

_spec = importlib.util.spec_from_file_location(
    "rig_errors", Path(__file__).resolve().parents[1] / "scripts" / "rig_errors.py")
rig_errors = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(rig_errors)
TRUTH = rig_errors.TRUTH  # the rendered flight at any time
FPS = 120.0
rotated = rig_errors.turned  # (camera, degrees, own axis 0 tilt / 1 pan / 2 roll)


def normalised(tr: Track) -> tuple[np.ndarray, np.ndarray]:
    """Normalised errors of the smoothed track and of the raw points against the true flight."""
    z = (TRUTH.positions(tr.t) - tr.positions) / tr.sigma
    zr = (TRUTH.positions(tr.raw_t) - tr.raw_positions) / tr.raw_sigma
    return z, zr


def rms(x: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.square(x))))


def smoothed_vs_raw(tr: Track) -> float:
    """Largest distance of the smoothed track from a raw point, per axis, in units of
    ``sqrt(raw var + smoothed var)`` (both at that time)."""
    return rig_errors.figures(tr)["raw_3"]


def codes(tr: Track) -> list[str]:
    return [w["code"] for w in tr.warnings]


def assert_no_silent_bound(tr: Track) -> None:
    """Every noise parameter that sits on the edge of its physical range (other than tau, a
    vanishing correlated error or the rig error's own edges, which are bounds by design) is
    named in a ``noise_at_bound`` warning."""
    n = tr.summary["noise"]
    at = tr.summary["consistency"]["noise_at_bounds"]
    named = {b["parameter"] for w in tr.warnings if w["code"] == "noise_at_bound" for b in w["parameters"]}
    assert {b["parameter"] for b in at} <= named
    from tracking import noise_fit as nf

    values = {"sigma_px": (n["sigma_px"], nf.SIGMA_PX_RANGE), "q": (n["q_jerk_m2_s5"], nf.Q_RANGE)}
    values.update({f"axis_scale.{c}.{a}": (s[a], nf.SCALE_RANGE) for c, s in n["axis_scale"].items()
                   for a in "uv" if (c, a) != (next(iter(n["axis_scale"])), "u")})
    for name, (v, (lo, hi)) in values.items():
        if not lo * 1.01 < v < hi / 1.01:
            assert name in named, (name, v)


@pytest.fixture(scope="module")
def clip(tmp_path_factory):
    """A 0.5 s stereo clip (640x360, 120 fps, sensor noise and blur) tracked with its own rig,
    and its detections indexed by frame."""
    tmp = tmp_path_factory.mktemp("rigerr")
    render_throw(REFERENCE_THROW, stereo_rig(resolution=(640, 360)), tmp / "clip", duration=0.5,
                 noise=2.0, blur=True, seed=21, write_rrd=False)
    right = track([], rig=tmp / "clip" / "rig.json", out=tmp / "right", recording=False)
    det = rig_errors.frame_detections(tmp / "right" / "measurements.csv", tmp / "frames.csv")
    return load_rig(tmp / "clip" / "rig.json"), right, det


def retrack(clip, cam1: Camera, **kw) -> Track:
    rig, _, det = clip
    return track(detections=det, rig=Rig((rig[0], cam1)), fps=FPS, recording=False, **kw)


def test_right_rig_tracks_without_rig_term_or_warnings(clip):
    rig, right, _ = clip
    assert right.warnings == [] and right.summary["warnings"] == []
    assert right.summary["noise"]["sigma_rig_px"] == 0.0 and right.summary["rig_error"] is None
    test = right.summary["consistency"]["rig_test"]
    assert test["kept"] is False and test["likelihood_ratio"] < test["threshold"]
    z, zr = normalised(right)
    assert 0.7 <= rms(z) <= 1.4 and 0.7 <= rms(zr) <= 1.4, (rms(z), rms(zr))
    assert smoothed_vs_raw(right) <= 3.0
    assert right.summary["consistency"]["raw_points"]["ratio"] < NEES_RATIO_MAX


# one camera turned about the axes whose error crosses the epipolar lines of this sideline rig
# (its baseline is horizontal: a tilt or roll moves cam1's image across them; pan, see below)
@pytest.mark.parametrize("deg, axis", [(0.2, 0), (1.0, 0), (0.5, 2), (1.0, 2)],
                         ids=["tilt0.2", "tilt1", "roll0.5", "roll1"])
def test_a_turned_camera_is_warned_and_carried_into_sigma(clip, deg, axis):
    rig = clip[0]
    tr = retrack(clip, rotated(rig[1], deg, axis))
    z, zr = normalised(tr)
    assert "rig_disagreement" in codes(tr), tr.warnings
    w = next(w for w in tr.warnings if w["code"] == "rig_disagreement")
    assert w["disagreement_px"] > w["detector_px"]
    assert w["sigma_rig_px"] == tr.summary["noise"]["sigma_rig_px"]
    assert rms(z) <= 1.5 and rms(zr) <= 1.5, (rms(z), rms(zr))
    assert smoothed_vs_raw(tr) <= 3.0
    assert_no_silent_bound(tr)


def test_a_wrong_clock_is_measured_warned_and_tracked_with_the_measured_offset(clip):
    """cam1's clock one frame (8.3 ms) late in the rig: its image moves along the flight, across
    the epipolar lines as the disc rises, and ``track`` measures the offset from the detections
    (the render's true offset is 0), warns, re-times cam1 and carries the offset's uncertainty
    into sigma. A quarter frame (2.1 ms) is within the uncertainty at 640x360 (2.5 ms,
    docs/rig_errors.md): kept, not warned, and it gives the same estimate (the estimate does
    not depend on where within a frame the rig's offset puts cam1). The right rig is not
    warned (its track is unchanged: test_right_rig_tracks_without_rig_term_or_warnings)."""
    rig, right, _ = clip
    late = retrack(clip, rig[1].with_(time_offset=1.0 / FPS))
    c = late.summary["consistency"]["time_offset"]["cameras"]["cam1"]
    w = [w for w in late.warnings if w["code"] == "rig_time_offset"]
    assert len(w) == 1 and w[0]["camera"] == "cam1" and "calibrate time-offset" in w[0]["message"]
    assert c["applied"] and abs(c["estimate_s"] - 0.0) <= 3 * c["std_s"], c
    assert abs(c["shift_s"] + 1.0 / FPS) <= 3 * c["std_s"]
    assert late.summary["rig_error"]["stated_from"] == "clock"
    assert late.summary["noise"]["sigma_rig_px"] >= late.summary["rig_error"]["stated_px"] > 0
    z = rig_errors.figures(late)["z"]  # cam1 re-timed: no simultaneous frames, no raw points
    assert z <= 1.5, z
    quarter = retrack(clip, rig[1].with_(time_offset=0.25 / FPS))
    q = quarter.summary["consistency"]["time_offset"]["cameras"]["cam1"]
    assert not q["applied"] and "rig_time_offset" not in codes(quarter)
    assert abs(q["estimate_s"] - c["estimate_s"]) < 1e-5
    r = right.summary["consistency"]["time_offset"]["cameras"]["cam1"]
    assert not r["applied"] and "rig_time_offset" not in codes(right)
    assert abs(r["estimate_s"] - q["estimate_s"]) < 1e-5  # the detections' clock, wherever the rig's


def test_clock_check_on_projected_flights_against_known_offsets():
    """The standard 1080p rig's images of the true flight (0.6 s, 120 fps, pixel noise 0.05 px):
    a rig that puts cam1 a quarter frame late is found out (the offset within 3 sigma of the
    truth, 0), the right rig is not, and a 0.2 deg tilt of cam1 (whose epipolar distances an
    offset of tens of ms would mostly absorb) is not taken for a clock."""
    from tracking.back_end import Measurement
    from tracking.clock import check_clocks

    rig = stereo_rig(resolution=(1920, 1080))
    rng = np.random.default_rng(7)
    frames = np.arange(72)
    meas = [Measurement(t=k / FPS, camera=c.name, frame=int(k), u=u, v=v)
            for c in rig for k, (u, v) in zip(frames, c.project(TRUTH.positions(frames / FPS))
                                               + rng.normal(0.0, 0.05, (72, 2)), strict=True)]

    def check(cam1: Camera):
        late = cam1.time_offset - rig[1].time_offset  # cam1's measurement times under that rig
        m = [Measurement(**{**vars(x), "t": x.t + late}) if x.camera == "cam1" else x for x in meas]
        return check_clocks(m, Rig((rig[0], cam1)))

    quarter = check(rig[1].with_(time_offset=0.25 / FPS))
    c = quarter.cameras["cam1"]
    assert c["applied"] and c["explained"] and abs(c["estimate_s"]) <= 3 * c["std_s"], c
    assert [w["code"] for w in quarter.warnings] == ["rig_time_offset"]
    assert quarter.rig["cam1"].time_offset == pytest.approx(c["estimate_s"])
    moved = [m.t for m in quarter.measurements if m.camera == "cam1"]
    np.testing.assert_allclose(moved, frames / FPS + c["estimate_s"], atol=1e-12)
    assert quarter.clock_px["cam1"] > 0 and quarter.clock_px["cam0"] == 0
    right = check(rig[1])
    assert not right.applied and right.warnings == [] and right.measurements == meas
    tilted = check(rotated(rig[1], 0.2, 0))
    t = tilted.cameras["cam1"]
    assert abs(t["shift_s"]) > 3 * t["std_s"] and not t["explained"] and not tilted.applied


def test_a_stated_rig_error_covers_what_the_data_cannot_show(clip):
    """A pan of cam1 moves its image along the epipolar lines: the cameras still agree (the
    triangulation residuals grow by ~1/30 of the shift), the point moves along cam0's ray by
    decimetres (normalised errors ~9 RMS from the data alone, docs/rig_errors.md). Stated as
    ``rig_error`` (the shift's RMS per coordinate, from the true and the wrong camera), sigma
    covers it."""
    rig = clip[0]
    wrong = rotated(rig[1], 0.5, 1)
    X = TRUTH.positions(np.arange(60) / FPS)
    shift = float(np.sqrt(np.mean((wrong.project(X) - rig[1].project(X)) ** 2)))
    stated = retrack(clip, wrong, rig_error=shift)
    z, zr = normalised(stated)
    assert stated.summary["noise"]["sigma_rig_px"] >= shift
    assert stated.summary["rig_error"]["stated_px"] == shift
    assert rms(z) <= 1.5 and rms(zr) <= 1.5, (rms(z), rms(zr))
    assert smoothed_vs_raw(stated) <= 3.0


def test_distorted_rig_off_by_pixels_35_frames_cli(tmp_path, capsys):
    """The issue's case: 640x480 cameras with strong radial distortion, 35 frames, tracked with a
    calibration from elsewhere (k1 -0.25 for -0.32, cam1 tilted 2 degrees): the cameras disagree
    by pixels. Before, the noise fit collapsed (an axis scale at 2e-7, jerk 6e5, 20 of 70
    detections dropped). The CLI warns in one line, track.json carries it, the files read back."""
    cams = list(rig_errors.distorted_rig())
    render_throw(REFERENCE_THROW, Rig(tuple(cams)), tmp_path / "clip", duration=35 / FPS, noise=2.0,
                 blur=True, seed=31, write_rrd=False)
    other = [c.with_(dist=np.array([-0.25, 0.10, 0.0, 0.0, 0.0])) for c in cams]
    save_rig(Rig((other[0], rotated(other[1], 2.0, 0))), tmp_path / "clip" / "wrong.json")
    clip = tmp_path / "clip"
    rc = main([str(clip / "cam0.mp4"), str(clip / "cam1.mp4"), "--rig", str(clip / "wrong.json"),
               "--out", str(tmp_path / "out"), "--no-rrd"])
    err = capsys.readouterr().err
    assert rc == 0
    lines = [ln for ln in err.splitlines() if ln.startswith("warning: ")]
    assert any("cameras disagree by" in ln and "check the rig" in ln for ln in lines), err
    summary = json.loads((tmp_path / "out" / "track.json").read_text())
    assert [w["message"] for w in summary["warnings"]] == [ln[len("warning: "):] for ln in lines]
    back = Track.from_csv(tmp_path / "out" / "track.csv", tmp_path / "out" / "measurements.csv")
    assert back.warnings == summary["warnings"]
    rig_w = next(w for w in back.warnings if w["code"] == "rig_disagreement")
    assert rig_w["disagreement_px"] > 5.0
    assert summary["dropped_outliers"] == 0
    z = (TRUTH.positions(back.t) - back.positions) / back.sigma
    assert rms(z) <= 1.5, rms(z)
    assert smoothed_vs_raw(back) <= 3.0
    assert_no_silent_bound(back)


def test_short_track_warns_and_stays_honest(tmp_path):
    """24 frames (0.2 s): the noise fit says it has few samples, no parameter sits on a bound
    unnamed, and sigma is not overconfident against the truth."""
    render_throw(REFERENCE_THROW, stereo_rig(resolution=(640, 360)), tmp_path / "clip",
                 duration=24 / FPS, noise=2.0, blur=True, seed=1, write_rrd=False)
    tr = track([], rig=tmp_path / "clip" / "rig.json", recording=False)
    assert len(tr) == 24
    assert "noise_few_samples" in codes(tr)
    assert_no_silent_bound(tr)
    z, _ = normalised(tr)
    assert rms(z) <= 2.0, rms(z)


# ---------------------------------------------------------------- the checks on their own


def test_rig_error_measured_from_the_residuals_is_unbiased():
    """Stereo measurements of a flight with known white detector noise (0.1 px) and a constant
    error per camera coordinate drawn N(0, 2^2) px: the measured rig error's square averages
    2^2 over 60 draws (the cameras' disagreement shows about one combination per draw, so one
    draw's estimate scatters like a chi-square of one or two degrees of freedom; a count of
    redundant values off by one, m - 2 or m - 4 for m - 3, would be 2x off)."""
    rig = stereo_rig(resolution=(640, 360))
    t = np.arange(60) / FPS
    X = TRUTH.positions(t)
    uv = [c.project(X) for c in rig]
    rng = np.random.default_rng(3)
    detector = NoiseModel(0.1, 10.0)
    est = []
    for _ in range(60):
        off = rng.normal(0.0, 2.0, (2, 2))  # (camera, coordinate), the same at every time
        groups = []
        for k, tk in enumerate(t):
            z = [uv[c][k] + off[c] + rng.normal(0.0, 0.1, 2) for c in (0, 1)]
            groups.append([Observation(t=float(tk), camera=c, u=float(z[c][0]), v=float(z[c][1]))
                           for c in (0, 1)])
        sm = TrackSmoother(list(rig), groups, diameter=0.27, use_size=False)
        est.append(rig_sigma_from_residuals(sm, detector, [[True, True]] * len(t)))
    mean_sq = float(np.mean(np.square(est)))
    assert 0.6 * 4.0 <= mean_sq <= 1.5 * 4.0, mean_sq
    # and nothing where the cameras agree
    groups = [[Observation(t=float(tk), camera=c, u=float(uv[c][k][0]), v=float(uv[c][k][1])) for c in (0, 1)]
              for k, tk in enumerate(t)]
    sm = TrackSmoother(list(rig), groups, diameter=0.27, use_size=False)
    assert rig_sigma_from_residuals(sm, detector, [[True, True]] * len(t)) == 0.0


def test_smoothed_track_far_from_its_raw_points_is_flagged(clip):
    """The consistency check against the raw points: the right track passes; the same track
    moved by 4 raw sigma along x does not."""
    rig, _, det = clip
    from tracking.outputs import read_detections

    sm, _ = make_smoother(read_detections(det, rig=rig, fps=FPS), rig)
    fit = fit_noise(sm)
    res = sm.smooth(fit.noise, fit.used)
    assert raw_consistency(res)["ratio"] < NEES_RATIO_MAX
    assert "track_inconsistent" not in [w["code"] for w in track_warnings(sm, fit, res)[0]]
    moved = np.zeros_like(res.states)
    moved[res.raw_group, 0] = 4.0 * np.sqrt(res.raw_cov[:, 0, 0])
    res.states = res.states + moved
    assert raw_consistency(res)["ratio"] > NEES_RATIO_MAX
    assert "track_inconsistent" in [w["code"] for w in track_warnings(sm, fit, res)[0]]


def test_noise_bounds_are_physical_and_named():
    rig = stereo_rig(resolution=(640, 360))
    t = np.arange(30) / FPS
    X = TRUTH.positions(t)
    groups = [[Observation(t=float(tk), camera=c, u=float(rig[c].project(X[k])[0][0]),
                           v=float(rig[c].project(X[k])[0][1])) for c in (0, 1)] for k, tk in enumerate(t)]
    sm = TrackSmoother(list(rig), groups, diameter=0.27, use_size=False)
    noise = NoiseModel(0.1, 10.0, 0.1, 0.02, sigma_rig=1.0, tau_rig=0.1)
    names = parameter_names(sm, noise)
    lo, hi = bounds(sm, noise)
    assert len(names) == len(sm._pack(noise)) == len(lo)
    box = dict(zip(names, zip(np.exp(lo), np.exp(hi), strict=True), strict=True))
    assert box["sigma_px"][0] == pytest.approx(1e-3) and box["q"][1] == pytest.approx(1e5)
    assert box["sigma_bias"][1] == pytest.approx(20.0)
    assert box["tau"][1] == pytest.approx(3 / FPS) and box["tau_rig"][0] == pytest.approx(10 / FPS)
    assert box["sigma_rig"][0] == pytest.approx(1e-3)
    assert np.exp(bounds(sm, noise, rig_floor=2.5)[0][names.index("sigma_rig")]) == pytest.approx(2.5)


# ---------------------------------------------------------------- rig sanity


def test_distortion_fold_radius_against_the_projection():
    """Where the distorted radius stops growing, scanned through cv2.projectPoints."""
    cam = Camera.look_at("c", position=(0, 0, 0), target=(1, 0, 0), hfov_deg=60.0, image_size=(640, 480))
    cam = cam.with_(dist=np.array([-0.4, 0.05, 0.0, 0.0, 0.0]))
    x = np.linspace(0.0, 3.0, 30001)  # normalised radius along the camera's x axis
    pts_cam = np.column_stack([x, np.zeros_like(x), np.ones_like(x)])
    uv, _ = cv2.projectPoints(pts_cam, np.zeros(3), np.zeros(3), cam.K, cam.dist)
    u = uv.reshape(-1, 2)[:, 0] - cam.K[0, 2]
    turn = int(np.argmax(np.diff(u) <= 0))
    assert abs(distortion_fold_px(cam) - u[turn]) < 0.5
    assert distortion_fold_px(cam.with_(dist=np.zeros(5))) == np.inf
    fold = check_rig(Rig((cam,)))
    assert [w["code"] for w in fold] == ["rig_distortion_fold"]  # 0.4 folds at ~0.65 x f
    assert check_rig(Rig((cam.with_(dist=np.array([-0.1, 0.0, 0.0, 0.0, 0.0])),))) == []


@pytest.mark.parametrize("fault, words", [("same_place", "same place"), ("faces_away", "no common point")])
def test_rig_sanity_errors_exit_2_with_one_line(clip, tmp_path, capsys, fault, words):
    rig, _, det = clip
    c0, c1 = rig[0], rig[1]
    if fault == "same_place":
        bad = c1.with_(t=-c1.R @ c0.center)
    else:  # turned half a turn about the vertical: looks away from cam0's view
        R = c1.R @ cv2.Rodrigues(np.array([0.0, 0.0, np.pi]))[0]
        bad = c1.with_(R=R, t=-R @ c1.center)
    save_rig(Rig((c0, bad)), tmp_path / "bad.json")
    rc = main(["--detections", str(det), "--fps", str(FPS), "--rig", str(tmp_path / "bad.json"),
               "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err
    lines = [ln for ln in err.strip().splitlines() if ln.strip()]
    assert rc == 2 and len(lines) == 1 and lines[0].startswith("error: ") and words in lines[0], err
    assert "Traceback" not in err and not (tmp_path / "out").exists()


def test_warning_entries_have_one_form(capsys):
    w = warning("rig_disagreement", "cameras disagree by 16 px RMS: check the rig", value=np.float64(16.0),
                arr=np.arange(2), bad=float("nan"))
    assert w == {"code": "rig_disagreement", "message": "cameras disagree by 16 px RMS: check the rig",
                 "value": 16.0, "arr": [0, 1], "bad": None}
    json.dumps(w)
    for code, message in (("Rig", "x"), ("rig-x", "x"), ("rig_x", ""), ("rig_x", "two\nlines")):
        with pytest.raises(ValueError):
            warning(code, message)
    print_warnings([w, warning("noise_few_samples", "only 12 times")])
    assert capsys.readouterr().err.splitlines() == [
        "warning: cameras disagree by 16 px RMS: check the rig", "warning: only 12 times"]


def test_cameras_that_never_agree_fall_back_to_the_best_one_alone(clip, tmp_path):
    """cam1's detections only before frame 20 and cam0's only from frame 20 (as when one camera
    followed the thrower's arm and never the flight): no time has two views, so the track is
    cam0's alone with depth from its sizes, said in a ``track_one_camera`` warning; cam1's
    detections are written as not used, and the mono track is honest against the flight."""
    import csv

    rig, _, det = clip
    with det.open() as fh:
        rows = list(csv.DictReader(fh))
    keep = [r for r in rows if (r["camera"] == "cam0") == (int(r["frame"]) >= 20)]
    split = tmp_path / "split.csv"
    with split.open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(keep)
    tr = track(detections=split, rig=rig, fps=FPS, recording=False, out=tmp_path / "out")
    assert tr.summary["mode"] == "mono" and tr.summary["cameras_used"] == ["cam0"]
    assert codes(tr)[0] == "track_one_camera" and tr.warnings[0]["camera"] == "cam0"
    with (tmp_path / "out" / "measurements.csv").open() as fh:
        written = list(csv.DictReader(fh))
    assert {r["used"] for r in written if r["camera"] == "cam1"} == {"0"}
    assert sum(r["used"] == "1" for r in written if r["camera"] == "cam0") >= 0.9 * sum(
        r["camera"] == "cam0" for r in keep)
    z, _ = normalised(tr)
    assert tr.t[0] >= 20 / FPS - 1e-9 and 0.3 < rms(z) < 2.0, rms(z)
