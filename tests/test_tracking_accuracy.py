"""Accuracy and honesty of ``track`` on footage rendered by ``synthetic_video``, against its truth.

Every number asserted here is measured against the renderer's ``truth.csv`` (3D position at
each frame time and the projected pixel centre), never against the tracker's own output.
Honesty: the normalised errors ``(truth - estimate) / sigma`` over the track (all three axes
pooled) must have a standard deviation in [0.7, 1.4].
"""

from __future__ import annotations

import csv
import json
import shutil
import subprocess
from pathlib import Path

import av
import cv2
import numpy as np
import pytest
from rrdcheck import assert_rrd_verifies

from dynamics import REFERENCE_THROW
from dynamics.recording import (
    TRACK_RAW,
    TRACK_SMOOTHED,
    camera_overlay_path,
    camera_path,
    camera_video_path,
    plot_path,
)
from inference import TrackData, build_posterior
from synthetic_video import render_throw, single_rig, stereo_rig
from tracking import Track, load_rig, track
from tracking.track_result import MEASUREMENT_HEADER, TRACK_HEADER
from tracking.triangulate import SIZE_SYSTEMATIC, size_scale_covariance


def read_truth(folder: Path) -> list[dict]:
    with (folder / "truth.csv").open() as fh:
        return list(csv.DictReader(fh))


def truth_positions(rows: list[dict], times: np.ndarray) -> np.ndarray:
    by_t = {round(float(r["t"]), 6): [float(r[k]) for k in "xyz"] for r in rows}
    return np.array([by_t[round(float(t), 6)] for t in times])


def errors(tr: Track, rows: list[dict]) -> dict:
    e = truth_positions(rows, tr.t) - tr.positions
    er = truth_positions(rows, tr.raw_t) - tr.raw_positions
    return {"rmse": float(np.sqrt(np.mean(np.sum(e**2, axis=1)))),
            "rmse_axis": np.sqrt(np.mean(e**2, axis=0)),
            "raw_rmse": float(np.sqrt(np.mean(np.sum(er**2, axis=1)))),
            "z_std": float(np.std(e / tr.sigma)), "raw_z_std": float(np.std(er / tr.raw_sigma))}


def render(tmp: Path, name: str, rig, **kw) -> Path:
    out = tmp / name
    render_throw(REFERENCE_THROW, rig, out, write_rrd=False, **kw)
    return out


@pytest.fixture(scope="module")
def stereo1080(tmp_path_factory):
    """The default stereo rig (1080p, ~10 m range, 120 fps), 0.6 s, sensor noise and blur."""
    tmp = tmp_path_factory.mktemp("st1080")
    clip = render(tmp, "clip", stereo_rig(), duration=0.6, noise=2.0, blur=True, seed=11)
    out = tmp / "track"
    tr = track([], rig=clip / "rig.json", out=out)
    return clip, out, tr


@pytest.fixture(scope="module", params=[((640, 360), 12), ((1280, 720), 12), ((1920, 1080), 12),
                                        ((1920, 1080), 24)],
                ids=["640x360", "720p", "1080p", "1080p-seed24"])
def stereo_clean(request, tmp_path_factory):
    """No sensor noise, no blur: the detection errors are the renderer's sampling and the codec's,
    ~3x larger in cam0 (nearer, seeing the disc more open) than in cam1 at 1080p. At 1080p one
    shared pixel sigma made the gate drop cam0's good detections (seed 12: 55 of 144, 49 mm);
    without the gate's floor seed 24 still did (62, 60 mm). At 720p the perspective shift of the
    centroid (0.04-0.06 px, ~2 sigma of the pixel noise, the same in every frame's direction)
    made the track overconfident until it was removed (std 1.61, now ~0.9)."""
    resolution, seed = request.param
    tmp = tmp_path_factory.mktemp("stclean")
    clip = render(tmp, "clip", stereo_rig(resolution=resolution), duration=0.6, noise=0.0,
                  blur=False, seed=seed)
    return clip, track([], rig=clip / "rig.json", recording=False)


MONO_CLIPS = {"540-noise+blur": ((960, 540), True), "540-clean": ((960, 540), False),
              "1080p-clean": ((1920, 1080), False)}


