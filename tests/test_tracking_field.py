"""``track`` on the realistic ``field`` scene (synthetic_video, docs/scenes.md), against truth.

Each clip has a thrower who swings the orange disc (luma ~13 above the grass) for 0.3 s and
releases it, two people crossing between the cameras and the flight, swaying trees, camera
shake (0.4 px rms), auto-exposure drift. Truth is the renderer's ``truth.csv``: the disc's
pixel centre in each frame (shake included: the detector reports centres in the background's
image frame, so the truth compared is ``u - jitter_u, v - jitter_v``), ``held``, ``occluded``
and the 3D state.

What is asserted (figures per clip in docs/detection.md):

* no detection is of something else: every one within max(3 px, half the disc's length) of
  the truth;
* no detection of the disc in the hand, and ``track.json``'s first free-flight frame is after
  the release;
* the share of frames with the disc in view and unoccluded where it is found: the issue's
  95 % per camera (measured 0.96 / 1.00, 0.97 / 1.00 and 0.98: the two frames after the
  release are out of reach next to the thrower's hand);
* stereo: the 3D track's error and honesty against the truth; mono: its error, with no depth
  taken from the outlines of partial (keyed beside the hand) detections.
"""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest

from dynamics import REFERENCE_THROW
from synthetic_video import FieldScene, render_throw, single_rig, stereo_rig
from tracking import Track, track

CLIPS = {  # name: (rig maker, resolution, seed)
    "stereo720": (stereo_rig, (1280, 720), 3),
    "stereo1080": (stereo_rig, (1920, 1080), 8),
    "mono1080": (single_rig, (1920, 1080), 5),
}
HOLD = 0.3  # s of the clip in the thrower's hand (the swing)
RATE_TARGET = 0.95  # the issue's, per camera (docs/detection.md)


@pytest.fixture(scope="module", params=list(CLIPS))
def clip(request, tmp_path_factory):
    make, resolution, seed = CLIPS[request.param]
    tmp = tmp_path_factory.mktemp(request.param)
    render_throw(REFERENCE_THROW, make(resolution=resolution, height=1.2), tmp / "clip",
                 duration=0.5, scene="field", seed=seed, write_rrd=False,
                 field=FieldScene(hold=HOLD))
    tr = track([], rig=tmp / "clip" / "rig.json", out=tmp / "out", recording=False)
    with (tmp / "clip" / "truth.csv").open() as fh:
        truth = list(csv.DictReader(fh))
    with (tmp / "out" / "measurements.csv").open() as fh:
        meas = list(csv.DictReader(fh))
    summary = json.loads((tmp / "out" / "track.json").read_text())
    return request.param, truth, meas, summary, tr, tmp / "out"


def _truth(truth: list[dict]) -> dict[tuple[str, int], dict]:
    return {(r["camera"], int(r["frame"])): r for r in truth}


def test_every_detection_is_the_disc_in_flight(clip):
    """Within 0.05 s of the release the disc still touches the hand that follows it through,
    and the two may be measured as one blob: there the bound is the disc's whole length (the
    blob is the disc's, not something else's); afterwards half its length."""
    name, truth, meas, summary, _, _ = clip
    T = _truth(truth)
    assert meas
    for m in meas:
        r = T[(m["camera"], int(m["frame"]))]
        err = np.hypot(float(m["u"]) - (float(r["u"]) - float(r["jitter_u"])),
                       float(m["v"]) - (float(r["v"]) - float(r["jitter_v"])))
        share = 1.0 if float(r["t"]) < 0.05 else 0.5
        assert err < max(3.0, share * float(r["major"])), (name, m["camera"], m["frame"], err)
        assert r["held"] == "0", (name, m["camera"], m["frame"])  # never in the hand
    release = min(int(r["frame"]) for r in truth if r["held"] == "0")
    for cam, ff in summary["free_flight"].items():
        assert ff is not None and ff["frame"] >= release, (name, cam, ff)


def test_the_disc_is_found_in_most_frames_it_is_in_view(clip):
    name, truth, meas, summary, _, _ = clip
    found = {(m["camera"], int(m["frame"])) for m in meas}
    w, h = (1920, 1080) if "1080" in name else (1280, 720)

    def in_view(r: dict) -> bool:  # the whole disc inside the image, in flight, not hidden
        u, v, a = float(r["u"]), float(r["v"]), float(r["major"]) / 2
        return (r["held"] == "0" and r["visible"] == "1" and float(r["occluded"]) < 0.05
                and a < u < w - 1 - a and a < v < h - 1 - a)

    rates = {}
    for cam in summary["cameras"]:
        rows = [r for r in truth if r["camera"] == cam and in_view(r)]
        rates[cam] = sum((cam, int(r["frame"])) in found for r in rows) / len(rows)
    print(name, "detection rate", rates)
    assert min(rates.values()) >= RATE_TARGET, rates


