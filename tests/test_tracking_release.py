"""Free flight from a pixel track (tracking.release) and the flight's chain of tracklets.

Truth: a held disc swung on a 0.7 m arc (angular rate rising linearly to 10 m/s at the
release, as a backhand), then a ballistic flight, projected at 104 px/m with 0.3 px noise;
the release frame is known by construction.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest

from tracking.associate import DiscAssociator
from tracking.detect import Blob
from tracking.fit_walk import FIT_GATE_PX
from tracking.hypothesis import Detection
from tracking.release import free_flight_start
from tracking.tracklets import drop_stopped, flight_chain

F_OVER_Z = 830 / 8.0  # px per m at the disc
RADIUS, V0, SWING = 0.7, 10.0, 0.29  # m, m/s, s


def throw(fps: float, *, start: float = -0.2, end: float = 0.8, seed: int = 0
          ) -> tuple[np.ndarray, np.ndarray, int]:
    """Times (s, release at 0), pixel centres and the index of the first free frame."""
    t = np.arange(round(start * fps), round(end * fps)) / fps
    omega = V0 / RADIUS
    pos = np.empty((len(t), 2))
    for i, tt in enumerate(t):
        if tt < 0:  # angle with rate rising linearly from 0 at -SWING to omega at 0
            th = -0.5 * omega * SWING + 0.5 * omega / SWING * (max(tt, -SWING) + SWING) ** 2
            pos[i] = RADIUS * np.array([np.sin(th), 1.0 - np.cos(th)])
        else:  # tangent at th = 0 is +x: fly on with gravity
            pos[i] = np.array([V0 * tt, -0.5 * 9.81 * tt * tt])
    uv = pos * F_OVER_Z + np.random.default_rng(seed).normal(0, 0.3, pos.shape)
    return t, uv, int(np.argmax(t >= 0))


@pytest.mark.parametrize("fps", [30.0, 120.0, 240.0])
def test_free_flight_starts_at_the_release(fps):
    # the last frames in the hand lie on the flight's path within the noise: at most 2
    # frames at 120 fps (4 at 240) are taken for flight, never a frame of the swing before
    for seed in range(3):
        t, uv, k = throw(fps, seed=seed)
        got = free_flight_start(t, uv)
        assert k - max(2, round(fps / 60)) <= got <= k, (seed, got, k)
        # the disc's size known (0.27 m at 104 px/m): the swing's ~15 g still exceeds any flight
        assert free_flight_start(t, uv, np.full(len(t), 0.27 * F_OVER_Z)) == got


@pytest.mark.parametrize("fps", [60.0, 120.0])
@pytest.mark.parametrize("z0", [2.0, 3.0])
def test_a_flight_leaving_a_near_camera_is_no_hold(fps, z0):
    """A disc thrown away from a camera it starts 2-3 m from (1 m to the side, no thrower):
    perspective bends its image track early far more than later, which without the disc's
    size looks like a swing; its image length says the bend is within what a flight can do."""
    f, d = 830.0, 0.27
    t = np.arange(0.0, 1.5, 1.0 / fps)
    X = np.column_stack([1.0 + 0 * t, 0.3 - 0.5 * 9.81 * 0.3 * t**2, z0 + 12.0 * t])  # camera frame, m
    uv = f * X[:, :2] / X[:, 2:] + np.random.default_rng(1).normal(0, 0.3, (len(t), 2))
    assert free_flight_start(t, uv) > 0  # the image track alone is fooled
    assert free_flight_start(t, uv, f * d / X[:, 2]) == 0


@pytest.mark.parametrize("fps", [30.0, 120.0])
def test_a_track_in_flight_throughout_keeps_every_detection(fps):
    t, uv, k = throw(fps)
    assert free_flight_start(t[k:], uv[k:]) == 0
    # a bounce early in the flight (the velocity's vertical part reversed) is no release
    tb, ub = t[k:].copy(), uv[k:].copy()
    j = len(tb) // 5
    ub[j:, 1] = 2 * ub[j, 1] - ub[j:, 1]
    assert free_flight_start(tb, ub) == 0


@dataclass
class _Blob:
    u: float
    v: float
    major: float = 10.0


@dataclass
class _Det:
    frame: int
    t: float
    blob: _Blob


def _piece(frames: range, fps: float, start: tuple[float, float], vel: tuple[float, float]):
    return [_Det(k, k / fps, _Blob(start[0] + vel[0] * (k - frames[0]) / fps,
                                   start[1] + vel[1] * (k - frames[0]) / fps)) for k in frames]


def test_the_flights_tracklets_are_chained_and_a_stray_one_dropped():
    fps = 120.0
    vel = (900.0, -200.0)  # px/s
    flight_a = _piece(range(40, 60), fps, (100.0, 400.0), vel)
    # the disc hidden for 12 frames by a person, found again where its motion leads
    k0 = 72
    resume = (100.0 + vel[0] * (k0 - 40) / fps, 400.0 + vel[1] * (k0 - 40) / fps)
    flight_b = _piece(range(k0, 100), fps, resume, vel)
    # a hand confirmed during the wind-up, far from where the flight goes
    stray = _piece(range(0, 25), fps, (900.0, 600.0), (150.0, 20.0))
    chain = flight_chain([stray, flight_a, flight_b])
    assert [d.frame for d in chain] == [d.frame for d in flight_a + flight_b]
    # a longer stray tracklet that does not continue the flight still loses to the chain
    long_stray = _piece(range(0, 38), fps, (900.0, 600.0), (150.0, 20.0))
    assert flight_chain([long_stray, flight_a, flight_b]) == flight_a + flight_b


def test_an_arm_that_stopped_is_not_the_flight_that_came_later():
    """The arm's swing confirmed while the disc is held, its lock dropped when it slowed
    (stopped): a later flight elsewhere, even a shorter one, is the disc (720p seed 7 cam1 of
    the field scene: 12 arm detections in frames 4-24, the disc's 8 in 88-95)."""
    fps = 120.0
    arm = _piece(range(4, 25), fps, (1095.0, 324.0), (-60.0, 330.0))
    disc = _piece(range(88, 96), fps, (1024.0, 330.0), (-390.0, -40.0))
    assert flight_chain([arm, disc]) == arm  # the most detections win the chain
    assert flight_chain(drop_stopped([arm, disc], [True, False])) == disc
    # not stopped, or no flight after it: kept (a disc slowing along a line of sight)
    assert drop_stopped([arm, disc], [False, False]) == [arm, disc]
    assert drop_stopped([disc], [True]) == [disc]
    # a stopped lock that a later tracklet continues is the flight's (a person hid it)
    fly = _piece(range(40, 60), fps, (100.0, 400.0), (900.0, -200.0))
    on = _piece(range(66, 90), fps, (100.0 + 900.0 * 26 / fps, 400.0 - 200.0 * 26 / fps), (900.0, -200.0))
    assert drop_stopped([fly, on], [True, False]) == [fly, on]


def _disc(u: float, v: float, *, fit: bool = False) -> Blob:
    """A 30 px disc's blob at ``(u, v)``; a known disc's fit has no shape (minor nan)."""
    return Blob(u, v, 30.0, float("nan") if fit else 6.0, 10.0, 56.0, 0.0, 2.0, 140.0, 1.0, False)


def test_fits_between_a_cut_hold_and_the_flight_are_kept_where_they_lie_on_it():
    """A tracklet whose first three detections (frames 0, 1, 3) are the held disc 6 px off its
    flight's backward extrapolation (cut by release.flight_start), its flight measured from
    frame 8 (a quadratic in time, 0.3 px noise, 120 fps), and the known disc's fits in frames 2
    and 4-6: those after the hold's last detection that lie on the flight (5, 6) are kept; the
    one before it (2, on the flight's path) is not, nor the one off the flight by 3.5 px (4:
    within the fits' own gate, but off by flight_start's test: 8 % of the disc's 30 px)."""
    rng = np.random.default_rng(4)

    def path(k: int) -> np.ndarray:
        t = k / 120.0
        return np.array([100 + 1200 * t - 300 * t**2, 50 + 200 * t + 400 * t**2])

    assoc = DiscAssociator("cam0")
    dets = [Detection(k, k / 120.0, _disc(*(path(k) + [6.0, 0.0])), 1) for k in (0, 1, 3)]
    dets += [Detection(k, k / 120.0, _disc(*(path(k) + rng.normal(0, 0.3, 2))), 1)
             for k in range(8, 48)]
    off = np.array([0.0, 3.5])
    assert np.hypot(*off) < FIT_GATE_PX  # the fits' gate alone would take it
    fits = {2: path(2), 4: path(4) + off, 5: path(5) + rng.normal(0, 0.3, 2),
            6: path(6) + rng.normal(0, 0.3, 2)}
    dets += [Detection(k, k / 120.0, _disc(*uv, fit=True), 1) for k, uv in fits.items()]
    assoc.result.detections = sorted(dets, key=lambda d: d.frame)
    res = assoc.finish()
    assert [d.frame for d in res.held] == [0, 1, 3]
    assert [d.frame for d in res.detections] == [5, 6] + list(range(8, 48))


def test_the_gaps_follow_the_detections_moved_to_the_hold_after_finish():
    """A first tracklet (frames 0-19, none at 2) whose first 10 detections are a held swing
    off the flight, chained to a second from frame 23, in a clip read to frame 95: the
    association keeps both (the first too short for its own hold test), then detection's
    release split (:func:`tracking.detect_video._split_release`) moves the swing to ``held``.
    The gaps are those between the detections left (none of the hold at 1-3) and one at the
    end from the last detection."""
    from tracking.detect_video import _split_release

    rng = np.random.default_rng(1)

    def path(k: int) -> np.ndarray:
        t = k / 120.0
        return np.array([100 + 1200 * t - 300 * t**2, 50 + 200 * t + 400 * t**2])

    dets = []
    for k in [*range(0, 2), *range(3, 20), *range(23, 90)]:
        uv = path(k) + rng.normal(0, 0.3, 2)
        if k < 10:  # the swing: an arc off the flight, shrinking to the release
            uv += 15.0 * np.array([np.cos(0.6 * k), np.sin(0.6 * k)]) * (10 - k) / 10
        dets.append(Detection(k, k / 120.0, _disc(*uv), 1 if k < 20 else 2))
    assoc = DiscAssociator("cam0")
    assoc.result.detections, assoc.result.last_frame = dets, 95
    ct = assoc.finish()
    assert [(g["from_frame"], g["to_frame"]) for g in ct.gaps][0] == (1, 3)  # the hold's, for now
    _split_release(ct, max_accel=110.0)
    frames = [d.frame for d in ct.detections]
    assert ct.held and frames[0] >= 10
    assert [(g["from_frame"], g["to_frame"]) for g in ct.gaps] == [(19, 23), (89, None)]
    assert ct.gaps[0]["missing_frames"] == 3 and ct.gaps[-1]["missing_frames"] == 6
    assert ct.gaps[-1]["at_end"]
