"""Compiled (numba) per-pixel work of :meth:`tracking.background.Foreground.patch`.

A box's patch is a dozen array operations per channel on a few hundred pixels (most boxes are
16-30 px: specks, limbs, the disc): numpy's fixed cost per call, not the pixels, was most of
it. These kernels do the same float32 arithmetic in the same order, one pass per box:

* :func:`box_constants`, the box's threshold-free arrays: ``d_Y = I - g B``, the chroma
  differences ``I_c - B_c``, the frame values, and the shadow test's parts, ``r = I / max(g B,
  1)`` in :data:`tracking.background.SHADOW_RATIO` and each chroma plane's distance from the
  background's shade ``|I_c - 128 - r (B_c - 128)|``;
* :func:`box_masks`, the foreground masks at given thresholds: a channel outside its band
  ``[min(m - t, lo - t/2), max(m + t, hi + t/2)]`` (luma: times the gain ``g``, ``t`` widened
  by the registration's slack), shadows (both shadow parts below half the chroma threshold)
  excepted.

Every scalar enters as float32, as numpy's own promotion of a Python float against float32
arrays does: the results equal :meth:`Foreground._box_constants_numpy` and
:func:`tracking.background._outside_band`'s to the bit (``tests/test_tracking_patch_fast.py``).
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