@pytest.fixture(scope="module")
def mono_clips(tmp_path_factory):
    """The single-camera rig, 0.6 s, one clip per ``MONO_CLIPS`` entry: (clip folder, track). At
    1080p the disc is seen almost edge-on (1-3 px by 35-40 px) and its outline's size is ~5 %
    short (the rim's colour is close to the background's in grey): the depth is ~5 % too far,
    an error common to the clip that ``size_systematic`` (3 %) is there to cover."""
    out = {}
    for name, (resolution, noisy) in MONO_CLIPS.items():
        tmp = tmp_path_factory.mktemp("mono")
        clip = render(tmp, "clip", single_rig(resolution=resolution), duration=0.6,
                      noise=2.0 if noisy else 0.0, blur=noisy, seed=13)
        out[name] = (clip, track([], rig=clip / "rig.json", recording=False, out=tmp / "track"))
    return out


@pytest.fixture(scope="module", params=list(MONO_CLIPS))
def mono(request, mono_clips):
    """One of :func:`mono_clips`' clips: (clip folder, track)."""
    return mono_clips[request.param]


@pytest.fixture(scope="module")
def mono_bare(mono):
    """The ``mono`` clip's detections tracked again with ``--size-systematic 0``."""
    clip, _ = mono
    return track(detections=clip.parent / "track" / "measurements.csv", rig=clip / "rig.json",
                 recording=False, size_systematic=0.0)


# ---------------------------------------------------------------- stereo 1080p


def test_stereo_detects_the_disc_in_every_frame_it_is_fully_in_view(stereo1080):
    clip, out, tr = stereo1080
    rows = read_truth(clip)
    with (out / "measurements.csv").open() as fh:
        meas = {(r["camera"], int(r["frame"])): r for r in csv.DictReader(fh)}
    full = [r for r in rows if r["visible"] == "1"
            and 0 < float(r["u"]) - float(r["major"]) / 2 and float(r["u"]) + float(r["major"]) / 2 < 1919
            and 0 < float(r["v"]) - float(r["major"]) / 2 and float(r["v"]) + float(r["major"]) / 2 < 1079]
    assert len(full) > 100
    found = [r for r in full if (r["camera"], int(r["frame"])) in meas]
    rate = len(found) / len(full)
    assert rate >= 0.99, rate
    # and each detection is the disc: centre within 1 px of the projected truth
    d = [np.hypot(float(meas[k]["u"]) - float(r["u"]), float(meas[k]["v"]) - float(r["v"]))
         for r in found for k in [(r["camera"], int(r["frame"]))]]
    assert max(d) < 1.0, max(d)


def test_stereo_3d_accuracy_and_honesty(stereo1080):
    clip, _, tr = stereo1080
    m = errors(tr, read_truth(clip))
    print("stereo 1080p:", m)
    # the perspective shift removed from the centres: hundredths of a pixel on this rig
    shift = tr.summary["centroid_shift_px"]["rms"]
    assert set(shift) == {"cam0", "cam1"} and all(0.02 < s < 0.2 for s in shift.values()), shift
    assert m["rmse"] <= 0.01  # smoothed, m
    assert m["raw_rmse"] <= 0.03  # raw triangulated, m
    assert 0.7 <= m["z_std"] <= 1.4, m["z_std"]
    assert 0.7 <= m["raw_z_std"] <= 1.4, m["raw_z_std"]


def test_measurements_csv_gives_the_same_track_through_detections(stereo1080):
    """measurements.csv keeps the detector's centres and ellipses, so ``track --detections`` on it
    applies the same centroid shift and reproduces the video's track."""
    clip, out, tr = stereo1080
    again = track(detections=out / "measurements.csv", rig=clip / "rig.json", recording=False)
    shift = [s.summary["centroid_shift_px"]["rms"] for s in (tr, again)]
    assert shift[0].keys() == shift[1].keys()
    np.testing.assert_allclose(list(shift[1].values()), list(shift[0].values()), rtol=1e-5)
    # equal to the CSV's rounding and the noise search's tolerance (microns; sigma is ~0.5 mm)
    np.testing.assert_allclose(again.positions, tr.positions, atol=2e-5)
    np.testing.assert_allclose(again.sigma, tr.sigma, rtol=1e-2)


