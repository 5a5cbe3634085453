"""Registration of a frame against a fixed camera's background: the frame's translation and
the camera's own shift (a tripod in wind), by Lucas-Kanade on the coarse luma.

The translation aligns the background's texture with the frame (a swaying tree line's too):
the frame is compared with the background there. The camera's shift is refined from it away
from what moves and kept only along the axes the scene fixes (:data:`SHIFT_SIGNIFICANCE`
standard errors, :meth:`Registration._shift_sd`): measured positions are moved by it into the
background's image frame (:mod:`tracking.background`, :func:`tracking.detect_video.detect_video`).

Pixel convention: OpenCV, pixel ``(u, v)`` is the centre of column ``u``, row ``v``.
"""

from __future__ import annotations

from collections.abc import Callable

import cv2
import numpy as np

from . import background_fast

SHIFT_DEADBAND_PX = 0.1  # full-resolution px; below this: no registration
LK_ITERATIONS = 3
MOVING_REACH = 3  # coarse px a registration point sees: the smoothing's 2 and the gradient's 1
SHIFT_SIGNIFICANCE = 3.0  # an axis of the shift under this many standard errors: not registered
SHIFT_TILES = 8  # per axis: the tiles whose residuals the shift's standard error treats as one
REGISTRATION_ERROR_PX = 0.3  # px: the shift's error on shaking footage (rendered shake)


