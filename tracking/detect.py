"""Measurement of disc-like blobs in one frame against the background (OpenCV only).

Foreground (:mod:`tracking.background`): any colour channel outside its background envelope.
Blobs: external contours of the foreground in a full-resolution box; each is measured:

* ``cv2.fitEllipse`` on the contour gives a first ellipse (and rejects shapes that are not one),
* the sub-pixel centre and axes come from intensity-weighted moments of the coverage
  ``alpha``, the fraction of each pixel the disc covers: with ``d(p) = I(p) - B(p)`` the
  difference from the background, a pixel covering a fraction ``alpha`` of a disc whose local
  colour differs by ``d(q)`` differs by ``alpha d(q)``, so ``alpha = d(p) / d(q)``. For the
  centre and the axes (``Blob.u, v, major, minor, angle``), ``q`` is the nearest fully
  covered pixel (a disc of several colours, or with a print or holes, weighs its whole core
  fully). For the moments motion blur is removed from (``Blob.m_uu, m_uv, m_vv``), ``d(q) =
  C - B(p)`` with ``C`` one colour for the blob (the core's median) and ``B(p)`` the pixel's
  own background: that coverage is linear in the image, so blur (the sharp image averaged
  along the disc's path) blurs it the same way and adds exactly the path's ``l l^T / 12`` to
  its moments (:func:`tracking.detect_video.deblurred_axes`); a band of another colour (the
  rim) is weighted by its contrast against the body's in both. Luma gives ``alpha`` where the
  reference's luma contrast is usable (> 8 DN), else the colour difference vector does,
  ``alpha = <d(p), d(q)> / |d(q)|^2`` (a disc whose luma matches the background's, or one
  whose contrast changes sign across it). This handles anti-aliased edges exactly: a filled
  ellipse with semi-axes ``a, b`` has second central moments ``a^2/4, b^2/4`` along its axes,
  so ``a = 2 sqrt(lambda_max)``;
* the apparent size (``size``, single-camera depth) comes from the second moments of the filled
  outline (the foreground blob): a band of the disc whose luma is close to the background's
  (a coloured rim on grass) counts fully there, where the coverage weights it by its contrast
  against the body's and shortens the axes (~11 % for the synthetic disc's rim seen open). A
  blob outlined by colour has its outline where the coverage reaches 1/2 (the chroma's half
  resolution spreads a threshold's outline by a pixel or two).
* with a colour key (a locked track's learned colour, ``measure_blobs(key=)``) a blob is
  outlined where the pixels are a mix of the key ``K`` and the background, and its coverage
  is each pixel's share of ``K`` in a mix with what is behind it (the colour just outside the
  blob: a hand, a shirt, else the background model), ``F = L + alpha (K - L)``, from chroma,
  with luma only to reject what is no such mix: a hand or a shirt touching the disc does not
  move its centre.

Pixel convention: OpenCV, pixel ``(u, v)`` is the centre of column ``u``, row ``v``.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import cv2
import numpy as np

from .background import Foreground, Patch


@dataclass(frozen=True)
class Blob:
    """A measured foreground blob, pixels (distorted image coordinates).

    Attributes
    ----------
    u, v : float
        Sub-pixel centre (coverage-weighted centroid), px.
    major, minor : float
        Full axis lengths of the ellipse with the blob's second moments, px.
    angle : float
        Direction of the major axis, degrees from +u towards +v, in [0, 180).
    m_uu, m_uv, m_vv : float
        Second central moments of the coverage linear in the image (one reference colour,
        see the module docstring), px^2: motion blur adds exactly its path's ``l l^T / 12``
        to them (:func:`tracking.detect_video.deblurred_axes`).
    size : float
        Full major axis of the ellipse with the filled outline's second moments, px: the
        apparent diameter (see the module docstring).
    s_uu, s_uv, s_vv : float
        The filled outline's second central moments, px^2 (motion-blur correction of ``size``).
    contrast : float
        Mean length of the difference vector from the background over the blob, DN.
    colour : tuple of float
        The frame's mean value over the blob per channel (Y, U, V or Y), DN.
    key_colour : tuple of float
        The frame's mean (Y, U, V) over the blob's most coloured quarter of pixels (largest
        chroma difference from the background), DN: the disc's own colour, which the mean
        ``colour`` of a thin disc dilutes with its edge's half-resolution chroma. Empty
        without colour.
    keyed : bool
        Whether the blob was outlined and measured by a colour key (``measure_blobs(key=)``).
    bridged : bool
        Whether its keyed outline was joined from pieces by ``measure_blobs(bridge=)``.
    partial : bool
        Whether its outline may not hold the whole disc: bridged, or keyed with more than
        half (:data:`KEY_BESIDE`) of the ring :data:`KEY_RING` px outside it foreground (the
        thrower's hand or shirt: the part of the disc in front of them is not a mix of the key
        and the background model and is not outlined). Its centre is measured from the key's
        coverage as any keyed blob's; its ``size`` is not the disc's (``track`` takes none).
    area : float
        Coverage sum, px^2 (equals the ellipse area ``pi a b`` for a clean disc).
    solidity : float
        Contour area / fitted-ellipse area (1 for an ellipse).
    touches_border : bool
        Whether the blob reaches the image edge (then it is cut off and biased).
    """

    u: float
    v: float
    major: float
    minor: float
    angle: float
    m_uu: float
    m_uv: float
    m_vv: float
    area: float
    solidity: float
    touches_border: bool
    size: float = float("nan")
    s_uu: float = float("nan")
    s_uv: float = float("nan")
    s_vv: float = float("nan")
    contrast: float = float("nan")
    colour: tuple[float, ...] = ()
    key_colour: tuple[float, ...] = ()
    keyed: bool = False
    bridged: bool = False
    partial: bool = False


def measure_blobs(fg: Foreground, box: tuple[int, int, int, int], *, min_major: float = 3.0,
                  max_major: float = 1e9, max_blobs: int | None = None,
                  sensitivity: float = 1.0, split: bool = False,
                  key: tuple[float, float, float] | None = None, bridge: int = 0,
                  compiled: bool = True) -> list[Blob]:
    """Find and measure the ellipse-like blobs inside a full-resolution box.

    Parameters
    ----------
    fg : Foreground
        The frame against its background (:meth:`BackgroundModel.compare`).
    box : (x0, y0, x1, y1)
        Region of interest, px (clipped to the image).
    min_major, max_major : float
        Accepted range of the blob's full major axis, px.
    max_blobs : int, optional
        Measure at most this many contours (the largest first): the sub-pixel measurement is
        the expensive step, so a cluttered box costs a bounded amount.
    sensitivity : float
        Scale of the foreground thresholds (:meth:`Foreground.patch`).
    split : bool
        Split a blob that is not ellipse-like by contrast class (bright, dark, colour with
        weak luma) and measure its ellipse-like parts: a disc touching the thrower's hand
        or a person it passes. Only where the disc is expected: elsewhere the parts of
        people (a hand, a face) would be offered as discs.
    key : (float, float, float, float), optional
        ``(Y, U, V, tol)``, the disc's learned colour (DN) and a chroma tolerance (DN): outline
        and measure only the foreground that is a mix of that colour and the background
        (:func:`key_coverage`; the disc among a hand and a sleeve of other colours), its
        centre and axes from that coverage alone (``Blob.keyed``).
    bridge : int
        With ``key``: close the keyed outline with a ``bridge`` x ``bridge`` px square (0 or
        up to 3: the usual 3 px), joining the pieces of a thin disc cut where the background
        model's samples saw the disc itself (held there by the thrower while they were taken:
        the model's envelope includes its colour and those pixels are not foreground). A
        blob whose outline joins two or more pieces of the usual outline is ``Blob.bridged``.

    Returns
    -------
    list of Blob
        Blobs with an ellipse-like shape (solidity > 0.75) in the size range, centres in the
        background's image frame (the frame's registration shift removed).
    """
    h, w = fg.shape
    x0, y0 = max(0, int(box[0])), max(0, int(box[1]))
    x1, y1 = min(w, int(math.ceil(box[2]))), min(h, int(math.ceil(box[3])))
    if x1 - x0 < 3 or y1 - y0 < 3:
        return []
    patch = fg.patch((x0, y0, x1, y1), sensitivity=sensitivity)
    diff = patch.diff
    colour = patch.colour
    cover = None
    if key is not None:
        if diff.shape[2] == 1:
            return []
        cover = key_coverage(patch, key, thr_y=sensitivity * fg.bg.thr_y, compiled=compiled)
        colour = colour & (cover >= KEY_MIN_COVER).astype(np.uint8)
    closed = [cv2.morphologyEx(m, cv2.MORPH_CLOSE, _K3)
              for m in (patch.luma if key is None else colour, colour)]
    plain = closed[1]  # the usual outline (what a bridged blob's pieces are counted in)
    if key is not None and bridge > 3:
        closed[1] = cv2.morphologyEx(colour, cv2.MORPH_CLOSE, np.ones((bridge, bridge), np.uint8))
    strong = LUMA_STRONG * sensitivity * fg.bg.thr_y
    shapes = []
    for c in cv2.findContours(closed[1], cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)[0]:
        if len(c) < 5:  # a speck of at most 4 px: neither it nor a part of it is ellipse-like
            continue
        # a blob with strong luma contrast is outlined by its luma (full resolution); one
        # without, by its colour (chroma is half resolution and blurs the outline)
        bx, by, bw, bh = cv2.boundingRect(c)
        region = np.zeros((bh, bw), np.uint8)
        cv2.drawContours(region, [c], -1, 1, thickness=-1, offset=(-bx, -by))
        dy = diff[by:by + bh, bx:bx + bw, 0]
        if key is None and (diff.shape[2] == 1
                            or float(np.max(np.abs(dy[region > 0]), initial=0.0)) >= strong):
            found = _pieces(closed[0][by:by + bh, bx:bx + bw] & region, bx, by, False)
        else:
            found = [(c, False if diff.shape[2] == 1 else True)]
        good = [(piece, col, sh) for piece, col in found
                if (sh := _shape(piece, min_major, max_major)) is not None]
        if split and not good and diff.shape[2] > 1:
            # not ellipse-like: a disc touching something of another kind (the thrower's hand
            # and sleeve, a person it passes) is split from it by contrast class
            col = closed[1][by:by + bh, bx:bx + bw] & region
            for cls, use_colour in ((dy >= strong, False), (dy <= -strong, False),
                                    (np.abs(dy) < strong, True)):
                for piece, _ in _pieces(col & cls.astype(np.uint8), bx, by, use_colour):
                    if (sh := _shape(piece, min_major, max_major)) is not None:
                        good.append((piece, use_colour, sh))
        shapes.extend((sh[0], piece, sh[1], col) for piece, col, sh in good)
    shapes.sort(key=lambda s: -s[0])
    out: list[Blob] = []
    du, dv = fg.shift
    for _, c, solidity, use_colour in shapes[:max_blobs]:
        blob = _moments(diff if use_colour or cover is not None else diff[..., :1], patch.frame, c, x0, y0,
                        key=key if cover is not None else None, thr_y=sensitivity * fg.bg.thr_y,
                        thr_c=sensitivity * fg.bg.thr_c, compiled=compiled)
        if blob is None:
            continue
        blob["u"] -= du
        blob["v"] -= dv
        bx, by, bw, bh = cv2.boundingRect(c)
        if not blob["key_colour"] and diff.shape[2] > 1:
            # outlined and measured by luma: its own colour still keys the locked track's
            # colour looks (the disc in front of a person, beside a hand)
            region = np.zeros((bh, bw), np.uint8)
            cv2.drawContours(region, [c], -1, 1, thickness=-1, offset=(-bx, -by))
            inside, cut = region > 0, np.s_[by:by + bh, bx:bx + bw]
            own = (_fast().key_colour(diff[cut], patch.frame[cut], inside) if compiled
                   else _key_colour(diff[cut][inside], patch.frame[cut][inside]))
            blob["key_colour"] = tuple(float(x) for x in own)
        touches = bool(bx + x0 <= 1 or by + y0 <= 1 or bx + x0 + bw >= w - 1 or by + y0 + bh >= h - 1)
        bridged = plain is not closed[1] and _joins_pieces(plain, c, bx, by, bw, bh)
        beside = cover is not None and _ring_foreground(diff, c, sensitivity * fg.bg.thr_c) > KEY_BESIDE
        out.append(Blob(**blob, solidity=solidity, touches_border=touches, keyed=cover is not None,
                        bridged=bridged, partial=bridged or beside))
    return out


@functools.cache
def _fast():
    """:mod:`tracking.detect_fast`, imported on first use: its kernels have fixed signatures and
    compile (or load from numba's cache) on import, which ``import tracking`` should not pay."""
    from . import detect_fast

    return detect_fast


def _key_colour(d_in: np.ndarray, f_in: np.ndarray) -> np.ndarray:
    """A blob's own colour (Y, U, V, DN, (3,) float32): the mean frame value of its most coloured quarter of
    pixels (``d_in``, ``f_in``: the differences from the background and the frame values of
    its pixels, one row each; a thin disc's edge samples mix its colour with the
    background's; :func:`tracking.detect_fast.key_colour` is the compiled path)."""
    cc = np.einsum("ij,ij->i", d_in[:, 1:], d_in[:, 1:])
    top = cc >= np.quantile(cc, 0.75)
    return f_in[top].mean(axis=0)


def _joins_pieces(plain: np.ndarray, contour: np.ndarray, bx: int, by: int, bw: int, bh: int) -> bool:
    """Whether the filled ``contour`` (bounding box ``bx, by, bw, bh`` in the patch) covers two
    or more connected pieces of the ``plain`` outline mask: a bridged outline's join."""
    region = np.zeros((bh, bw), np.uint8)
    cv2.drawContours(region, [contour], -1, 1, thickness=-1, offset=(-bx, -by))
    n, _ = cv2.connectedComponents(plain[by:by + bh, bx:bx + bw] & region, connectivity=8)
    return n - 1 > 1


def _ring_foreground(diff: np.ndarray, contour: np.ndarray, thr_c: float) -> float:
    """Share of the ring :data:`KEY_RING` px outside the filled ``contour`` (patch coordinates)
    whose chroma is foreground (off the background model by more than ``thr_c`` DN)."""
    filled = np.zeros(diff.shape[:2], np.uint8)
    cv2.drawContours(filled, [contour], -1, 1, thickness=-1)
    ring = _key_ring(filled)
    return float(np.mean(_chroma_foreground(diff, thr_c)[ring])) if np.any(ring) else 0.0


def _key_ring(filled: np.ndarray) -> np.ndarray:
    """The ring :data:`KEY_RING` px outside a filled blob mask (bool, same shape)."""
    outer = cv2.dilate(filled, _K3, iterations=KEY_RING[1])
    inner = cv2.dilate(filled, _K3, iterations=KEY_RING[0])
    return (outer > 0) & (inner == 0)


def _chroma_foreground(diff: np.ndarray, thr_c: float) -> np.ndarray:
    """Where a pixel's chroma is off the background model by more than ``thr_c`` DN (bool)."""
    return np.max(np.abs(diff[..., 1:]), axis=-1) > thr_c


_K3 = np.ones((3, 3), np.uint8)  # the 3 x 3 structuring element of the closings, erosions, dilations
LUMA_REF_DN = 8.0  # a fully covered pixel's contrast below which its luma cannot give coverage
ALPHA_MAX = 1.5  # coverage clip: above 1 where the disc is brighter than its median (noise, shading)
LUMA_STRONG = 3.0  # luma thresholds a blob's strongest luma contrast reaches to be outlined by luma
MOMENTS_MARGIN = 4  # px of a blob's surroundings its coverage reads (rim zone 3 px, key ring 4)
KEY_MIN_COVER = 0.25  # key coverage a pixel needs to be part of a keyed blob's outline
KEY_LUMA_TOL = 2.0  # luma thresholds a keyed pixel may be off the disc-background mix
KEY_CHROMA_C = 8.0  # DN: least chroma contrast of the key against the background to key on it
KEY_RING = (2, 4)  # px: the ring outside a keyed blob whose colours are what is behind it
KEY_BESIDE = 0.5  # share of a keyed blob's ring that is foreground beyond which it is partial


def key_coverage(patch: Patch, key: tuple[float, float, float, float], *, thr_y: float,
                 compiled: bool = True) -> np.ndarray:
    """Coverage of each pixel of ``patch`` by a disc of colour ``key`` = ``(Y, U, V, tol)``
    (DN) over the background model (:func:`mix_coverage`): where a keyed blob is outlined."""
    return mix_coverage(patch.frame, patch.frame - patch.diff, key, thr_y=thr_y, compiled=compiled)


def mix_coverage(frame: np.ndarray, back: np.ndarray, key: tuple[float, float, float, float],
                 *, thr_y: float, compiled: bool = True) -> np.ndarray:
    """Coverage ``a`` of each pixel by a disc of colour ``K`` = ``key[:3]`` over ``back``.

    ``frame`` and ``back`` are (h, w, 3) Y, U, V, DN. A pixel a fraction ``a`` covered by the
    disc reads ``B + a (K - B)``: ``a`` is the projection of its chroma difference on
    ``K_c - B_c``, clipped to [0, 1]. A pixel that is no such mix is not the disc's (0): its
    chroma off that line by more than ``tol / 2`` (``tol = key[3]``, DN), or its luma
    difference off ``a (K_Y - B_Y)`` by more than :data:`KEY_LUMA_TOL` luma thresholds
    (``thr_y``, DN: a hand of a chroma close to the disc's is much brighter), or ``K`` within
    :data:`KEY_CHROMA_C` of ``B`` in chroma (nothing to key on). Chroma is the frame's
    half-resolution planes up-sampled, so the coverage is blurred over ~2 px. ``compiled``
    computes it in one pass (:func:`tracking.detect_fast.mix_coverage`, equal to the numpy
    reference's to the bit).
    """
    ky, ku, kv, tol = key
    if compiled:
        f32 = np.float32
        return _fast().mix_coverage(frame, back, f32(ky), f32(ku), f32(kv), f32(0.5 * tol),
                                    f32(KEY_LUMA_TOL * thr_y), f32(KEY_CHROMA_C ** 2))
    d = frame - back
    kb = np.stack([ku - back[..., 1], kv - back[..., 2]], axis=-1)
    nn = np.einsum("ijk,ijk->ij", kb, kb)
    a = np.clip(np.einsum("ijk,ijk->ij", d[..., 1:], kb) / np.maximum(nn, 1e-6), 0.0, 1.0)
    off_c = np.linalg.norm(d[..., 1:] - a[..., None] * kb, axis=-1)
    off_y = np.abs(d[..., 0] - a * (ky - back[..., 0]))
    ok = (nn >= KEY_CHROMA_C ** 2) & (off_c <= 0.5 * tol) & (off_y <= KEY_LUMA_TOL * thr_y)
    return np.where(ok, a, 0.0).astype(np.float32)


def _local_background(frame: np.ndarray, back: np.ndarray, diff: np.ndarray, filled: np.ndarray,
                      thr_c: float) -> np.ndarray:
    """What is behind each pixel near a keyed blob: the colour of the nearest pixel of a ring
    :data:`KEY_RING` px outside it (the frame's where it is foreground: the hand, the shirt
    the disc is in front of; else the background model's), (h, w, 3) DN."""
    ring = _key_ring(filled)
    if not np.any(ring):
        return back
    src = np.where(_chroma_foreground(diff, thr_c)[..., None], frame, back)
    _, labels = cv2.distanceTransformWithLabels((~ring).astype(np.uint8), cv2.DIST_L2, 5,
                                                labelType=cv2.DIST_LABEL_PIXEL)
    return src[ring][np.clip(labels - 1, 0, None)]


def _pieces(mask: np.ndarray, bx: int, by: int, use_colour: bool) -> list[tuple[np.ndarray, bool]]:
    """External contours of a sub-mask at offset ``(bx, by)``, each with ``use_colour``."""
    return [(c + (bx, by), use_colour)
            for c in cv2.findContours(mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)[0]]


def _shape(c: np.ndarray, min_major: float, max_major: float) -> tuple[float, float] | None:
    """Area (px^2) and solidity of an ellipse-like contour in the size range, else None."""
    if len(c) < 5:
        return None
    # OpenCV perturbs a degenerate point set (a few pixels on a line) with its global random
    # generator before fitting: seeded, the fit does not depend on what ran before
    cv2.setRNGSeed(0)
    (_, _), (a1, a2), _ = cv2.fitEllipse(c)
    (_, _), (r1, r2), _ = cv2.minAreaRect(c)
    if min(a1, a2) < 0.5 or max(a1, a2) < 0.8 * max(r1, r2):  # degenerate fit (1-2 px line)
        a1, a2 = max(r1, r2) + 1.0, min(r1, r2) + 1.0
    fit_major = max(a1, a2)
    if not (min_major <= fit_major <= max_major):
        return None
    ell_area = math.pi * a1 * a2 / 4.0
    area = float(cv2.contourArea(c))
    solidity = area / ell_area if ell_area > 0 else 0.0
    # thin (edge-on) blobs: pixel contours of a 1-3 px line do not fill their ellipse
    if min(a1, a2) >= 4.0 and not 0.75 < solidity < 1.25:
        return None
    if min(a1, a2) < 4.0 and fit_major > 25 * max(min(a1, a2), 0.5):
        return None
    return area, solidity


def _moments(diff: np.ndarray, frame: np.ndarray, contour: np.ndarray, x0: int, y0: int,
             *, key: tuple[float, float, float, float] | None = None, thr_y: float = 0.0,
             thr_c: float = 0.0, compiled: bool = True) -> dict | None:
    """Coverage-weighted centroid and second moments of one blob (see the module docstring).

    The centroid, area and axes come from :func:`_local_coverage` (1 on the blob's core, the
    filled contour eroded by 2 px; in the rim zone, 3 px outside to 2 px inside the contour,
    each pixel's contrast over its nearest core pixel's), the moments ``m_uu, m_uv, m_vv``
    from :func:`_linear_coverage` (one reference colour, the core's median, over the zone):
    blur adds the path's ``l l^T / 12`` to those. Both keep the edge unbiased for discs of
    several colours (body and rim) and over backgrounds of several colours.

    ``diff`` is (h, w, C): luma difference first, then (optionally) chroma; ``frame`` the
    frame's own values in the same channels (the blob's mean ``colour``). With ``key`` (the
    disc's colour, :func:`mix_coverage`) the coverage in the rim zone is the key's over what
    is behind each pixel (:func:`_local_background`, thresholds ``thr_y``, ``thr_c`` DN), and
    nothing else: a hand or a shirt touching the disc does not weigh in. ``compiled`` computes
    the two coverages in one pass (:func:`tracking.detect_fast.coverages`, equal to the numpy
    reference's to the bit).
    """
    # the work is done in the blob's own box (its rim zone reaches 3 px past the outline): its
    # cost follows the blob, not the region searched; the moments are taken over the whole
    # region's frame (zeros outside the box), so that they are the same to the last bit
    bx, by, bw, bh = cv2.boundingRect(contour)
    oy, ox = max(0, by - MOMENTS_MARGIN), max(0, bx - MOMENTS_MARGIN)
    cut = np.s_[oy:by + bh + MOMENTS_MARGIN, ox:bx + bw + MOMENTS_MARGIN]
    region = diff.shape[:2]
    diff, frame, contour = diff[cut], frame[cut], contour - (ox, oy)
    ph, pw = diff.shape[:2]
    filled = np.zeros((ph, pw), np.uint8)
    cv2.drawContours(filled, [contour], -1, 1, thickness=-1)
    inside = filled > 0
    n_in = int(np.count_nonzero(inside))
    if n_in == 0:
        return None
    dy = diff[..., 0]
    core = cv2.erode(filled, _K3, iterations=2)
    if int(core.sum()) < 3:
        core = cv2.erode(filled, _K3, iterations=1)
    zone = cv2.dilate(filled, _K3, iterations=3).astype(bool)
    alpha = np.zeros((ph, pw), np.float32)
    linear = None  # the coverage the second moments come from, if not alpha
    if key is not None:
        back = frame - diff
        cover = mix_coverage(frame, _local_background(frame, back, diff, filled, thr_c), key,
                             thr_y=thr_y, compiled=compiled)
        alpha[zone] = cover[zone]
    elif int(core.sum()) >= 3:
        labels = _nearest_core(core)
        if compiled:
            alpha, linear = _fast().coverages(diff, frame, filled, core, zone, labels,
                                              np.float32(LUMA_REF_DN), np.float32(ALPHA_MAX))
        else:
            alpha = _local_coverage(diff, filled, core, zone, labels)
            linear = _linear_coverage(diff, frame, filled, core, zone)
    else:  # a blob too thin for a core (edge-on, far): contrast of its strongest pixel
        d_in = diff[inside]
        c = d_in[int(np.argmax(np.abs(d_in[:, 0])))]
        if abs(c[0]) <= LUMA_REF_DN and diff.shape[2] > 1:
            c = d_in[int(np.argmax(np.einsum("ij,ij->i", d_in, d_in)))]
            cc = float(c @ c)
            if cc <= 0:
                return None
            alpha[zone] = np.clip(diff[zone] @ c / cc, -0.5, 1.0)
        else:
            if c[0] == 0:
                return None
            alpha[zone] = np.clip(dy[zone] / c[0], -0.5, 1.0)
    m = cv2.moments(_placed(alpha, region, oy, ox), binaryImage=False)
    if m["m00"] <= 1.0:
        return None
    cu, cv = m["m10"] / m["m00"], m["m01"] / m["m00"]
    muu, muv, mvv = m["mu20"] / m["m00"], m["mu11"] / m["m00"], m["mu02"] / m["m00"]
    # the moments motion blur adds l l^T / 12 to (Blob.m_uu ..., tracking.detect_video)
    ml = m if linear is None else cv2.moments(_placed(linear, region, oy, ox), binaryImage=False)
    ml = ml if ml["m00"] > 1.0 else m
    luu, luv, lvv = ml["mu20"] / ml["m00"], ml["mu11"] / ml["m00"], ml["mu02"] / ml["m00"]
    # the filled outline's moments: the foreground region, whose boundary sits where the
    # coverage exceeds threshold / contrast; outlined by colour, whose half-resolution chroma
    # spreads the threshold's boundary outwards, where half the pixel is covered
    outline = filled if diff.shape[2] == 1 else (alpha >= 0.5).astype(np.uint8)
    mb = cv2.moments(_placed(outline, region, oy, ox), binaryImage=True)
    suu, suv, svv = (mb["mu20"] / mb["m00"], mb["mu11"] / mb["m00"], mb["mu02"] / mb["m00"]) \
        if mb["m00"] >= 3 else (muu, muv, mvv)
    if int(core.sum()) < 3 and key is None:
        # Thin blob: no pixel is fully covered, so the coverage cannot be normalised by the
        # disc's local colour (body and rim differ) and the faint tapered tips are
        # under-weighted. Its extent is taken from the outline instead.
        muu, muv, mvv = luu, luv, lvv = suu, suv, svv
    major, minor, angle = axes_from_moments(muu, muv, mvv)
    if compiled:
        contrast, colour, key_colour = _fast().blob_colours(diff, frame, inside)
    else:
        d_in = diff[inside]
        contrast = np.mean(np.sqrt(np.einsum("ij,ij->i", d_in, d_in)))
        colour = frame[inside].mean(axis=0)
        key_colour = _key_colour(d_in, frame[inside]) if diff.shape[2] > 1 else ()
    return {"u": cu + x0, "v": cv + y0, "major": major, "minor": minor, "angle": angle,
            "m_uu": luu, "m_uv": luv, "m_vv": lvv, "area": float(m["m00"]),
            "size": axes_from_moments(suu, suv, svv)[0], "s_uu": suu, "s_uv": suv, "s_vv": svv,
            "contrast": float(contrast), "colour": tuple(float(x) for x in colour),
            "key_colour": tuple(float(x) for x in key_colour)}


def _nearest_core(core: np.ndarray) -> np.ndarray:
    """Each pixel's nearest pixel of the ``core`` mask, (h, w) int32: label ``k`` is the
    ``k``-th core pixel in row-major order (OpenCV's labelled distance transform)."""
    return cv2.distanceTransformWithLabels((core == 0).astype(np.uint8), cv2.DIST_L2, 5,
                                           labelType=cv2.DIST_LABEL_PIXEL)[1]


def _local_coverage(diff: np.ndarray, filled: np.ndarray, core: np.ndarray,
                    zone: np.ndarray, labels: np.ndarray) -> np.ndarray:
    """Coverage (h, w) of a blob with a core: 1 on the ``core``; in the rest of the ``zone``
    ``d(p) / d(q)`` with ``q`` the nearest core pixel (``labels``, :func:`_nearest_core`;
    luma where ``|d_Y(q)| > 8`` DN, else the colour vector's projection; where neither has
    contrast, the ``filled`` mask). The centroid's: a disc of several colours, or with holes
    or a print, has its core whole."""
    dy = diff[..., 0]
    alpha = np.zeros(dy.shape, np.float32)
    idx = np.clip(labels - 1, 0, None)  # label k <-> k-th core pixel in row-major order
    ring = zone & (core == 0)
    ref = dy[core > 0][idx]
    ok = ring & (np.abs(ref) > LUMA_REF_DN)
    alpha[ok] = np.clip(dy[ok] / ref[ok], -0.5, 1.0)
    rest = ring & ~ok
    if diff.shape[2] > 1 and np.any(rest):
        # the disc's luma is close to the background's there: its colour difference
        alpha[rest] = _projected(diff[rest], diff[core > 0][idx[rest]], filled[rest], 1.0)
    else:  # no contrast to normalise by: the mask
        alpha[rest] = filled[rest]
    alpha[core > 0] = 1.0
    return alpha


def _linear_coverage(diff: np.ndarray, frame: np.ndarray, filled: np.ndarray, core: np.ndarray,
                     zone: np.ndarray) -> np.ndarray:
    """Coverage (h, w) linear in the image, the second moments': ``d(p) / (C - B(p))`` over the
    ``zone``, ``C`` the core's median colour, ``B(p)`` each pixel's background (luma where
    ``|C_Y - B_Y(p)| > 8`` DN, else the colour vector's projection; where neither has
    contrast, the ``filled`` mask), clipped to [-0.5, :data:`ALPHA_MAX`].

    Motion blur averages the sharp image along the disc's path, and so this coverage: its
    moments gain exactly the path's ``l l^T / 12`` (:func:`tracking.detect_video.deblurred_axes`).
    :func:`_local_coverage` is not linear (blur mixes its core's edge, forced to 1 and the
    reference of the pixels outside it, with the rim): its moments gained up to twice that
    along the motion, turning the ellipse of a disc moving obliquely to its axes (1.7-2.4 deg
    at 4 px of blur, ``tests/test_tracking_foreground.py``).
    """
    nc = diff.shape[2]
    ref = np.median(frame[..., :nc][core > 0], axis=0) - (frame[..., :nc] - diff)
    alpha = np.zeros(diff.shape[:2], np.float32)
    ok = zone & (np.abs(ref[..., 0]) > LUMA_REF_DN)
    alpha[ok] = np.clip(diff[..., 0][ok] / ref[..., 0][ok], -0.5, ALPHA_MAX)
    rest = zone & ~ok
    if nc > 1 and np.any(rest):
        alpha[rest] = _projected(diff[rest], ref[rest], filled[rest], ALPHA_MAX)
    else:
        alpha[rest] = filled[rest]
    return alpha


def _projected(d: np.ndarray, ref: np.ndarray, fallback: np.ndarray, hi: float) -> np.ndarray:
    """Coverage ``<d, ref> / |ref|^2`` (k,) of differences ``d`` (k, C) by references ``ref``
    (k, C), clipped to [-0.5, ``hi``]; ``fallback`` where ``|ref|`` <= 8 DN."""
    nn = np.einsum("ij,ij->i", ref, ref)
    good = nn > LUMA_REF_DN ** 2
    a = np.einsum("ij,ij->i", d, ref) / np.maximum(nn, 1e-6)
    return np.where(good, np.clip(a, -0.5, hi), fallback)


def _placed(img: np.ndarray, shape: tuple[int, int], y0: int, x0: int) -> np.ndarray:
    """``img`` at offset ``(x0, y0)`` in zeros of ``shape``, the zeros after it left out:
    ``cv2.moments`` sums in 32 px tiles from the top left corner, and zeros add nothing to a
    tile's sums, so the moments are those of the whole ``shape`` to the bit."""
    out = np.zeros((min(shape[0], y0 + img.shape[0]), min(shape[1], x0 + img.shape[1])),
                   img.dtype)
    out[y0:y0 + img.shape[0], x0:x0 + img.shape[1]] = img
    return out


def axes_from_moments(m_uu: float, m_uv: float, m_vv: float) -> tuple[float, float, float]:
    """Full axes (px) and major-axis angle (deg, +u towards +v, [0, 180)) of a filled ellipse
    with second central moments ``[[m_uu, m_uv], [m_uv, m_vv]]`` (``a = 2 sqrt(lambda)``)."""
    tr, det = m_uu + m_vv, m_uu * m_vv - m_uv * m_uv
    disc = math.sqrt(max(0.0, tr * tr / 4 - det))
    l1, l2 = tr / 2 + disc, max(0.0, tr / 2 - disc)
    angle = 0.5 * math.degrees(math.atan2(2 * m_uv, m_uu - m_vv)) % 180.0
    return 4.0 * math.sqrt(max(l1, 0.0)), 4.0 * math.sqrt(l2), angle
