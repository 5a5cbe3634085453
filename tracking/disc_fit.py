"""The disc measured where a followed track says it is, with its known image size and colour.

Beside the thrower's follow-through hand right after the release, the disc's pixels merge with
the hand's in the foreground: no separate blob of the disc's size is there to measure. A track
followed backwards (the walk of fits, :mod:`tracking.fit_walk`) knows what it looks
for: the disc's image length, width and direction from its later detections, its colour key,
and where it should be. :func:`fit_known_disc` slides an anti-aliased ellipse of that size and
direction over the key coverage (:func:`tracking.detect.key_coverage`: each pixel's share of
the key in a mix with the background model) near the prediction, scoring

    s(c) = sum_p T(p - c) [a(p) - LAMBDA * b(p)]

with ``T`` the template, ``a`` the key coverage and ``b`` 1 where the pixel is plain background
(not foreground, no coverage): the disc is not where the background shows. The hand's pixels
(foreground, not the key's colour: the disc in front of them is no mix with the background
model) weigh 0 either way, so the part of the disc outside the hand fixes the fit and the
template's known length places the centre: the centroid of the places scoring within
:data:`UNIQUE_MARGIN` of the best (weighted by how far above that they score; the hand leaves
a ridge along the disc's axis). The fit is taken only where the key covers at least
:data:`MIN_SHARE` of the track's own coverage (a disc still in the hand, mostly hidden, is not)
and where the places scoring within :data:`UNIQUE_MARGIN` of it and connected to it reach
no farther than :data:`UNIQUE_PX` or :data:`UNIQUE_SHARE` of the disc's length (the larger)
from it (the fit's place is fixed by the disc, not by the hand). Nothing is asked of what lies
beside the fit: a thin disc (edge-on, under ~2 px wide: chroma is half resolution) with
nothing beside it has no measured blob either. That the fit is not of the disc still in the
hand is the release's to say (:meth:`tracking.associate.DiscAssociator.finish` keeps no fit
before a hold's last detection or a release the deep look back found, and between a hold and
the flight only those on the flight: :func:`tracking.release.fits_on_flight`).

Pixel convention: OpenCV, pixel ``(u, v)`` is the centre of column ``u``, row ``v``; the
returned centre is in the background's image frame (the frame's registration shift removed),
as :func:`tracking.detect.measure_blobs`' are.
"""

from __future__ import annotations

import functools
import math

import cv2
import numpy as np

from .background import Foreground
from .candidates import box_around
from .detect import Blob, key_coverage

LAMBDA = 0.5  # weight of a plain background pixel under the template against a fully keyed one
MIN_SHARE = 0.25  # least key coverage under the fit, as a share of the track's own (Blob.area)
MIN_WIDTH = 2.0  # px: the least template width (chroma is half resolution: ~2 px of blur)
UNIQUE_PX = 3.0  # px: no place farther than this (or UNIQUE_SHARE of the disc's length, the
UNIQUE_SHARE = 0.15  # larger) from the best fit scores nearly as well
UNIQUE_MARGIN = 0.05  # share of the best fit's score that is "nearly as well"
SUPERSAMPLE = 4  # template rendered at this many sub-pixels per pixel, then averaged


@functools.lru_cache(maxsize=32)
def template(length: float, width: float, angle: float) -> np.ndarray:
    """Anti-aliased filled ellipse of full axes ``length`` x ``max(width, MIN_WIDTH)`` (px), its
    major axis at ``angle`` (deg, +u towards +v), centred in an odd square (float32, read-only).
    Arguments are rounded by the caller (the cache's key)."""
    half = int(math.ceil(length / 2 + 2))
    n = 2 * half + 1
    ss = SUPERSAMPLE
    y, x = (np.mgrid[0:n * ss, 0:n * ss] + 0.5) / ss - (half + 0.5)
    th = math.radians(angle)
    along = x * math.cos(th) + y * math.sin(th)
    across = -x * math.sin(th) + y * math.cos(th)
    a, b = length / 2, max(width, MIN_WIDTH) / 2
    inside = ((along / a) ** 2 + (across / b) ** 2 <= 1.0).astype(np.float32)
    t = cv2.resize(inside, (n, n), interpolation=cv2.INTER_AREA)
    t.setflags(write=False)
    return t