def test_track_read_back_from_its_files_keeps_the_raw_correlation(stereo1080):
    """``Track.from_csv`` on an output folder: the raw points and their temporal correlation (from
    ``track.json``) as the fit needs them, so a fit to the files equals a fit to the object."""
    from inference import TrackData

    clip, out, tr = stereo1080
    back = Track.from_csv(out / "track.csv", out / "measurements.csv")
    assert tr.raw_correlation is not None and back.raw_correlation is not None
    assert back.raw_correlation["fraction"] == pytest.approx(tr.raw_correlation["fraction"])
    assert back.raw_correlation["tau_s"] == pytest.approx(tr.raw_correlation["tau_s"])
    assert back.summary["mode"] == "stereo"
    a, b = TrackData.from_track(back), TrackData.from_track(tr)
    assert a.correlation("raw") == b.correlation("raw")
    np.testing.assert_allclose(a.raw_positions, b.raw_positions, atol=1e-8)


def test_stereo_outputs(stereo1080):
    clip, out, tr = stereo1080
    assert (out / "track.csv").read_text().splitlines()[0] == ",".join(TRACK_HEADER)
    assert (out / "measurements.csv").read_text().splitlines()[0] == ",".join(MEASUREMENT_HEADER)
    summary = json.loads((out / "track.json").read_text())
    for key in ("frames_read", "detections", "gaps", "noise", "rms_reprojection_px",
                "dropped_outliers"):
        assert key in summary
    assert summary["frames_read"] == {"cam0": 72, "cam1": 72}
    assert 0 < summary["rms_reprojection_px"] < 1.0
    assert summary["noise"]["sigma_px"] > 0 and summary["noise"]["q_jerk_m2_s5"] > 0
    # round trip through the CSVs
    back = Track.from_csv(out / "track.csv", out / "measurements.csv")
    np.testing.assert_allclose(back.t, tr.t, atol=1e-8)
    np.testing.assert_allclose(back.positions, tr.positions, atol=1e-8)
    np.testing.assert_allclose(back.sigma, tr.sigma, rtol=1e-6)
    np.testing.assert_allclose(back.raw_positions, tr.raw_positions, atol=1e-8)
    assert tr.cov.shape == (len(tr), 3, 3) and tr.velocities.shape == (len(tr), 3)
    # the smoothed velocity is the flight's (truth vx ~ 10 m/s at release)
    rows = read_truth(clip)
    v_true = np.array([[float(r[k]) for k in ("vx", "vy", "vz")] for r in rows if r["camera"] == "cam0"])
    assert np.sqrt(np.mean((v_true[5:-5] - tr.velocities[5:-5]) ** 2)) < 0.3


def test_stereo_recording_verifies(stereo1080):
    _, out, _ = stereo1080
    rerun = shutil.which("rerun")
    assert rerun is not None
    assert_rrd_verifies(out / "track.rrd")
    assert (out / "track.rrd").stat().st_size > 100_000  # the two videos are embedded
    # read it back: every entity the tracker promises is in the file
    printed = subprocess.run([rerun, "rrd", "print", str(out / "track.rrd")], capture_output=True,
                             text=True, timeout=120).stdout
    expected = [TRACK_RAW, TRACK_SMOOTHED, plot_path("track", "reprojection_px"),
                plot_path("track", "sigma_y_m")]
    for cam in ("cam0", "cam1"):
        expected += [camera_path(cam), camera_video_path(cam), camera_overlay_path(cam, "detections"),
                     camera_overlay_path(cam, "ellipse")]
    for entity in expected:
        assert entity in printed, entity
    assert "AssetVideo" in printed and "Ellipsoids3D" in printed and "Pinhole" in printed


# ---------------------------------------------------------------- without noise / blur


def test_stereo_clean_accuracy_and_honesty(stereo_clean):
    clip, tr = stereo_clean
    m = errors(tr, read_truth(clip))
    print("stereo clean:", m, tr.summary["noise"])
    assert m["rmse"] <= 0.01 and m["raw_rmse"] <= 0.03
    assert 0.7 <= m["z_std"] <= 1.4, m["z_std"]
    assert 0.7 <= m["raw_z_std"] <= 1.4, m["raw_z_std"]
    # no good detection is dropped as an outlier (every detection here is the disc)
    assert tr.summary["dropped_outliers"] == 0