class Registration:
    """Lucas-Kanade registration of frames against a background's coarse luma.

    Parameters
    ----------
    low : (h, w) uint8
        The background's coarse (down-sampled) median luma.
    low_scale : int
        Its down-sampling factor: full-resolution px per coarse px.
    """

    def __init__(self, low: np.ndarray, low_scale: int) -> None:
        self.low_scale = low_scale
        # the smoothed coarse luma and its gradients (DN / px)
        smooth = _smooth(low)
        self._lk = (smooth, *gradients(smooth))
        self._lk3 = cv2.merge(self._lk)  # the three as channels: one resampling moves all
        # the sums run over the best-textured tenth of the pixels (away from the border)
        mag = self._lk[1] ** 2 + self._lk[2] ** 2
        mag[:3], mag[-3:], mag[:, :3], mag[:, -3:] = 0.0, 0.0, 0.0, 0.0
        n = max(200, mag.size // 10)
        idx = np.argpartition(mag.ravel(), -n)[-n:]
        ys, xs = np.unravel_index(idx, mag.shape)
        self._lk_points = (ys, xs, *(img[ys, xs] for img in self._lk))
        self._lk_flat = ys * low.shape[1] + xs  # the points' indices in the raveled image
        # the first step's float64 gradients at the points and their products (for its sums)
        a, c = (g.astype(np.float64) for g in self._lk_points[3:])
        self._lk_first = (a, c, a * a, a * c, c * c)
        h, w = low.shape  # each point's tile, for the shift's standard error
        self._lk_tile = (ys * SHIFT_TILES // h) * SHIFT_TILES + xs * SHIFT_TILES // w
        self._reach = np.ones((2 * MOVING_REACH + 1,) * 2, np.uint8)

    def shift(self, low: np.ndarray, gain: float, *, threshold: float,
              moving: Callable[[np.ndarray], np.ndarray], deadband: float = SHIFT_DEADBAND_PX,
              compiled: bool = True) -> tuple[tuple[float, float], tuple[float, float]]:
        """Translation (du, dv) of the frame against the background, full-resolution px, and
        the camera's: its axes the scene fixes (0 along the others).

        Lucas-Kanade on the coarse luma, both smoothed (:func:`_smooth`): ``f(x) = g b(x - d)``,
        linearised, ``r = f - g b(x - d) ~ -g grad b . delta``, solved by least squares over
        the best-textured tenth of the pixels away from anything that moves, iterated on the
        resampled background, points off the background by more than the coarse threshold
        left out (something moving): the translation, which aligns the background's texture
        with the frame (its swaying trees too: the comparison wants them aligned). The
        camera's motion is refined from it without every point within :data:`MOVING_REACH`
        coarse px of the frame's coarse luma foreground whatever the shift (outside the band
        widened by the gradient times the translation plus its error: the soft margins of a
        person moving are under the threshold and pull the estimate along their motion),
        and kept along the axes where it exceeds :data:`SHIFT_SIGNIFICANCE` of its standard
        errors (:meth:`_shift_sd`); 0 along an axis the scene does not fix (along u, a
        swaying tree line is all the texture of a field; a flat field): there a measured
        shift is worse than none for moving positions into the background's image frame.
        Both are 0 when the translation falls under the dead band. ``threshold``: the coarse
        luma threshold, DN; ``moving(translation)``: the frame's coarse foreground (uint8 0/1)
        whatever the camera's shift up to ``translation`` (full-resolution px) and its error.
        Accurate to ~0.05 px on frames shifted by known amounts. ``compiled`` takes each step's
        sums in one compiled pass (:func:`tracking.background_fast.lk_sums`, equal to the numpy
        reference's to the bit)."""
        f = _smooth(low)
        fp = f.ravel().take(self._lk_flat)
        # leave out what moves: points off the background by more than a threshold
        still = np.abs(fp - gain * self._lk_points[2]) < threshold
        got = self._lk_steps(fp, gain, still, np.zeros(2), threshold, first=True,
                             deadband=deadband, compiled=compiled)
        if got is None:
            return (0.0, 0.0), (0.0, 0.0)  # no texture to register on, or under the dead band
        align = got[0] * self.low_scale
        # the camera: also away from what moves whatever the camera's shift, up to that
        # estimate and its error
        near = cv2.dilate(moving(align), self._reach).ravel().take(self._lk_flat)
        if near.any():
            still = still & (near == 0)
            got = self._lk_steps(fp, gain, still, got[0], threshold, b=got[1], compiled=compiled)
        camera = np.zeros(2)
        if got is not None:
            d, (b, gx, gy) = got
            # along the axes the scene fixes (not a swaying tree line's u, a flat field's)
            sd = self._shift_sd(fp - gain * b, gain * gx, gain * gy, still, threshold,
                                compiled=compiled)
            full = d * self.low_scale
            camera = np.where(np.abs(full) >= SHIFT_SIGNIFICANCE * sd, full, 0.0)
        return (float(align[0]), float(align[1])), (float(camera[0]), float(camera[1]))

    def _shift_sd(self, r: np.ndarray, ju: np.ndarray, jv: np.ndarray, still: np.ndarray,
                  threshold: float, *, compiled: bool = True) -> np.ndarray:
        """Standard error (u, v) of a Lucas-Kanade shift, full-resolution px: the sandwich
        covariance ``A^-1 (sum_t s_t s_t^T) A^-1`` of the least squares ``A delta = -sum j r``
        (``A = sum j j^T`` over the points used, those ``still`` with ``|r|`` under the coarse
        threshold; ``j = (ju, jv)``, the model's gain times its gradients, DN / coarse px; ``r``
        the residuals at the shift, DN), with the scores ``j r`` summed per tile of a
        :data:`SHIFT_TILES` x :data:`SHIFT_TILES` grid before their spread is taken: the
        residuals of neighbouring points are not independent (a branch swaying, the margin
        of something moving, an edge the registration misplaces move together). ``compiled``
        takes the sums in one compiled pass (:func:`tracking.background_fast.shift_scores`,
        equal to the numpy reference's to the bit)."""
        n = SHIFT_TILES * SHIFT_TILES
        if compiled:
            saa, sac, scc, scores = background_fast.shift_scores(
                still, ju, jv, r, np.float32(threshold), self._lk_tile, n)
            A = np.array([[saa, sac], [sac, scc]])
        else:
            use = still & (np.abs(r) < threshold)
            ju, jv, r = (x[use].astype(np.float64) for x in (ju, jv, r))
            A = np.array([[np.sum(ju * ju), np.sum(ju * jv)], [np.sum(ju * jv), np.sum(jv * jv)]])
            tiles = self._lk_tile[use]
            scores = np.stack([np.bincount(tiles, ju * r, n), np.bincount(tiles, jv * r, n)], axis=1)
        if not np.linalg.det(A) > 0:
            return np.full(2, np.inf)
        Ai = np.linalg.inv(A)
        cov = Ai @ (scores.T @ scores) @ Ai
        return np.sqrt(np.maximum(np.diag(cov), 0.0)) * self.low_scale

    def _lk_steps(self, fp: np.ndarray, gain: float, still: np.ndarray, d: np.ndarray,
                  threshold: float, *,
                  b: tuple[np.ndarray, ...] | None = None, first: bool = False,
                  deadband: float | None = None, compiled: bool = True
                  ) -> tuple[np.ndarray, tuple[np.ndarray, ...]] | None:
        """Up to :data:`LK_ITERATIONS` Lucas-Kanade steps of :meth:`shift` from ``d`` (coarse
        px) over the ``still`` points (and, each step, those within the coarse threshold of
        the moved background): the shift and the background and its gradients at the points
        moved by it, ``(b, gx, gy)``, or None where there is no texture to register on (or,
        with a ``deadband`` in full-resolution px, where the shift falls under it after a
        step: the frame is not registered).
        ``b`` is the background at the points moved by ``d`` (None: the model's own, ``d``
        zero); ``first`` takes the first step's products from the model."""
        ys, xs = self._lk_points[:2]
        b, gx, gy = self._lk_points[2:] if b is None else b
        d = d.copy()
        for it in range(LK_ITERATIONS):
            r = fp - gain * b
            # float64 sums in numpy's own (pairwise, single-threaded) order: a threaded BLAS
            # dot product's rounding depends on the threads it gets, and the dead band is sharp
            if compiled:
                saa, sac, scc, sar, scr = background_fast.lk_sums(still, gx, gy, r,
                                                                  np.float32(threshold))
            else:
                if it == 0 and first:  # the points unmoved: all still ones, the model's products
                    ok = still
                    a, c, aa, ac, cc = (x[ok] for x in self._lk_first)
                    rv = r[ok].astype(np.float64)
                else:
                    ok = still & (np.abs(r) < threshold)
                    a, c, rv = (x[ok].astype(np.float64) for x in (gx, gy, r))
                    aa, ac, cc = a * a, a * c, c * c
                saa, sac, scc = float(np.sum(aa)), float(np.sum(ac)), float(np.sum(cc))
                sar, scr = np.sum(a * rv), np.sum(c * rv)
            A = gain * gain * np.array([[saa, sac], [sac, scc]])
            if not A[0, 0] > 0 or np.linalg.det(A) < 1e-6 * A[0, 0] * A[1, 1]:
                return None
            step = -np.linalg.solve(A, gain * np.array([sar, scr]))
            d += step
            if deadband is not None and np.hypot(*d) * self.low_scale < deadband:
                return None
            # the background and its gradients at the points, moved: b(x - d)
            b, gx, gy = _at(self._lk3, xs - d[0], ys - d[1]).T
            if np.hypot(*step) < 0.005:
                break
        return d, (b, gx, gy)


def _smooth(low: np.ndarray) -> np.ndarray:
    """The coarse luma smoothed for registration (3x3 box twice, ~1 px: the coarse image
    aliases, and an aliased pattern does not shift as a whole), float32."""
    f = low.astype(np.float32)
    return cv2.blur(cv2.blur(f, (3, 3)), (3, 3))


def _at(img: np.ndarray, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Bilinear samples of a float32 image at points ``(x, y)`` (px), border replicated:
    ``(n,)``, or ``(n, channels)`` for a multi-channel image."""
    mx, my = x.astype(np.float32).reshape(1, -1), y.astype(np.float32).reshape(1, -1)
    return cv2.remap(img, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)[0]


def gradients(img: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Sobel derivatives of a float32 image per pixel (DN / px) along u and v."""
    return (cv2.Sobel(img, cv2.CV_32F, 1, 0, ksize=3, scale=1.0 / 8),
            cv2.Sobel(img, cv2.CV_32F, 0, 1, ksize=3, scale=1.0 / 8))


def translated(img: np.ndarray, d: np.ndarray) -> np.ndarray:
    """``img`` (coarse) moved by ``d`` coarse px: its value at ``x - d`` (bilinear, border
    replicated; unmoved for a zero ``d``)."""
    if not d.any():
        return img
    M = np.float32([[1, 0, d[0]], [0, 1, d[1]]])
    return cv2.warpAffine(img, M, (img.shape[1], img.shape[0]), flags=cv2.INTER_LINEAR,
                          borderMode=cv2.BORDER_REPLICATE)
