"""Whole-frame search: cheap coarse candidates first, ranked, so that only a few are measured.

The coarse foreground (:meth:`tracking.background.Foreground.coarse_mask`, 1/4 resolution)
is split into connected components; each is judged on what is known about a disc before any
full-resolution work: its extent must fit the plausible disc size (a motion-blurred streak may
be longer by its blur), its area must be more than a speck. Survivors are ranked (near a
hypothesis' prediction first, then the most compact; last, those where something that does
not fly was found lately) and at most ``max_candidates`` are kept:
whatever the clutter (a crowd, swaying trees), a frame costs a bounded amount.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from .background import Foreground

BLUR_ALLOWANCE = 2.0  # a candidate may be this many times the largest disc long (motion blur)


@dataclass(frozen=True)
class Candidate:
    """A coarse foreground component, full-resolution px.

    Attributes
    ----------
    box : (x0, y0, x1, y1)
        Region to measure at full resolution (the component's box, padded).
    u, v : float
        The component's centroid.
    extent : float
        Longest side of its bounding box.
    fill : float
        Component area / bounding-box area (about pi/4 for an ellipse, less for an L or a
        limb with a foot).
    """

    box: tuple[int, int, int, int]
    u: float
    v: float
    extent: float
    fill: float


def coarse_candidates(fg: Foreground, *, size_range: tuple[float, float] = (4.0, 1e9),
                      near: list[tuple[float, float, float]] = (),
                      avoid: list[tuple[float, float, float]] = (),
                      max_candidates: int = 8) -> tuple[list[Candidate], int]:
    """Disc candidates of one frame from its coarse foreground.

    Parameters
    ----------
    fg : Foreground
    size_range : (float, float)
        Plausible full major axis of the disc, px.
    near : list of (u, v, radius)
        Predicted positions (px) of hypotheses being followed: candidates within ``radius`` of
        one are ranked first.
    avoid : list of (u, v, radius)
        Where something measured lately was found not to fly like a disc (a person's head, a
        swaying branch): candidates centred within ``radius`` of one are ranked last.
    max_candidates : int
        At most this many candidates are returned.

    Returns
    -------
    (list of Candidate, int)
        The ranked candidates kept, and how many passed the size test in all.
    """
    s = fg.bg.low_scale
    mask = fg.coarse_mask()
    n, stats, cents = components(mask)
    lo, hi = size_range
    ranked = []
    for i in range(1, n):
        x, y, w, h, area = (int(a) for a in stats[i])
        extent = max(w, h) * s
        if area * s * s < 4.0 or extent < lo - 2 * s or extent > BLUR_ALLOWANCE * hi + 2 * s:
            continue
        u, v = (float(c) * s + (s - 1) / 2 for c in cents[i])
        fill = area / float(w * h)
        close = any(math.hypot(u - pu, v - pv) < r + 0.5 * extent for pu, pv, r in near)
        known = not close and any(math.hypot(u - pu, v - pv) < r for pu, pv, r in avoid)
        pad = s + 2
        box = (x * s - pad, y * s - pad, (x + w) * s + pad, (y + h) * s + pad)
        # small components (a few coarse px) have no meaningful shape: rank them as compact
        shape = fill if min(w, h) >= 4 else 1.0
        # (ties broken by position: OpenCV's parallel labelling may number components in any
        # order)
        ranked.append(((0 if close else 2 if known else 1, -shape, -area, y, x),
                       Candidate(box, u, v, float(extent), fill)))
    ranked.sort(key=lambda r: r[0])
    return [c for _, c in ranked[:max_candidates]], len(ranked)


def components(mask: np.ndarray) -> tuple[int, np.ndarray, np.ndarray]:
    """``cv2.connectedComponentsWithStats(mask, connectivity=8)``'s count, stats and centroids
    (rows 1.. the components; row 0, the background's, is not filled in), labelled in the
    bounding box of the mask's non-zero pixels only.

    Same values to the last bit: OpenCV's centroids are exact integer coordinate sums divided
    by the area, so the box's centroids are turned back into sums (exact below 2^50), moved
    by the box's corner and divided again. A sparse coarse mask (1/4 resolution: a few
    moving things) costs ~0.1 ms instead of ~1 ms (the statistics pass runs over the whole
    label image). The order of the labels may differ from the whole image's (OpenCV's
    parallel labelling numbers them in any order too).
    """
    x0, y0, w, h = cv2.boundingRect(mask)
    stats = np.zeros((1, 5), np.int32)
    cents = np.zeros((1, 2), np.float64)
    if w == 0:
        return 1, stats, cents
    n, _, st, ce = cv2.connectedComponentsWithStats(mask[y0:y0 + h, x0:x0 + w], connectivity=8)
    st[:, 0] += x0
    st[:, 1] += y0
    area = st[:, 4:5].astype(np.float64)
    ce = (np.rint(ce * area) + area * np.array([x0, y0], np.float64)) / area
    return n, np.vstack([stats, st[1:]]), np.vstack([cents, ce[1:]])


def box_around(u: float, v: float, half: float) -> tuple[int, int, int, int]:
    """Square box of half-width ``half`` px about ``(u, v)`` (integer px, not clipped)."""
    return (int(math.floor(u - half)), int(math.floor(v - half)), int(math.ceil(u + half)),
            int(math.ceil(v + half)))