# ---------------------------------------------------------------- single camera

MONO_BOUND = np.array([0.3, 0.6, 0.15])  # m, per axis (y is mostly depth for this camera)


def test_mono_rmse_per_axis(mono):
    clip, tr = mono
    m = errors(tr, read_truth(clip))
    print("mono:", m)
    assert np.all(m["rmse_axis"] < MONO_BOUND), m["rmse_axis"]
    assert tr.summary["mode"] == "mono" and tr.summary["noise"]["sigma_size_px"] > 0


def test_mono_honesty(mono_clips):
    """A single camera's error is mostly one draw per clip of the depth scale (the apparent
    size's appearance error), so its sigma includes that clip-common term: per clip the
    normalised errors vary little about their mean (the scale is the same for every sample) and
    their RMS about zero is one draw's size. Asserted (the mono target): pooled over the clips
    the RMS lies in 0.7-1.4, and no clip is overconfident, neither in the sample-to-sample
    spread (std <= 1.4) nor in the clip-common part (RMS <= 2: a draw beyond 2 sigma has
    p = 0.05). Today: RMS 0.27 / 0.95 / 1.70, pooled 1.14."""
    pooled = []
    for name, (clip, tr) in mono_clips.items():
        m = errors(tr, read_truth(clip))
        z = (truth_positions(read_truth(clip), tr.t) - tr.positions) / tr.sigma
        assert m["z_std"] <= 1.4, (name, m["z_std"])
        assert np.sqrt(np.mean(z**2)) <= 2.0, (name, np.sqrt(np.mean(z**2)))
        assert tr.summary["size_systematic"]["fraction"] == SIZE_SYSTEMATIC
        pooled.append(z.ravel())
    z_all = np.concatenate(pooled)
    assert 0.7 <= np.sqrt(np.mean(z_all**2)) <= 1.4, np.sqrt(np.mean(z_all**2))


