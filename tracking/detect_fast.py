"""Compiled (numba) per-pixel work of a blob's measurement (:mod:`tracking.detect`), equal to
its numpy paths to the bit.

A blob is measured in its own box of mostly 16-30 px; its two coverages
(:func:`tracking.detect._local_coverage`, :func:`tracking.detect._linear_coverage`) and its
colours (contrast, mean colour, key colour) were about forty numpy calls on a few hundred
pixels, whose fixed cost per call, not the pixels, was most of their time.
:func:`coverages` and :func:`blob_colours` (:func:`key_colour`) do them in one pass each with
numpy's float32 arithmetic in numpy's order: every Python scalar enters as float32 (numpy's
promotion of a Python float against float32 arrays); the dot products over the channels add
from the first channel on (as ``np.einsum`` does); a vector's mean is numpy's pairwise float32
sum, a column's mean its row-by-row float32 sum, each divided in float64 by the count (an
integer scalar promotes the division) and rounded to float32; the core's median and the key's
0.75 quantile are numpy's order statistics (:func:`tracking.background_fast.median`,
:func:`tracking.background_fast.select`; the quantile's interpolation in numpy's float32
``_lerp``). What depends on OpenCV's own arithmetic stays OpenCV's: the filled outline, the
erosions and dilations, the labelled distance transform (which core pixel is nearest), the
moments (:func:`cv2.moments`).

The kernels have one signature each (any layout, read-only), compiled on first import
(cached by numba); :mod:`tracking.detect` imports this module on first use.
``tests/test_tracking_detect_fast.py`` checks them against the numpy references
(``tracking.detect.measure_blobs(compiled=False)``) to the bit. Pixel values are DN.
"""

from __future__ import annotations

import numba as nb
import numpy as np

from .background_fast import median, pairwise_sum, select

# the kernels' one signature each: any layout converts to 'A', a writable array to a read-only
# one, so that a first run compiles each kernel once (a box's views are 'A' or 'C')
_F3 = nb.types.Array(nb.float32, 3, "A", readonly=True)
_U2 = nb.types.Array(nb.uint8, 2, "A", readonly=True)
_B2 = nb.types.Array(nb.bool_, 2, "A", readonly=True)
_I2 = nb.types.Array(nb.int32, 2, "A", readonly=True)
_F1 = nb.float32[::1]


@nb.njit(cache=True)
def _dot(a, b, i, j, nc):
    """``sum_k a[i, j, k] b[i, j, k]`` over the first ``nc`` channels, float32, from the first
    channel on (``np.einsum``'s order)."""
    s = np.float32(0.0)
    for k in range(nc):
        s += a[i, j, k] * b[i, j, k]
    return s


@nb.njit(cache=True)
def _projected(d, ref, i, j, nc, fallback, ref_dn, hi):
    """:func:`tracking.detect._projected` of one pixel: ``<d, ref> / |ref|^2`` clipped to
    [-0.5, ``hi``], ``fallback`` where ``|ref|`` <= ``ref_dn`` (float32)."""
    nn = _dot(ref, ref, i, j, nc)
    if not nn > ref_dn * ref_dn:
        return np.float32(fallback)
    a = _dot(d, ref, i, j, nc) / max(nn, np.float32(1e-6))
    return min(max(a, np.float32(-0.5)), hi)


@nb.njit(nb.types.Tuple((nb.float32[:, ::1], nb.float32[:, ::1]))(_F3, _F3, _U2, _U2, _B2, _I2,
                                                                    nb.float32, nb.float32),
         cache=True)
