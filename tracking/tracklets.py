"""One flight from a camera's tracklets: the longest chain of tracklets that continue each other.

Each confirmation of the association starts a *tracklet*; a lock that is lost (the disc hidden
by a person, too faint for a few frames) and found again gives several tracklets of the one
flight, each starting where the one before, carried on by its own motion, would be. A
tracklet on something else (a person's hand confirmed during the wind-up) starts somewhere
the flight's motion does not lead to. The chain with the most detections whose consecutive
tracklets link is kept; the rest are dropped.

Then single detections off the flight (a jump to the thrower's hand beside the released disc,
to a person over a half-hidden disc) are dropped: :func:`drop_jumps`.

Link test: a straight line in time fitted to the earlier tracklet's last detections (at most
:data:`FIT_LAST`; a short tracklet's acceleration is too noisy to extrapolate over a gap) is
extrapolated to the later one's first detection; they link if it is off by less than
:data:`LINK_MAJORS` of the disc's length plus :data:`LINK_FRACTION` of the distance the disc
moved over the gap (the flight's curvature), over a gap of at most :data:`MAX_GAP_S`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Protocol

import numpy as np

FIT_LAST = 10  # detections of a tracklet's end fitted for extrapolation
LINK_MAJORS = 3.0  # allowed extrapolation error in the disc's lengths ...
LINK_FRACTION = 0.3  # ... plus this fraction of the distance moved over the gap
MAX_GAP_S = 0.5  # s: a longer gap breaks the chain (a person hides the disc for less)


class _Det(Protocol):
    frame: int
    t: float
    blob: object


def _uv(d: _Det) -> np.ndarray:
    return np.array([d.blob.u, d.blob.v])


def links(a: Sequence[_Det], b: Sequence[_Det]) -> bool:
    """Whether tracklet ``b`` (later) continues tracklet ``a``'s motion (see the module)."""
    if not 0.0 < b[0].t - a[-1].t <= MAX_GAP_S:
        return False
    end = a[-FIT_LAST:]
    t = np.array([d.t for d in end]) - end[-1].t
    uv = np.array([_uv(d) for d in end])
    deg = min(1, len(end) - 1)
    tb = b[0].t - end[-1].t
    if deg < 1:
        pred, speed = uv[-1], 0.0
    else:
        coef = np.polyfit(t, uv, deg)
        pred = np.array([np.polyval(coef[:, k], tb) for k in range(2)])
        vel = np.array([np.polyval(np.polyder(coef[:, k]), 0.0) for k in range(2)])
        speed = float(np.hypot(*vel))
    major = float(np.median([d.blob.major for d in end]))
    major = major if math.isfinite(major) else 10.0
    return bool(np.hypot(*(_uv(b[0]) - pred)) < LINK_MAJORS * major + LINK_FRACTION * speed * tb)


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
