"""Compiled (numba) per-pixel work of :mod:`tracking.background`, equal to its numpy paths to the bit.

A box's patch is a dozen array operations per channel on a few hundred pixels (most boxes are
16-30 px: specks, limbs, the disc): numpy's fixed cost per call, not the pixels, was most of
it. These kernels do the same arithmetic in the same order, one pass each:

* :func:`box_constants`, a colour box's threshold-free arrays: ``d_Y = I - g B``, the chroma
  differences ``I_c - B_c``, the frame values, and the shadow test's parts, ``r = I / max(g B,
  1)`` in :data:`tracking.background.SHADOW_RATIO` and each chroma plane's distance from the
  background's shade ``|I_c - 128 - r (B_c - 128)|``;
* :func:`box_masks`, its foreground masks at given thresholds: a channel outside its band
  ``[min(m - t, lo - t/2), max(m + t, hi + t/2)]`` (luma: times the gain ``g``, ``t`` widened
  by the registration's slack), shadows (both shadow parts below half the chroma threshold)
  excepted (:meth:`tracking.background.Foreground.patch`);
* :func:`lk_sums`, a registration step's normal-equation sums, added in numpy's pairwise
  order (:func:`pairwise_sum`) (:meth:`tracking.registration.Registration.shift`), and
  :func:`shift_scores`, those of the shift's standard error (its tiles' scores added as
  ``np.bincount`` adds);
* :func:`coarse_outside`, the coarse luma test with the registration slack
  (:meth:`tracking.background.Foreground.coarse_mask`);
* :func:`median` and :func:`select`, numpy's order statistics (the gain's median,
  :meth:`tracking.background.BackgroundModel._gain`; the blob kernels',
  :mod:`tracking.detect_fast`).

Every scalar enters as float32, as numpy's own promotion of a Python float against float32
arrays does; each method's ``compiled=False`` is the numpy reference
(``tests/test_tracking_background_fast.py`` checks them against each other to the bit).
Pixel values are DN.
"""

from __future__ import annotations

import numba as nb
import numpy as np


@nb.njit(cache=True)
def box_constants(img, y, u, us, v, vs, g, lo_ratio, hi_ratio):
    """Threshold-free arrays of a colour box.

    Parameters
    ----------
    img, u, v : (h, w) float32
        The frame's luma and chroma U, V (up-sampled) at the box's pixels, DN.
    y, us, vs : (h, w, 3) float32
        The background's median, ``lo`` and ``hi`` per plane there, DN.
    g, lo_ratio, hi_ratio : float32
        The frame's gain and the shadow's luma ratio range.

    Returns
    -------
    diff, values : (h, w, 3) float32
        Frame minus background (``d_Y = I - g B``) and the frame, per channel Y, U, V, DN.
    shadow : (h, w) bool
        The shadow test's luma part.
    devs : (2, h, w) float32
        Each chroma plane's distance from the background's shade, DN.
    """
    h, w = img.shape
    diff = np.empty((h, w, 3), np.float32)
    values = np.empty((h, w, 3), np.float32)
    shadow = np.empty((h, w), np.bool_)
    devs = np.empty((2, h, w), np.float32)
    one, mid = np.float32(1.0), np.float32(128.0)
    for i in range(h):
        for j in range(w):
            f = img[i, j]
            gb = g * y[i, j, 0]
            diff[i, j, 0] = f - gb
            values[i, j, 0] = f
            ratio = f / max(gb, one)
            shadow[i, j] = (ratio > lo_ratio) and (ratio < hi_ratio)
            for k in range(2):
                p, cm = (u[i, j], us[i, j, 0]) if k == 0 else (v[i, j], vs[i, j, 0])
                diff[i, j, k + 1] = p - cm
                values[i, j, k + 1] = p
                devs[k, i, j] = abs(p - mid - ratio * (cm - mid))
    return diff, values, shadow, devs


@nb.njit(cache=True)
def _outside(x, m, lo, hi, t, g):
    """``x`` outside ``g`` times the band of median ``m``, envelope ``[lo, hi]``, threshold
    ``t`` (all float32)."""
    half = np.float32(0.5) * t
    return (x < g * min(m - t, lo - half)) or (x > g * max(m + t, hi + half))