def coverages(diff, frame, filled, core, zone, labels, ref_dn, alpha_max):
    """A blob's two coverages, :func:`tracking.detect._local_coverage`'s and
    :func:`tracking.detect._linear_coverage`'s, to the bit.

    Parameters
    ----------
    diff, frame : (h, w, C) float32
        The blob box's difference from the background (luma first, then chroma if ``C`` = 3)
        and the frame's values (at least ``C`` channels), DN.
    filled, core : (h, w) uint8
        The filled outline and its core (the outline eroded), 0/1.
    zone : (h, w) bool
        Where the coverage is computed (the rim zone: the outline dilated).
    labels : (h, w) int32
        OpenCV's labelled distance transform of the core's complement
        (``cv2.DIST_LABEL_PIXEL``): label ``k`` is the ``k``-th core pixel in row-major order,
        the nearest one.
    ref_dn, alpha_max : float32
        :data:`tracking.detect.LUMA_REF_DN` (a reference's least luma contrast, DN) and
        :data:`tracking.detect.ALPHA_MAX` (the linear coverage's upper clip).

    Returns
    -------
    alpha, linear : (h, w) float32
        The coverage by each pixel's nearest core pixel (1 on the core) and the coverage linear
        in the image (the core's median colour against each pixel's background).
    """
    h, w, nc = diff.shape
    n = 0
    for i in range(h):
        for j in range(w):
            n += core[i, j] != 0
    ci = np.empty(n, np.int64)
    cj = np.empty(n, np.int64)
    k = 0
    for i in range(h):
        for j in range(w):
            if core[i, j] != 0:
                ci[k], cj[k] = i, j
                k += 1
    # the core's median colour per channel (the linear coverage's reference C)
    med = np.empty(nc, np.float32)
    vals = np.empty(n, np.float32)
    for c in range(nc):
        for k in range(n):
            vals[k] = frame[ci[k], cj[k], c]
        med[c] = median(vals)
    alpha = np.zeros((h, w), np.float32)
    linear = np.zeros((h, w), np.float32)
    ref = np.empty((h, w, nc), np.float32)  # C - B(p), the linear coverage's reference
    for i in range(h):
        for j in range(w):
            for c in range(nc):
                ref[i, j, c] = med[c] - (frame[i, j, c] - diff[i, j, c])
    lo = np.float32(-0.5)
    one = np.float32(1.0)
    for i in range(h):
        for j in range(w):
            if not zone[i, j]:
                continue
            # linear: d(p) / (C - B(p)), luma where usable, else the colour projection
            r0 = ref[i, j, 0]
            if abs(r0) > ref_dn:
                linear[i, j] = min(max(diff[i, j, 0] / r0, lo), alpha_max)
            elif nc > 1:
                linear[i, j] = _projected(diff, ref, i, j, nc, filled[i, j], ref_dn, alpha_max)
            else:
                linear[i, j] = filled[i, j]
            if core[i, j] != 0:
                continue
            # local: d(p) / d(q), q the nearest core pixel
            q = max(labels[i, j] - 1, 0)
            qi, qj = ci[q], cj[q]
            rq = diff[qi, qj, 0]
            if abs(rq) > ref_dn:
                alpha[i, j] = min(max(diff[i, j, 0] / rq, lo), one)
            elif nc > 1:
                nn = np.float32(0.0)
                dd = np.float32(0.0)
                for c in range(nc):
                    nn += diff[qi, qj, c] * diff[qi, qj, c]
                for c in range(nc):
                    dd += diff[i, j, c] * diff[qi, qj, c]
                if nn > ref_dn * ref_dn:
                    alpha[i, j] = min(max(dd / max(nn, np.float32(1e-6)), lo), one)
                else:
                    alpha[i, j] = filled[i, j]
            else:
                alpha[i, j] = filled[i, j]
    for k in range(n):
        alpha[ci[k], cj[k]] = one
    return alpha, linear


@nb.njit(cache=True)
def _mean(a):
    """``np.mean`` of a float32 vector: numpy's pairwise float32 sum, divided in float64 by the
    count (an integer scalar promotes the division) and rounded to float32."""
    return np.float32(np.float64(pairwise_sum(a, 0, a.shape[0])) / a.shape[0])


@nb.njit(cache=True)
def _column_means(x):
    """``x.mean(axis=0)`` of an (n, c) float32 array: each column's float32 sum row by row
    (numpy reduces the outer axis in turn), divided in float64 by ``n``, rounded to float32."""
    n, c = x.shape
    s = np.zeros(c, np.float32)
    for i in range(n):
        for k in range(c):
            s[k] += x[i, k]
    out = np.empty(c, np.float32)
    for k in range(c):
        out[k] = np.float32(np.float64(s[k]) / n)
    return out


@nb.njit(cache=True)
def _gather(img, inside):
    """``img[inside]``: the (h, w, c) image's pixels where ``inside``, row-major, (n, c)."""
    h, w, c = img.shape
    n = 0
    for i in range(h):
        for j in range(w):
            n += inside[i, j]
    out = np.empty((n, c), img.dtype)
    k = 0
    for i in range(h):
        for j in range(w):
            if inside[i, j]:
                out[k] = img[i, j]
                k += 1
    return out


