"""The look back's size test after a miss (:meth:`tracking.associate.DiscAssociator._look_back`).

Beside the follow-through hand the gate grown by the look back's misses reaches the hand, and
its pieces beside the disc pass the lock's size tolerance (``SIZE_TOL``). After a miss a blob
is taken only within the second looks' (``FALLBACK_SIZE_TOL``). The blobs are given (the
measurement ``_find`` replaced), on a straight track at 10 px per frame; truth: where they are
put.
"""

import math

import pytest

from tracking.associate import COAST_S, FALLBACK_SIZE_TOL, HELD_SHORT, DiscAssociator
from tracking.detect import Blob
from tracking.hypothesis import SIZE_TOL, Detection

FPS = 60.0
MAJOR = 30.0


def blob(frame: int, major: float = MAJOR) -> Blob:
    """A disc of ``major`` px on the track (u = 10 px per frame, v = 200), area in proportion."""
    return Blob(u=100.0 + 10.0 * frame, v=200.0, major=major, minor=6.0, angle=0.0, m_uu=56.0,
                m_uv=0.0, m_vv=2.2, area=140.0 * major / MAJOR, solidity=1.0,
                touches_border=False)


def look_back(offered: dict[int, Blob]) -> list[int]:
    """Frames the look back on confirmation takes from the track's frames 20-25, offered
    ``offered`` (frame: blob) in frames 0-19 (nothing elsewhere)."""
    assoc = DiscAssociator("cam0", size_range=(4, 60))
    dets = [Detection(f, f / FPS, blob(f)) for f in range(20, 26)]
    frames = [(f, f / FPS, f) for f in range(20)]  # the "Foreground" is the frame index
    assoc._find = lambda h, fg, manoeuvre=False, near=None: offered.get(fg)
    return [d.frame for d in assoc._look_back(dets, frames)]


# a piece of the hand: the disc's place, a length within the lock's tolerance, outside the
# second looks'
SHORT = MAJOR * math.exp(-0.5 * (SIZE_TOL + FALLBACK_SIZE_TOL))


def test_after_a_miss_a_short_blob_is_not_taken():
    assert look_back({19: blob(19), 17: blob(17, SHORT), 16: blob(16)}) == [16, 19]


def test_without_a_miss_the_lock_tolerance_holds():
    assert look_back({19: blob(19), 18: blob(18, SHORT), 17: blob(17)}) == [17, 18, 19]


@pytest.mark.parametrize("major", [MAJOR * 0.85, MAJOR, MAJOR * 1.2])
def test_after_a_miss_the_disc_of_its_size_is_taken(major):
    assert look_back({19: blob(19), 17: blob(17, major)}) == [17, 19]


def deep_look_back(offered: dict[int, Blob], *, major: float) -> tuple[list[int], int]:
    """Frames the deep look back takes from the tracklet's frames 40-47 (the disc ``major``
    px there), offered ``offered`` in frames 0-39, and the frame it marks as the release."""
    assoc = DiscAssociator("cam0", size_range=(4, 60))
    dets = [Detection(f, f / FPS, blob(f, major)) for f in range(40, 48)]
    frames = [(f, f / FPS, f) for f in range(40)]
    assoc._find = lambda h, fg, manoeuvre=False, near=None: offered.get(fg)
    found = [d.frame for d in assoc._look_back(dets, frames, deep=True, coast_s=COAST_S)]
    return found, assoc._released


def test_after_a_coast_the_disc_is_compared_with_its_own_length_there():
    # the disc flies towards the camera: 34 px long in the tracklet (frames 40-47), hidden by a
    # person in 30-39 (a coast of 1/6 s), in 20-29 shorter the further back (31 px at 29,
    # within e^HELD_SHORT of the tracklet's, down to 27.8 px at 20: 0.2 shorter than it, as
    # the disc in the hand is); in 18-19 the hand still holds it, hiding part of it (a further
    # e^-0.2 shorter than the disc just released)
    length = {f: 31.0 * math.exp(-0.012 * (29 - f)) for f in range(20, 30)}
    held = length[20] * math.exp(-2 * HELD_SHORT)
    offered = {f: blob(f, m) for f, m in length.items()} | {f: blob(f, held) for f in (18, 19)}
    assert math.log(length[29] / 34.0) > -HELD_SHORT > math.log(length[28] / 34.0)
    found, released = deep_look_back(offered, major=34.0)
    assert found == list(range(20, 30))  # the whole flight before the person, none held
    assert released == 20  # the release where the hand begins, not at the person
