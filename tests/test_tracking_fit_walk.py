"""The walks of the known disc's fits (:func:`tracking.fit_walk.fit_gaps`), backwards and
forwards, and the walk forward from a lost lock's last detection
(:meth:`tracking.associate.DiscAssociator._fit_ahead`).

The fit itself (:func:`tracking.fit_walk.fit_known`) is replaced by one that finds the disc
where it is offered (frame: centre), taken only inside the walk's gate as the real one is; the
truth is the disc's path, a quadratic in time at 60 frames/s. The real fit on rendered footage
is checked in ``tests/test_tracking_field.py``.
"""

import math

import pytest

import tracking.fit_walk as fit_walk
from tracking.associate import DiscAssociator
from tracking.detect import Blob
from tracking.fit_walk import FIT_MISSES, fit_gaps, fitted
from tracking.hypothesis import GATE_CHI2, Detection, Hypothesis

FPS = 60.0
MAJOR = 30.0


def path(frame: int) -> tuple[float, float]:
    """The disc's centre, px: 9 px per frame along u, falling 600 px/s^2 along v."""
    t = frame / FPS
    return 100.0 + 540.0 * t, 200.0 + 300.0 * t * t


def blob(u: float, v: float, *, fit: bool = False) -> Blob:
    """A disc of MAJOR px at ``(u, v)``; a fit has no shape (``minor`` nan)."""
    return Blob(u=u, v=v, major=MAJOR, minor=math.nan if fit else 6.0, angle=0.0, m_uu=56.0,
                m_uv=0.0, m_vv=2.2, area=140.0, solidity=1.0, touches_border=False)


def measured(frames) -> list[Detection]:
    return [Detection(f, f / FPS, blob(*path(f)), tracklet=1) for f in frames]


@pytest.fixture
def offer(monkeypatch):
    """``offer(dict frame -> (u, v))``: the fit finds the disc there, inside the walk's gate."""
    def install(offered: dict[int, tuple[float, float]]) -> None:
        def fit_known(h: Hypothesis, fg, *, sensitivity: float) -> Blob | None:
            if fg not in offered:
                return None
            b = blob(*offered[fg], fit=True)
            return b if h.innovation(b) < GATE_CHI2 else None
        monkeypatch.setattr(fit_walk, "fit_known", fit_known)
    return install


def walk(dets: list[Detection], frames: range, step: int) -> list[int]:
    kw = dict(n_from=24, sigma_px=1.0, q_px=1e7, sensitivity=0.5, step=step)
    return [d.frame for d in fit_gaps(dets, [(f, f / FPS, f) for f in frames], **kw)]


def test_the_walks_each_way_end_after_misses_and_at_the_next_detection(offer):
    # the disc offered everywhere but in 14-15 (FIT_MISSES frames) and 28-29 (one frame apart)
    offer({f: path(f) for f in range(40) if f not in (14, 15, 28)})
    assert FIT_MISSES == 2
    # forward from 0-9: 10-13, then two misses end the walk (16 not reached)
    assert walk(measured(range(10)), range(10, 20), +1) == [10, 11, 12, 13]
    # backwards from 20-29: 19-16, then two misses (13 not reached)
    assert sorted(walk(measured(range(20, 30)), range(20), -1)) == [16, 17, 18, 19]
    # forward from 30-34 up to the next detection at 38; backwards from 38 down to 35
    dets = measured(list(range(30, 35)) + list(range(38, 45)))
    assert walk(dets, range(30, 45), +1) == [35, 36, 37]
    assert sorted(walk(dets, range(30, 45), -1)) == [35, 36, 37]
    # one miss (28) does not end a walk
    assert walk(measured(range(20, 27)), range(27, 32), +1) == [27, 29, 30, 31]


def test_a_fit_off_the_disc_is_not_taken_by_the_walk(offer):
    # a piece of a person 12 px beside the disc's path at 12: outside the walk's gate; 13 is
    # the disc again, one miss later
    offer({10: path(10), 11: path(11), 12: (path(12)[0], path(12)[1] + 12.0), 13: path(13)})
    assert walk(measured(range(10)), range(10, 20), +1) == [10, 11, 13]


def test_a_lost_lock_is_walked_forward_from_its_last_detection(offer):
    # the lock follows the disc in 10-29; in 30-35 its looks find nothing (the disc's outline
    # merges with a person's about to hide it); the fit finds the disc in 30-32, the person
    # hides it from 33 on. The lock is dropped after 6 misses (frame 35)
    offer({f: path(f) for f in (30, 31, 32)})
    assoc = DiscAssociator("cam0", size_range=(4, 60), max_misses=6)
    dets = measured(range(10, 30))
    lock = Hypothesis(dets[0], sigma_px=1.0, q_px=1e7)
    for d in dets[1:]:
        lock.predict(d.t)
        lock.accept(d)
    assoc.locked, assoc._tracklet, assoc.result.detections = lock, 1, list(dets)
    assoc._find = lambda h, fg, manoeuvre=True, near=None: None
    for f in range(30, 36):
        assoc.process(f, f / FPS, f)  # the "Foreground" is the frame index
    assert assoc.locked is None
    track = assoc.finish()
    fits = [d for d in track.detections if fitted(d)]
    assert [d.frame for d in fits] == [30, 31, 32]
    for d in fits:
        assert math.hypot(d.blob.u - path(d.frame)[0], d.blob.v - path(d.frame)[1]) < 1e-9
    assert [d.frame for d in track.detections if not fitted(d)] == list(range(10, 30))
