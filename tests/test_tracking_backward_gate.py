"""The smoother's gate does not end a track it lost, and still ends one whose detections leave
the flight (:meth:`tracking.smoother.TrackSmoother.backward_gate`).

Truth is independent of the tracker: the reference throw from :func:`dynamics.simulate`,
projected through a 1080p stereo rig, plus white pixel noise. The measurements copy the field
scene's stereo 1080p seed 5: cam1 alone first, then both cameras, cam0's centres pulled off by
3-9 px over four frames (a person starting to hide the disc), cam0 alone while the person hides
it from cam1, both again. A forward pass that accepts the pulled centres drifts and then
rejects every good one of cam0, and without the backward pass the track ended there.
"""

from __future__ import annotations

import csv

import numpy as np
import pytest

from dynamics import REFERENCE_THROW, simulate
from synthetic_video import stereo_rig
from tracking import track
from tracking.rig import save_rig

FPS = 120.0
N = 60
SIGMA = 0.3  # px
CAM1_FROM = 8  # cam1 alone before this frame
PULLED = {15: 3.0, 16: 5.0, 17: 7.0, 18: 9.0}  # frame: px added to cam0's u
CAM1_HIDDEN = (19, 39)  # frames [a, b) without cam1


def _write(path, rows):
    with path.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["t", "camera", "u", "v"])
        w.writerows(rows)


@pytest.fixture(scope="module")
def rig_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("backward") / "rig.json"
    save_rig(stereo_rig(resolution=(1920, 1080)), path)
    return path


def _lost_track_clip(rig_file, seed, t):
    rig = stereo_rig(resolution=(1920, 1080))
    traj = simulate(REFERENCE_THROW, t)
    rng = np.random.default_rng(seed)
    rows = []
    for c, cam in enumerate(rig):
        uv = cam.project(traj.positions) + rng.normal(0, SIGMA, (len(t), 2))
        for k in range(len(t)):
            if (c == 0 and k < CAM1_FROM) or (c == 1 and CAM1_HIDDEN[0] <= k < CAM1_HIDDEN[1]):
                continue
            rows.append([t[k], cam.name, uv[k, 0] + (PULLED.get(k, 0.0) if c == 0 else 0.0), uv[k, 1]])
    path = rig_file.parent / f"lost{seed}.csv"
    _write(path, rows)
    return path, traj


def test_a_track_the_forward_pass_lost_is_kept_whole_and_honest(rig_file):
    t = np.arange(N) / FPS
    errors = []
    for seed in (0, 1, 2):
        dets, traj = _lost_track_clip(rig_file, seed, t)
        tr = track(detections=dets, rig=rig_file, recording=False)
        codes = [w["code"] for w in tr.summary["warnings"]]
        assert len(tr.t) == N and "track_ended_early" not in codes, (seed, len(tr.t), codes)
        dropped = {(d["camera"], int(round(d["t"] * FPS))) for d in tr.summary["dropped"]}
        # the centres pulled farthest off are the ones dropped, and hardly anything else
        assert {("cam0", 17), ("cam0", 18)} <= dropped, (seed, dropped)
        assert dropped <= {("cam0", k) for k in PULLED}, (seed, dropped)
        e = traj.positions[np.round(tr.t * FPS).astype(int)] - tr.positions
        assert np.sqrt(np.mean(np.sum(e**2, axis=1))) < 0.006, seed
        errors.append(e / tr.sigma)
    # honest over the three clips together (each is 60 strongly correlated samples)
    assert 0.7 <= np.std(np.concatenate(errors)) <= 1.4


def test_a_disc_at_rest_after_its_flight_still_ends_the_track(rig_file):
    """Both cameras see the disc lie still for longer than it flew: the backward pass follows the
    resting disc and rejects the flight, so the forward pass's end stands."""
    flight, rest = 36, 60
    t = np.arange(flight + rest) / FPS
    traj = simulate(REFERENCE_THROW, t[:flight])
    pos = np.vstack([traj.positions, np.repeat(traj.positions[-1:], rest, axis=0)])
    rng = np.random.default_rng(5)
    rows = []
    for cam in stereo_rig(resolution=(1920, 1080)):
        uv = cam.project(pos) + rng.normal(0, SIGMA, (len(t), 2))
        rows += [[t[k], cam.name, uv[k, 0], uv[k, 1]] for k in range(len(t))]
    dets = rig_file.parent / "rest.csv"
    _write(dets, rows)
    tr = track(detections=dets, rig=rig_file, recording=False)
    assert tr.t[-1] < flight / FPS
    assert "track_ended_early" in [w["code"] for w in tr.summary["warnings"]]