def fit_known_disc(fg: Foreground, u: float, v: float, radius: float, *, length: float,
                   width: float, angle: float, area: float,
                   key: tuple[float, float, float, float], sensitivity: float = 0.5) -> Blob | None:
    """The disc of known image size and colour nearest its expected place, or None.

    Parameters
    ----------
    fg : Foreground
        The frame against its background.
    u, v : float
        Expected centre, px (the background's image frame).
    radius : float
        Search radius about it, px (the track's gate).
    length, width, angle : float
        The disc's image major and minor axes (px) and major-axis direction (deg, +u towards
        +v), from the track's detections.
    area : float
        The track's own coverage (``Blob.area``, px^2): the fit needs :data:`MIN_SHARE` of it.
    key : (Y, U, V, tol)
        The track's colour key (:meth:`tracking.hypothesis.Hypothesis.chroma`), DN.
    sensitivity : float
        Threshold scale of the foreground (what is plain background).

    Returns
    -------
    Blob or None
        ``u, v`` the fit's centre; ``major, minor, angle`` the template's (``minor`` nan: no
        shape was measured, the attitude takes none); ``area`` the key coverage under the fit;
        ``keyed`` and ``partial`` (no size for depth). None where the key covers too little.
    """
    if not (length > 0 and area > 0 and math.isfinite(angle)):
        return None
    tpl = template(round(length, 1), round(width, 1), round(angle % 180.0, 0))
    half_t = tpl.shape[0] // 2
    du, dv = fg.shift
    fu, fv = u + du, v + dv  # the frame's own pixels
    h, w = fg.shape
    # the box holds the template about every place within the radius and the reach beyond
    reach = max(UNIQUE_PX, UNIQUE_SHARE * length)  # px (the ridge's largest extent)
    x0, y0, x1, y1 = box_around(fu, fv, radius + half_t + reach + 2)
    if x0 < 0 or y0 < 0 or x1 > w or y1 > h:
        return None  # the disc at the image edge: cut off
    patch = fg.patch((x0, y0, x1, y1), sensitivity=sensitivity)
    if patch.diff.shape[2] == 1:
        return None
    cover = key_coverage(patch, key, thr_y=sensitivity * fg.bg.thr_y)
    plain = ((patch.colour == 0) & (cover < 0.1)).astype(np.float32)
    score = cv2.filter2D(cover - LAMBDA * plain, -1, tpl, borderType=cv2.BORDER_CONSTANT)
    ys, xs = np.mgrid[y0:y1, x0:x1]
    inner = np.zeros(score.shape, bool)  # the template wholly inside the box
    inner[half_t:-half_t, half_t:-half_t] = True
    near = inner & (np.hypot(xs - fu, ys - fv) <= radius)
    if not np.any(near):
        return None
    i, j = np.unravel_index(np.argmax(np.where(near, score, -np.inf)), score.shape)
    if not score[i, j] > 0:
        return None
    window = np.s_[i - half_t:i + half_t + 1, j - half_t:j + half_t + 1]  # the template at the best
    under = float(np.sum(cover[window] * tpl))
    if under < MIN_SHARE * area:
        return None
    # the place the disc fixes: where the score is within UNIQUE_MARGIN of its best (a
    # template sliding into the hand, where every pixel weighs 0, scores nearly as well
    # along a ridge: the places connected to the best, within the radius or not), all
    # within max(UNIQUE_PX, UNIQUE_SHARE x length) of the best; the centre is that ridge's
    # centroid
    _, labels = cv2.connectedComponents((inner & (score >= (1.0 - UNIQUE_MARGIN) * float(score[i, j])))
                                        .astype(np.uint8), connectivity=8)
    top = labels == labels[i, j]
    if np.any(np.hypot(xs[top] - xs[i, j], ys[top] - ys[i, j]) > reach):
        return None
    wts = score[top] - (1.0 - UNIQUE_MARGIN) * float(score[i, j])  # > 0 at the best at least
    cu = float(np.sum(wts * xs[top]) / np.sum(wts)) - du
    cv = float(np.sum(wts * ys[top]) / np.sum(wts)) - dv
    nan = float("nan")
    return Blob(u=float(cu), v=float(cv), major=float(length), minor=nan, angle=float(angle % 180.0),
                m_uu=nan, m_uv=nan, m_vv=nan, area=under, solidity=1.0, touches_border=False,
                key_colour=tuple(float(k) for k in key[:3]), keyed=True, partial=True)