def test_the_disc_beside_the_follow_through_hand_is_fitted_to_the_truth(clip):
    """Right after the release cam0 sees the disc's pieces merged with the follow-through
    hand: no blob of it is measured there. The known disc's fit (tracking.disc_fit: the
    track's length, direction and colour key, ``minor`` empty in measurements.csv) finds it
    in frames 39-42 of the 720p clip and 38-41 of the 1080p one (no blob is measured in any
    of them); every fit, on every clip, is within 2.5 px of the truth (measured 0.6-2.1 px on
    these clips, docs/detection.md)."""
    name, truth, meas, _, _, _ = clip
    T = _truth(truth)
    fits = [m for m in meas if not np.isfinite(float(m["minor"] or "nan"))]
    for m in fits:
        r = T[(m["camera"], int(m["frame"]))]
        err = np.hypot(float(m["u"]) - (float(r["u"]) - float(r["jitter_u"])),
                       float(m["v"]) - (float(r["v"]) - float(r["jitter_v"])))
        assert err < 2.5, (name, m["camera"], m["frame"], err)
    if name.startswith("stereo"):
        beside = [m for m in fits if m["camera"] == "cam0" and 36 <= int(m["frame"]) <= 43]
        assert len(beside) >= 4, [(m["camera"], m["frame"]) for m in fits]


def test_stereo_3d_accuracy_and_honesty(clip):
    name, truth, _, _, tr, out = clip
    if not name.startswith("stereo"):
        pytest.skip("single camera: depth from the apparent size (not a target here)")
    by_t = {round(float(r["t"]), 6): [float(r[k]) for k in "xyz"] for r in truth}
    e = np.array([by_t[round(float(t), 6)] for t in tr.t]) - tr.positions
    rmse, z = float(np.sqrt(np.mean(np.sum(e**2, axis=1)))), float(np.std(e / tr.sigma))
    print(name, "3D rmse", rmse, "normalised-error std", z)
    # the target: 1 cm at 1080p and std 0.7-1.4 (seed 8: 8.4 mm, 1.07; 720p seed 3:
    # 10.8 mm, 1.09; with the translation for the camera's shift, which the swaying trees and
    # the thrower bias along u, 11.1 and 13.5 mm: docs/detection.md, Known limits)
    assert rmse <= 0.01 if "1080" in name else rmse <= 0.015, rmse
    assert 0.7 <= z <= 1.4, z
    # the files say the same
    back = Track.from_csv(out / "track.csv")
    np.testing.assert_allclose(back.positions, tr.positions, atol=1e-8)


def test_mono_depth_is_not_taken_from_partial_outlines(clip):
    """Single camera: the depth comes from the apparent size, and a keyed disc beside the hand
    right after the release is outlined short (0.84-0.98 of its length on seed 5): those
    detections (``Blob.partial``) give no size, and the track is within 0.25 m rms (0.08 m
    measured; 0.43 m with their sizes)."""
    name, truth, meas, _, tr, _ = clip
    if not name.startswith("mono"):
        pytest.skip("stereo: the depth is triangulated")
    assert any(m["size"] == "" for m in meas) and any(m["size"] != "" for m in meas)
    by_t = {round(float(r["t"]), 6): [float(r[k]) for k in "xyz"] for r in truth}
    e = np.array([by_t[round(float(t), 6)] for t in tr.t]) - tr.positions
    rmse = float(np.sqrt(np.mean(np.sum(e**2, axis=1))))
    assert rmse <= 0.25, rmse


def test_a_stretch_seen_by_one_camera_is_warned(clip):
    """Where the cameras start seeing the flight apart (the thrower's hand hides the disc from
    one of them for longer), ``track_single_view`` is raised exactly when the longest stretch of
    used measurements without another camera's (within 0.75 frames) exceeds the limit, counted
    here from ``measurements.csv`` alone."""
    from tracking.checks import SINGLE_VIEW_MAX_S

    name, _, meas, summary, _, _ = clip
    used = [(float(m["t"]), m["camera"]) for m in meas if m["used"] == "1"]
    codes = {w["code"] for w in summary["warnings"]}
    if len(summary["cameras"]) < 2:
        assert "track_single_view" not in codes
        return
    tol = 0.75 / 120.0
    times = sorted({t for t, _ in used})
    alone = [all(c == cam for t2, c in used if abs(t2 - t) <= tol)
             for t in times for cam in [next(c for t3, c in used if t3 == t)]]
    longest, start = 0.0, None
    for t, a in zip(times, alone, strict=True):
        start = (t if start is None else start) if a else None
        if a:
            longest = max(longest, t - start)
    print(name, "longest single-view stretch", longest, "s")
    assert ("track_single_view" in codes) == (longest > SINGLE_VIEW_MAX_S), (longest, codes)