@nb.njit(cache=True)
def box_masks(img, y, u, us, v, vs, slack, t, g, tc, tc_half, shadow, devs):
    """Foreground masks of a colour box at thresholds ``t`` (luma) and ``tc`` (chroma), DN.

    Parameters
    ----------
    img, y, u, us, v, vs : float32 arrays
        As :func:`box_constants`'.
    slack : (h, w) float32
        The luma threshold's widening by the registration's error (zeros: none).
    t, g, tc, tc_half : float32
        The luma threshold, the gain, the chroma threshold and half of it (the shadow test's
        chroma bound).
    shadow, devs : (h, w) bool, (2, h, w) float32
        The shadow test's parts (:func:`box_constants`).

    Returns
    -------
    luma, colour : (h, w) uint8
        1 where the luma (``colour``: any channel) leaves its band, shadows excepted.
    """
    h, w = img.shape
    luma = np.empty((h, w), np.uint8)
    colour = np.empty((h, w), np.uint8)
    one = np.float32(1.0)
    for i in range(h):
        for j in range(w):
            out_y = _outside(img[i, j], y[i, j, 0], y[i, j, 1], y[i, j, 2], t + slack[i, j], g)
            out_c = (out_y or _outside(u[i, j], us[i, j, 0], us[i, j, 1], us[i, j, 2], tc, one)
                     or _outside(v[i, j], vs[i, j, 0], vs[i, j, 1], vs[i, j, 2], tc, one))
            shade = shadow[i, j] and devs[0, i, j] < tc_half and devs[1, i, j] < tc_half
            luma[i, j] = out_y and not shade
            colour[i, j] = out_c and not shade
    return luma, colour


@nb.njit(cache=True)
def _block_sum(a, start, n):
    """numpy's pairwise sum of at most 128 values: 8 accumulators, then the rest in turn (in
    ``a``'s float type, as numpy adds)."""
    if n < 8:
        res = np.zeros(1, a.dtype)[0]
        for i in range(n):
            res += a[start + i]
        return res
    r = np.empty(8, a.dtype)
    for j in range(8):
        r[j] = a[start + j]
    i = 8
    while i < n - n % 8:
        for j in range(8):
            r[j] += a[start + i + j]
        i += 8
    res = ((r[0] + r[1]) + (r[2] + r[3])) + ((r[4] + r[5]) + (r[6] + r[7]))
    while i < n:
        res += a[start + i]
        i += 1
    return res


@nb.njit(cache=True)
def pairwise_sum(a, start, n):
    """``numpy.sum`` of ``a[start:start + n]`` (float64 or float32, contiguous) in numpy's own order
    (numpy's ``pairwise_sum``): halves (the first a multiple of 8 long) summed apart down to
    blocks of at most 128 values, :func:`_block_sum`. The recursion runs on an explicit
    stack (numba's cache does not keep recursive functions)."""
    if n <= 128:
        return _block_sum(a, start, n)
    todo = np.empty((128, 3), np.int64)  # (start, length, 1: add the two values on top)
    vals = np.empty(128, a.dtype)
    top, nv = 1, 0
    todo[0, 0], todo[0, 1], todo[0, 2] = start, n, 0
    while top > 0:
        top -= 1
        s, m, join = todo[top, 0], todo[top, 1], todo[top, 2]
        if join:
            vals[nv - 2] = vals[nv - 2] + vals[nv - 1]
            nv -= 1
        elif m <= 128:
            vals[nv] = _block_sum(a, s, m)
            nv += 1
        else:
            m2 = m // 2
            m2 -= m2 % 8
            todo[top, 0], todo[top, 1], todo[top, 2] = s, m, 1
            todo[top + 1, 0], todo[top + 1, 1], todo[top + 1, 2] = s + m2, m - m2, 0
            todo[top + 2, 0], todo[top + 2, 1], todo[top + 2, 2] = s, m2, 0
            top += 3
    return vals[0]


@nb.njit(cache=True)
def lk_sums(still, gx, gy, r, thr):
    """The normal equations' sums of one Lucas-Kanade step of
    :meth:`tracking.registration.Registration.shift`, float64, in numpy's summation order.

    Over the points that are ``still`` and whose residual ``|r| < thr`` (float32: a point
    off the background by more than the coarse threshold is something moving), with the
    background's gradients ``a = gx``, ``c = gy`` (DN / px) and residuals ``r`` (DN) as
    float64: ``(sum a a, sum a c, sum c c, sum a r, sum c r)``.
    """
    n = 0
    for i in range(r.shape[0]):
        n += still[i] and abs(r[i]) < thr
    prods = np.empty((5, n))
    k = 0
    for i in range(r.shape[0]):
        if still[i] and abs(r[i]) < thr:
            a, c, rv = np.float64(gx[i]), np.float64(gy[i]), np.float64(r[i])
            prods[0, k], prods[1, k], prods[2, k] = a * a, a * c, c * c
            prods[3, k], prods[4, k] = a * rv, c * rv
            k += 1
    return (pairwise_sum(prods[0], 0, n), pairwise_sum(prods[1], 0, n),
            pairwise_sum(prods[2], 0, n), pairwise_sum(prods[3], 0, n),
            pairwise_sum(prods[4], 0, n))


