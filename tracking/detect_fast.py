"""Compiled (numba) per-pixel work of a blob's measurement (:mod:`tracking.detect`), equal to
its numpy paths to the bit.

A blob is measured in its own box of mostly 16-30 px; its two coverages
(:func:`tracking.detect._local_coverage`, :func:`tracking.detect._linear_coverage`) were two
dozen numpy calls on a few hundred pixels each, whose fixed cost per call, not the pixels, was
most of their time. :func:`coverages` does both in one pass with numpy's float32 arithmetic in
numpy's order: every Python scalar enters as float32 (numpy's promotion of a Python float
against float32 arrays), the dot products over the channels add from the first channel on (as
``np.einsum`` does), the core's median is numpy's (the middle value, or the float32 mean of the
two middle ones). What depends on OpenCV's own arithmetic stays OpenCV's: the filled outline,
the erosions and dilations, the labelled distance transform (which core pixel is nearest), the
moments (:func:`cv2.moments`).

``tests/test_tracking_detect_fast.py`` checks the kernel against the numpy reference
(``tracking.detect._moments(compiled=False)``) to the bit. Pixel values are DN.
"""

from __future__ import annotations

import numba as nb
import numpy as np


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


@nb.njit(cache=True)
def _median(x):
    """``np.median`` of a float32 vector: its middle value, or the float32 mean of the two."""
    s = np.sort(x)
    n = s.shape[0]
    if n % 2 == 1:
        return s[n // 2]
    return (s[n // 2 - 1] + s[n // 2]) / np.float32(2.0)


@nb.njit(cache=True)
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
        med[c] = _median(vals)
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