def test_a_camera_facing_the_thrower_follows_the_disc_back_to_the_release(tmp_path):
    """The stereo rig's cam1 (720p, seed 5) faces the thrower: the disc flies off in front of
    the thrower's body (part of the thrower's foreground, never a search candidate) and a
    person then hides it (frames 56-75), so the search confirms it only after that. The
    tracklet's deep look back (``associate.DEEP_FRAMES``) coasts back over the person and
    follows the disc through the frames in front of the thrower to the release: most of
    frames 36-55 are found, none off the disc or in the hand (without it: none of 36-55, free
    flight from frame 76)."""
    from dynamics import DEFAULT_DISC
    from tracking import Rig
    from tracking.detect_video import detect_video

    cam = stereo_rig(resolution=(1280, 720), height=1.2).cameras[1]
    render_throw(REFERENCE_THROW, Rig((cam,)), tmp_path, duration=0.5, scene="field", seed=5,
                 write_rrd=False, field=FieldScene(hold=HOLD))
    with (tmp_path / "truth.csv").open() as fh:
        T = {int(r["frame"]): r for r in csv.DictReader(fh)}
    ct, _ = detect_video(tmp_path / "cam1.mp4", name=cam.name, camera=cam,
                         diameter=DEFAULT_DISC.diameter)
    release = min(f for f, r in T.items() if r["held"] == "0")
    hidden = [f for f, r in T.items() if r["held"] == "0" and float(r["occluded"]) >= 0.05]
    for d in ct.detections:
        r = T[d.frame]
        err = np.hypot(d.blob.u - (float(r["u"]) - float(r["jitter_u"])),
                       d.blob.v - (float(r["v"]) - float(r["jitter_v"])))
        assert err < max(3.0, 0.5 * float(r["major"])), (d.frame, err)
        assert r["held"] == "0", d.frame
    before = {d.frame for d in ct.detections if release <= d.frame < min(hidden)}
    print("found before the person hides it", sorted(before), "hidden", min(hidden), max(hidden))
    assert len(before) >= 0.8 * (min(hidden) - release), sorted(before)
    assert ct.free_flight is not None and release <= ct.free_flight.frame <= release + 2


def test_the_camera_shake_reported_is_the_cameras(clip):
    """``track.json``'s ``camera_shift_px`` summarises what the camera moved (the renderer's
    ``jitter_u, jitter_v``; 0.4 px rms, peaks near 1 px), not the translation the frames were
    compared at (``image_shift_px``, which also aligns the swaying trees). Shifts are against
    a background built from the clip's own jittered frames, so the truth compared is the
    jitter about its median; the measured shift is kept only along axes where it is
    significant. Measured: rms within 0.19 px, max within 0.53 px of the truth's."""
    name, truth, _, summary, _, _ = clip
    for cam in summary["cameras"]:
        j = np.array([[float(r["jitter_u"]), float(r["jitter_v"])] for r in truth
                      if r["camera"] == cam])
        m = np.hypot(*(j - np.median(j, axis=0)).T)
        got = summary["camera_shift_px"][cam]
        print(name, cam, got, "truth rms", np.sqrt(np.mean(m**2)), "max", m.max())
        assert abs(got["rms"] - np.sqrt(np.mean(m**2))) < 0.3, (cam, got)
        assert abs(got["max"] - m.max()) < 0.7, (cam, got)
        assert set(summary["image_shift_px"][cam]) == {"rms", "max"}


@pytest.mark.parametrize("peak, code", [(1.0, None), (2.5, "camera_motion"),
                                        (60.0, "camera_moves_too_much")])
def test_camera_shake_warnings(peak, code):
    """``camera_motion`` above 1.5 px, ``camera_moves_too_much`` above 2 % of the width
    (1920 px: 38.4 px); the summary's rms and max are those of the shifts' lengths."""
    from tracking.detect_video import camera_shake

    shifts = np.zeros((10, 2))
    shifts[3] = (0.6 * peak, 0.8 * peak)  # length = peak
    summary, warnings = camera_shake("cam0", shifts, 1920)
    assert summary["max"] == pytest.approx(peak)
    assert summary["rms"] == pytest.approx(peak / np.sqrt(10))
    assert [w["code"] for w in warnings] == ([] if code is None else [code])


def test_the_gaps_are_the_runs_between_the_final_detections(clip):
    """``track.json``'s gaps are the runs of frames without a detection between each camera's
    detections in ``measurements.csv`` (no gap of a hold, a dropped tracklet or a fit left
    out, and none split at a fit that is not there), and an ``at_end`` gap starts at its
    last detection."""
    name, _, meas, summary, _, _ = clip
    for cam in summary["cameras"]:
        frames = sorted(int(m["frame"]) for m in meas if m["camera"] == cam)
        runs = [(a, b) for a, b in zip(frames[:-1], frames[1:], strict=True) if b - a > 1]
        gaps = [g for g in summary["gaps"] if g["camera"] == cam]
        assert [(g["from_frame"], g["to_frame"]) for g in gaps if not g.get("at_end")] == runs, (name, cam)
        assert all(g["missing_frames"] == g["to_frame"] - g["from_frame"] - 1
                   for g in gaps if not g.get("at_end")), (name, cam)
        assert all(g["from_frame"] == frames[-1] for g in gaps if g.get("at_end")), (name, cam)
