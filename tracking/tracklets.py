"""One flight from a camera's tracklets: the longest chain of tracklets that continue each other.

Each confirmation of the association starts a *tracklet*; a lock that is lost (the disc hidden
by a person, too faint for a few frames) and found again gives several tracklets of the one
flight, each starting where the one before, carried on by its own motion, would be. A
tracklet on something else (a person's hand confirmed during the wind-up) starts somewhere
the flight's motion does not lead to. The chain with the most detections whose consecutive
tracklets link is kept; the rest are dropped.

A tracklet whose lock was dropped because what it followed stopped flying is not the flight
when a later tracklet does not continue it (:func:`drop_stopped`: the thrower's arm confirmed
during the swing, a shorter flight of the disc after it).

Then single detections off the flight (a jump to the thrower's hand beside the released disc,
to a person over a half-hidden disc) are dropped: :func:`drop_jumps`.

Link test: each tracklet's end facing the gap (at most :data:`FIT_LAST` detections) is fitted
by a polynomial in time (a line below 6 detections, else a quadratic) and extrapolated over
the gap to the other's first (last) detection; they link if either extrapolation is off by
less than ``3 px + LINK_MAJORS * length + a gap^2 / 2``, over a gap of at most
:data:`MAX_GAP_S`, ``a`` an acceleration the fit may miss: the disc's length (its major axis
is its diameter at its range, however tilted) times :data:`UNMODELLED_ACCEL_LENGTHS` per s^2
(0.5 g over a 0.27 m disc). A hand or a person that the association followed for a while moves
elsewhere than the flight: a tracklet of theirs does not link to the disc's, and the
flight's tracklets win on their detections.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Protocol

import numpy as np

FIT_LAST = 24  # detections of a tracklet's end fitted for extrapolation
LINK_MAJORS = 0.5  # allowed extrapolation error in the disc's lengths ...
UNMODELLED_ACCEL_LENGTHS = 18.0  # ... plus 0.5 g of acceleration the fit misses over the gap, lengths / s^2
MAX_GAP_S = 0.5  # s: a longer gap breaks the chain (a person hides the disc for less)


class _Det(Protocol):
    frame: int
    t: float
    blob: object


def _uv(d: _Det) -> np.ndarray:
    return np.array([d.blob.u, d.blob.v])


def extrapolated(dets: Sequence[_Det], t: float) -> np.ndarray:
    """Position at time ``t`` (s) of a polynomial in time fitted to ``dets`` (a line below 6
    detections, a quadratic from 6; the last position for one), px."""
    uv = np.array([_uv(d) for d in dets])
    if len(dets) < 2:
        return uv[-1]
    ts = np.array([d.t for d in dets]) - dets[-1].t
    coef = np.polyfit(ts, uv, 1 if len(dets) < 6 else 2)
    return np.array([np.polyval(coef[:, k], t - dets[-1].t) for k in range(2)])


def link_tolerance(major: float, gap: float) -> float:
    """How far (px) a tracklet's end extrapolated over ``gap`` (s) may miss the detection it
    continues to, for a disc ``major`` px long (see the module)."""
    major = major if math.isfinite(major) else 10.0
    return 3.0 + LINK_MAJORS * major + 0.5 * UNMODELLED_ACCEL_LENGTHS * major * gap**2


def links(a: Sequence[_Det], b: Sequence[_Det]) -> bool:
    """Whether tracklet ``b`` (later) continues tracklet ``a``'s motion (see the module)."""
    gap = b[0].t - a[-1].t
    if not 0.0 < gap <= MAX_GAP_S:
        return False
    majors = [d.blob.major for d in list(a[-FIT_LAST:]) + list(b[:FIT_LAST])]
    tol = link_tolerance(float(np.median(majors)), gap)
    forward = np.hypot(*(_uv(b[0]) - extrapolated(a[-FIT_LAST:], b[0].t)))
    backward = np.hypot(*(_uv(a[-1]) - extrapolated(b[:FIT_LAST], a[-1].t)))
    return bool(min(forward, backward) < tol)


def flight_chain(tracklets: Sequence[Sequence[_Det]]) -> list[_Det]:
    """Detections of the longest chain (most detections) of linking tracklets, frame order.

    ``tracklets`` in order of their first frame, each in frame order, not overlapping.
    """
    n = len(tracklets)
    if n == 0:
        return []
    best = [len(t) for t in tracklets]  # most detections of a chain ending with tracklet i
    prev = [-1] * n
    for j in range(n):
        for i in range(j):
            if best[i] + len(tracklets[j]) > best[j] and links(tracklets[i], tracklets[j]):
                best[j], prev[j] = best[i] + len(tracklets[j]), i
    j = int(np.argmax(best))
    chain: list[_Det] = []
    while j >= 0:
        chain[:0] = list(tracklets[j])
        j = prev[j]
    return chain


def drop_stopped(tracklets: Sequence[Sequence[_Det]], stopped: Sequence[bool]) -> list[Sequence[_Det]]:
    """The tracklets without those whose lock was dropped because what it followed stopped
    flying (``stopped``, one flag per tracklet) when a later tracklet, after its end, does not
    continue it (:func:`links`): the disc flew on elsewhere, so what stopped was not the disc
    (the thrower's arm at the end of its swing, confirmed while the disc was held). A stopped
    tracklet with no later flight is kept (a disc flying along a camera's line of sight slows
    in its image)."""
    return [a for a, stop in zip(tracklets, stopped, strict=True)
            if not (stop and any(b[0].frame > a[-1].frame and not links(a, b) for b in tracklets))]


JUMP_WINDOW = 4  # detections each side fitted to judge one
JUMP_SIGMAS = 6.0  # robust spreads of the residuals beyond which a detection is a jump


def drop_jumps(dets: Sequence[_Det]) -> list[_Det]:
    """The detections without those off the flight: each is compared with a quadratic in time
    fitted to its :data:`JUMP_WINDOW` neighbours each side (within 0.1 s; at the track's ends,
    the ``2 JUMP_WINDOW`` nearest on one side); one off it by more
    than :data:`JUMP_SIGMAS` robust spreads of all such residuals and by more than
    max(3 px, a quarter of its length) is dropped."""
    n = len(dets)
    if n < 2 * JUMP_WINDOW + 1:
        return list(dets)
    t = np.array([d.t for d in dets])
    uv = np.array([_uv(d) for d in dets])
    res = np.full(n, np.nan)
    for i in range(n):
        # at a track's end its neighbours are on one side: extrapolated from the next ones
        lo = max(0, min(i - JUMP_WINDOW, n - 1 - 2 * JUMP_WINDOW))
        j = [k for k in range(lo, min(n, lo + 2 * JUMP_WINDOW + 1))
             if k != i and abs(t[k] - t[i]) <= 0.1]
        if len(j) < JUMP_WINDOW + 1:
            continue
        coef = np.polyfit(t[j] - t[i], uv[j], 2)
        res[i] = float(np.hypot(*(uv[i] - coef[-1])))
    ok = np.isfinite(res)
    if not ok.any():
        return list(dets)
    spread = 1.4826 * float(np.median(res[ok]))
    keep = [d for d, r in zip(dets, res, strict=True)
            if not (r > JUMP_SIGMAS * spread and r > max(3.0, 0.25 * d.blob.major))]
    return keep
