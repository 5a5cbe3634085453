"""One flight from a camera's tracklets: the longest chain of tracklets that continue each other.

Each confirmation of the association starts a *tracklet*; a lock that is lost (the disc hidden
by a person, too faint for a few frames) and found again gives several tracklets of the one
flight, each starting where the one before, carried on by its own motion, would be. A
tracklet on something else (a person's hand confirmed during the wind-up) starts somewhere
the flight's motion does not lead to. The chain with the most detections whose consecutive
tracklets link is kept; the rest are dropped.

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