@nb.njit(_F1(_F3, _F3, _B2), cache=True)
def key_colour(diff, frame, inside):
    """:func:`tracking.detect._key_colour` of the pixels ``inside`` (bool (h, w)) of a box's
    ``diff`` and ``frame`` ((h, w, 3) float32, DN): the mean frame (Y, U, V) of the pixels
    whose chroma difference's squared length ``cc`` reaches its 0.75 quantile (``np.quantile``'s
    linear interpolation, in its float32 arithmetic), (3,) float32."""
    d, f = _gather(diff, inside), _gather(frame, inside)
    n = d.shape[0]
    cc = np.empty(n, np.float32)
    for k in range(n):
        cc[k] = d[k, 1] * d[k, 1] + d[k, 2] * d[k, 2]
    virtual = 0.75 * (n - 1)
    lo = int(np.floor(virtual))
    gamma = virtual - lo
    s = cc.copy()
    a = select(s, lo)
    b = a
    if lo + 1 < n:  # the next order statistic: the least value above the selected one
        b = s[lo + 1]
        for k in range(lo + 2, n):
            b = min(b, s[k])
    step = b - a
    if gamma >= 0.5:
        q = b - step * np.float32(1.0 - gamma)
    else:
        q = a + step * np.float32(gamma)
    m = 0
    for k in range(n):
        m += cc[k] >= q
    top = np.empty((m, f.shape[1]), np.float32)
    m = 0
    for k in range(n):
        if cc[k] >= q:
            top[m] = f[k]
            m += 1
    return _column_means(top)


@nb.njit(nb.types.Tuple((nb.float32, _F1, _F1))(_F3, _F3, _B2), cache=True)
def blob_colours(diff, frame, inside):
    """A blob's contrast, mean colour and key colour (:func:`tracking.detect._moments`'s).

    Parameters
    ----------
    diff : (h, w, C) float32
        Difference from the background (C = 1: luma only, or 3), DN.
    frame : (h, w, F) float32
        The frame's values (F >= C channels), DN.
    inside : (h, w) bool
        The blob's pixels (its filled outline).

    Returns
    -------
    contrast : float32
        Mean length of the difference vector over the blob, DN.
    colour : (F,) float32
        The frame's mean over the blob per channel, DN.
    key : (3,) or (0,) float32
        :func:`key_colour` (C = 3), else empty.
    """
    d = _gather(diff, inside)
    n, nc = d.shape
    lengths = np.empty(n, np.float32)
    for k in range(n):
        s = np.float32(0.0)
        for c in range(nc):
            s += d[k, c] * d[k, c]
        lengths[k] = np.sqrt(s)
    colour = _column_means(_gather(frame, inside))
    key = key_colour(diff, frame, inside) if nc > 1 else np.empty(0, np.float32)
    return _mean(lengths), colour, key


@nb.njit(nb.float32[:, ::1](_F3, _F3, nb.float32, nb.float32, nb.float32, nb.float32, nb.float32,
                            nb.float32), cache=True)
def mix_coverage(frame, back, ky, ku, kv, half_tol, luma_tol, chroma_c2):
    """:func:`tracking.detect.mix_coverage` to the bit: each pixel's coverage ``a`` by a disc
    of colour ``(ky, ku, kv)`` over ``back`` ((h, w, 3) Y, U, V, DN, as ``frame``), 0 where
    the pixel is no such mix: its chroma off the line by more than ``half_tol``, its luma off
    ``a (K_Y - B_Y)`` by more than ``luma_tol``, or ``|K_c - B_c|^2`` under ``chroma_c2``
    (float32, DN and DN^2). numpy's order: the dot products from the first channel on (as
    ``np.einsum``), the chroma distance ``sqrt(e_u^2 + e_v^2)`` (``np.linalg.norm``)."""
    h, w = frame.shape[:2]
    out = np.zeros((h, w), np.float32)
    zero, one, tiny = np.float32(0.0), np.float32(1.0), np.float32(1e-6)
    for i in range(h):
        for j in range(w):
            b0, b1, b2 = back[i, j, 0], back[i, j, 1], back[i, j, 2]
            d0, d1, d2 = frame[i, j, 0] - b0, frame[i, j, 1] - b1, frame[i, j, 2] - b2
            k1, k2 = ku - b1, kv - b2
            nn = zero
            nn += k1 * k1
            nn += k2 * k2
            dot = zero
            dot += d1 * k1
            dot += d2 * k2
            a = min(max(dot / max(nn, tiny), zero), one)
            e1, e2 = d1 - a * k1, d2 - a * k2
            off_c = np.sqrt(e1 * e1 + e2 * e2)
            off_y = abs(d0 - a * (ky - b0))
            if nn >= chroma_c2 and off_c <= half_tol and off_y <= luma_tol:
                out[i, j] = a
    return out