def test_mono_is_honest_per_clip_given_an_unbiased_size(mono, tmp_path):
    """With the renderer's true major axis plus white 2 % noise as the size (and no clip-common
    term), the single-camera track is honest clip by clip: what is left of mono's per-clip
    spread is the detector's size, not the filter or its noise estimates."""
    clip, tr = mono
    truth = {int(r["frame"]): float(r["major"]) for r in read_truth(clip)}
    with (clip.parent / "track" / "measurements.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    rng = np.random.default_rng(0)
    for r in rows:
        r["size"] = f"{truth[int(r['frame'])] * (1.0 + 0.02 * rng.normal()):.6f}"
    det = tmp_path / "detections.csv"
    with det.open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    fair = track(detections=det, rig=clip / "rig.json", recording=False, size_systematic=0.0)
    m = errors(fair, read_truth(clip))
    z = (truth_positions(read_truth(clip), fair.t) - fair.positions) / fair.sigma
    assert m["rmse"] < 0.06, m["rmse"]  # against 0.05-0.57 m with the detector's size
    # RMS about zero (0.82-0.96 on these clips); the spread about the clip's mean is 0.66-0.79
    assert 0.7 <= np.sqrt(np.mean(z**2)) <= 1.4, np.sqrt(np.mean(z**2))
    assert m["z_std"] <= 1.4, m["z_std"]
    assert 0.7 <= m["raw_z_std"] <= 1.4, m["raw_z_std"]


def test_mono_sigma_holds_the_size_systematic(mono, mono_bare):
    """The clip-common term is ``fraction^2 (X - C)(X - C)^T`` on top of the smoother's own
    covariance, in the smoothed and the raw points, and ``--size-systematic 0`` removes it."""
    clip, tr = mono
    rig = load_rig(clip / "rig.json")
    bare = mono_bare
    np.testing.assert_allclose(bare.positions, tr.positions, atol=1e-4)
    extra = size_scale_covariance(tr.positions, rig[0].center, SIZE_SYSTEMATIC)
    np.testing.assert_allclose(tr.cov, bare.cov + extra, rtol=2e-2, atol=1e-8)
    d = tr.raw_positions - rig[0].center
    ray = d / np.linalg.norm(d, axis=1, keepdims=True)
    var_ray = np.einsum("ni,nij,nj->n", ray, tr.raw_cov - bare.raw_cov, ray)
    np.testing.assert_allclose(np.sqrt(var_ray), SIZE_SYSTEMATIC * np.linalg.norm(d, axis=1),
                               rtol=2e-2)
    assert bare.summary["size_systematic"]["fraction"] == 0.0


def test_mono_fit_marginalises_the_size_scale_once_for_the_clip(mono, mono_bare):
    """The fit reads the clip-common term (fraction and camera centre) from the Track and from
    its files, takes each sample's share back out of the stated covariances (leaving the
    smoother's own, as ``--size-systematic 0`` gives them) and marginalises one scale instead."""
    clip, tr = mono
    rig = load_rig(clip / "rig.json")
    out = clip.parent / "track"
    for data in (TrackData.from_track(tr),
                 TrackData.from_csv(out / "track.csv", out / "measurements.csv")):
        assert data.common_scale.fraction == SIZE_SYSTEMATIC
        np.testing.assert_allclose(data.common_scale.centre, rig[0].center, atol=1e-9)
    data = TrackData.from_track(tr)
    _, rest = data.common_scale.remove_from(data.raw_positions, data.raw_sigma, data.raw_cov)
    np.testing.assert_allclose(rest, mono_bare.raw_cov, rtol=2e-2, atol=1e-8)
    lp = build_posterior(data, initial_state=None)[0]
    assert lp.likelihood.scale is data.common_scale
    np.testing.assert_allclose(lp.likelihood.cov, rest)


def test_mono_detections_csv_reproduces_the_track_with_its_size_column(mono):
    """measurements.csv carries the outline's size (the depth's source) beside the moments'
    ellipse; ``--detections`` on it reproduces the video's mono track."""
    clip, tr = mono
    meas = clip.parent / "track" / "measurements.csv"
    with meas.open() as fh:
        rows = list(csv.DictReader(fh))
    assert all(float(r["size"]) > 0 for r in rows)
    again = track(detections=meas, rig=clip / "rig.json", recording=False)
    np.testing.assert_allclose(again.positions, tr.positions, atol=1e-4)  # sigma is ~0.1 m


def test_detector_size_is_the_outline_where_the_moments_are_short(stereo1080):
    """The open disc of cam0 (1080p, ~41 px across) has a rim band whose grey level is close to the
    background's: the coverage moments weight it by its contrast against the body's, so their
    ``major`` is ~11 % short; the outline's ``size`` is the disc's true major axis to 3 %
    (the renderer's ``truth.csv``)."""
    clip, out, _ = stereo1080
    truth = {(r["camera"], int(r["frame"])): float(r["major"]) for r in read_truth(clip)}
    with (out / "measurements.csv").open() as fh:
        rows = [r for r in csv.DictReader(fh) if r["camera"] == "cam0"]
    true = np.array([truth[("cam0", int(r["frame"]))] for r in rows])
    size = np.array([float(r["size"]) for r in rows]) / true
    major = np.array([float(r["major"]) for r in rows]) / true
    assert abs(np.mean(size) - 1.0) < 0.03, np.mean(size)
    assert np.mean(major) < 0.95, np.mean(major)


# ---------------------------------------------------------------- a second object crossing


def _add_crossing_object(src: Path, dst: Path, truth: list[dict]) -> None:
    """Re-encode cam0 with a second disc-like bright ellipse crossing the disc's path."""
    rows = [r for r in truth if r["camera"] == "cam0"]
    k_cross = len(rows) // 2
    uc, vc = float(rows[k_cross]["u"]), float(rows[k_cross]["v"])
    major = float(rows[k_cross]["major"])
    with av.open(str(src)) as cin, av.open(str(dst), "w") as cout:
        sin = cin.streams.video[0]
        so = cout.add_stream("libx264", rate=120)
        so.width, so.height, so.pix_fmt = sin.codec_context.width, sin.codec_context.height, "yuv420p"
        for k, frame in enumerate(cin.decode(sin)):
            img = frame.to_ndarray(format="rgb24")
            # moves up through the disc's path, crossing it at frame k_cross (6 px / frame)
            u, v = uc + 2.0, vc + 6.0 * (k_cross - k)
            cv2.ellipse(img, (int(u * 16), int(v * 16)), (int(major * 8), int(major * 2)), 0, 0, 360,
                        (250, 248, 240), -1, cv2.LINE_AA, 4)
            f = av.VideoFrame.from_ndarray(img, format="rgb24")
            f.pts = k
            for p in so.encode(f):
                cout.mux(p)
        for p in so.encode():
            cout.mux(p)


def test_a_second_object_crossing_does_not_capture_the_track(tmp_path):
    clip = render(tmp_path, "clip", stereo_rig(resolution=(640, 360)), duration=0.6, noise=2.0,
                  blur=True, seed=14, distractors=4)
    rows = read_truth(clip)
    busy = tmp_path / "busy"
    shutil.copytree(clip, busy)
    _add_crossing_object(clip / "cam0.mp4", busy / "cam0.mp4", rows)
    tr = track([], rig=busy / "rig.json", recording=False, out=tmp_path / "o")
    m = errors(tr, rows)
    # a jump to the other object would be decimetres off (it crosses ~0.3 m from the disc);
    # frames where the two blobs touch are lost or dropped, so the bound is 2 cm here
    assert m["rmse"] <= 0.02, m
    assert m["z_std"] <= 1.4, m["z_std"]  # not overconfident (the disturbance inflates sigma)
    with (tmp_path / "o" / "measurements.csv").open() as fh:
        used = [r for r in csv.DictReader(fh) if r["used"] == "1"]
    tru = {(r["camera"], int(r["frame"])): r for r in rows}
    d = [np.hypot(float(r["u"]) - float(tru[(r["camera"], int(r["frame"]))]["u"]),
                  float(r["v"]) - float(tru[(r["camera"], int(r["frame"]))]["v"])) for r in used]
    assert max(d) < 1.5  # no kept measurement is of the other object
    cam0 = [r for r in used if r["camera"] == "cam0"]
    assert len(cam0) >= 0.8 * sum(1 for r in rows if r["camera"] == "cam0")  # the disc kept
    # what track.json lists as dropped are the detector's centres, as in measurements.csv
    # (the filter saw them less the centroid's perspective shift)
    with (tmp_path / "o" / "measurements.csv").open() as fh:
        unused = {(r["camera"], int(r["frame"])): r for r in csv.DictReader(fh) if r["used"] == "0"}
    dropped = json.loads((tmp_path / "o" / "track.json").read_text())["dropped"]
    assert dropped and len(dropped) == len(unused)
    for d in dropped:
        r = unused[(d["camera"], d["frame"])]
        assert abs(d["u"] - float(r["u"])) < 1e-6 and abs(d["v"] - float(r["v"])) < 1e-6


def test_disc_leaving_one_view_mid_clip(tmp_path):
    # cam1 sees only the first part of the flight: its track ends cleanly with a gap to the end
    # of the clip; the 3D track goes on with cam0 (with a wider sigma, still honest)
    from tracking import Camera, Rig

    base = stereo_rig(resolution=(640, 360))
    cam1 = Camera.look_at("cam1", position=(2.0, 8.0, 1.6), target=(1.5, -0.85, 1.0), hfov_deg=25.0,
                          image_size=(640, 360), fps=120.0, exposure=0.002)
    clip = render(tmp_path, "clip", Rig((base[0], cam1)), duration=0.6, noise=2.0, blur=True, seed=15)
    rows = read_truth(clip)
    leaves = min(int(r["frame"]) for r in rows if r["camera"] == "cam1" and r["visible"] == "0")
    assert 10 < leaves < 60
    tr = track([], rig=clip / "rig.json", recording=False)
    gaps = [g for g in tr.summary["gaps"] if g["camera"] == "cam1" and g.get("at_end")]
    assert len(gaps) == 1 and leaves - 3 <= gaps[0]["from_frame"] < leaves
    assert tr.summary["detections"]["cam0"] == 72
    assert len(tr) == 72  # every cam0 time is a sample
    m = errors(tr, rows)
    assert m["z_std"] <= 1.4, m
    sig = tr.sigma
    assert np.median(sig[-10:]) > 2 * np.median(sig[: leaves - 5])  # one view: wider sigma