@nb.njit(cache=True)
def shift_scores(still, ju, jv, r, thr, tiles, n_tiles):
    """The sums of :meth:`tracking.registration.Registration._shift_sd`, in numpy's order:
    ``(sum ju ju, sum ju jv, sum jv jv)`` over the points that are ``still`` with ``|r| < thr``
    (:func:`lk_sums`' first three), and each tile's scores ``sum ju r``, ``sum jv r`` over
    them, (n_tiles, 2) float64, added point by point as ``np.bincount`` does (``ju``, ``jv``
    the gain times the gradients, DN / px, ``r`` the residuals, DN, float32; ``tiles`` each
    point's tile)."""
    scores = np.zeros((n_tiles, 2))
    for i in range(r.shape[0]):
        if still[i] and abs(r[i]) < thr:
            rv = np.float64(r[i])
            t = tiles[i]
            scores[t, 0] += np.float64(ju[i]) * rv
            scores[t, 1] += np.float64(jv[i]) * rv
    saa, sac, scc, _, _ = lk_sums(still, ju, jv, r, thr)
    return saa, sac, scc, scores


@nb.njit(cache=True)
def coarse_outside(low, lo, hi, slack):
    """Coarse luma foreground, (h, w) uint8 0/1: ``low`` below ``lo - slack`` or above ``hi +
    slack``, each bound clipped to [0, 255] and truncated to an integer as numpy's
    ``np.clip(lo - slack, 0, 255).astype(np.uint8)`` does (``slack`` float32, DN; an empty
    (0, 0) ``slack``: the bounds as they are)."""
    h, w = low.shape
    mask = np.empty((h, w), np.uint8)
    zero, full = np.float32(0.0), np.float32(255.0)
    widen = slack.shape[0] > 0
    for i in range(h):
        for j in range(w):
            a, b = lo[i, j], hi[i, j]
            if widen:
                a = np.uint8(min(max(np.float32(a) - slack[i, j], zero), full))
                b = np.uint8(min(max(np.float32(b) + slack[i, j], zero), full))
            x = low[i, j]
            mask[i, j] = x < a or x > b
    return mask


@nb.njit(cache=True)
def select(s, k):
    """The ``k``-th smallest value of the float vector ``s`` (from 0), partitioning ``s`` in
    place around it (``s[:k] <= s[k] <= s[k + 1:]``; quickselect with a median-of-three pivot
    and a three-way partition, linear also when most values are equal): the value
    ``np.partition`` puts there, whatever the algorithm."""
    lo, hi = 0, s.shape[0] - 1
    while hi > lo:
        mid = (lo + hi) // 2
        a, b, c = s[lo], s[mid], s[hi]
        pivot = max(min(a, b), min(max(a, b), c))  # the median of the three
        # three-way partition of s[lo:hi + 1]: < pivot, == pivot, > pivot
        lt, i, gt = lo, lo, hi
        while i <= gt:
            v = s[i]
            if v < pivot:
                s[i], s[lt] = s[lt], v
                lt += 1
                i += 1
            elif v > pivot:
                s[i], s[gt] = s[gt], v
                gt -= 1
            else:
                i += 1
        if k < lt:
            hi = lt - 1
        elif k > gt:
            lo = gt + 1
        else:
            return pivot
    return s[k]


@nb.njit(cache=True)
def median(x):
    """``np.median`` of a float vector (float32 or float64, not empty): its middle value, or
    the mean of the two middle ones in ``x``'s float type (numpy's mean of the pair; halving
    is exact), as float64."""
    s = x.copy()
    n = s.shape[0]
    k = n // 2
    b = select(s, k)
    if n % 2 == 1:
        return np.float64(b)
    a = s[0]
    for i in range(1, k):  # the largest value below the middle: the (k - 1)-th smallest
        a = max(a, s[i])
    return np.float64(a + b) / 2.0
