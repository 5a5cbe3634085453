"""Colour background of a fixed camera, and each frame's foreground against it.

Model: from sample frames spread over time, per pixel and channel (luma Y at full resolution,
chroma U, V at the video's 4:2:0 half resolution) the median ``m`` and the *envelope*
``[lo, hi]``, the samples' order statistics of rank ``n // 3`` from either end (the
terciles). A pixel is
foreground where a channel leaves its band ``[min(m - t, lo - t/2), max(m + t, hi + t/2)]``,
``t`` that channel's threshold (6 robust noise sigmas, with a floor): a still pixel's band is
``m +- t``, a swaying leaf's or a flickering lamp's spans what the pixel does (and, for a
pixel that varies, what its neighbours within :data:`SWAY_PX` do), so the background's own
variation does not count. A moving disc covers a pixel in fewer than a
quarter of the samples and leaves the envelope unchanged.

Each frame is compared after two global corrections measured on the coarse image (luma
down-sampled by :data:`LOW_SCALE`):

* gain: the median ratio of frame to background luma (auto-exposure drift, mains flicker),
  applied to the background luma when it departs from 1 by more than :data:`GAIN_DEADBAND`;
* shift: the frame's translation against the background (a tripod in wind), by Lucas-Kanade
  steps on the coarse luma with foreground pixels left out; when it exceeds
  :data:`SHIFT_DEADBAND_PX` the background is resampled at the shifted position (its luma band
  widened by the shift's error, :data:`REGISTRATION_ERROR_PX`, times the local gradient), and
  measured centres are moved back into the background's image frame.

Shadows (a ball's on the floor, a person's on the grass) are not foreground: pixels darker
than the background by a factor ``r`` in :data:`SHADOW_RATIO` whose chroma's offset from
neutral is the background's times ``r`` to half the chroma threshold (colour models only).

Chroma siting: sample ``(i, j)`` of a 4:2:0 plane sits at luma position ``u = 2 j,
v = 2 i + 0.5`` (H.264's default, "left").

Pixel convention: OpenCV, pixel ``(u, v)`` is the centre of column ``u``, row ``v``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

LOW_SCALE = 4  # coarse image = luma / 4 (chroma / 2) per axis
GAIN_DEADBAND = 0.01  # |gain - 1| below this: no gain correction
SHIFT_DEADBAND_PX = 0.1  # full-resolution px; below this: no registration
LK_ITERATIONS = 2
LK_SHARE = 30  # one registration point per this many coarse pixels (the best-textured)
OUTLIER_FACTOR = 3.0  # thresholds off the background that make a registration point an outlier
REGISTRATION_ERROR_PX = 0.3  # px: the shift's error on shaking footage (rendered shake)
SWAY_PX = 2  # px a varying pixel's envelope is widened to its neighbours'
SHADOW_RATIO = (0.4, 0.92)  # luma / background luma of a shadow (with the background's chroma)


def median_image(samples: list[np.ndarray]) -> np.ndarray:
    """Per-pixel median of equally sized uint8 images (the lower middle value for an even count).

    Equals ``np.partition(stack, (n-1)//2, axis=0)[(n-1)//2]``; see :func:`sorted_images`.
    """
    vals = sorted_images(samples)
    return vals[(len(vals) - 1) // 2]


def sorted_images(samples: list[np.ndarray]) -> list[np.ndarray]:
    """Per-pixel order statistics of equally sized uint8 images: ``out[k]`` is each pixel's
    ``k``-th smallest value.

    An odd-even transposition sorting network of ``cv2.min``/``cv2.max`` compare-exchanges
    (``n`` rounds sort ``n`` values exactly), without stacking the frames, at memory speed. It
    works in place on copies of the samples plus one spare image (no fresh memory per exchange).
    """
    vals = [np.array(s, dtype=np.uint8, order="C", copy=True) for s in samples]
    if any(v.shape != vals[0].shape or np.asarray(s).dtype != np.uint8
           for v, s in zip(vals, samples, strict=True)):
        raise ValueError("median_image needs uint8 images of one size")
    n = len(vals)
    spare = np.empty_like(vals[0])
    for r in range(n):
        for i in range(r % 2, n - 1, 2):  # compare-exchange (i, i+1): ascending order
            cv2.min(vals[i], vals[i + 1], dst=spare)
            cv2.max(vals[i], vals[i + 1], dst=vals[i + 1])
            vals[i], spare = spare, vals[i]
    return vals


def threshold_for(noise: float, *, floor: float = 12.0) -> float:
    """Foreground threshold on a channel's excess over its envelope, DN: 6 robust sigmas, at
    least ``floor``."""
    return max(floor, 6.0 * noise)


def half(img: np.ndarray) -> np.ndarray:
    """Down-sample by 2 per axis (2x2 means, OpenCV's fast area path)."""
    h, w = img.shape[:2]
    return cv2.resize(img, (max(1, w // 2), max(1, h // 2)), interpolation=cv2.INTER_AREA)


def coarse(img: np.ndarray, factor: int) -> np.ndarray:
    """Down-sample by ``factor`` (a power of 2) per axis, by repeated 2x2 means."""
    while factor > 1:
        img, factor = half(img), factor // 2
    return img


def _robust_noise(samples: list[np.ndarray], mid: int) -> float:
    """Robust sigma (1.4826 MAD) of sample ``mid`` minus the samples' per-pixel median, on
    every fourth pixel of every fourth row, DN (at least 1)."""
    grid = [x[::4, ::4] for x in samples]
    d = np.abs(grid[mid].astype(np.int16) - median_image(grid).astype(np.int16))
    return max(1.0, 1.4826 * float(np.median(d)))


@dataclass(frozen=True)
class _Channels:
    """One plane's median and tercile envelope (uint8 arrays)."""

    median: np.ndarray
    lo: np.ndarray
    hi: np.ndarray


@dataclass(frozen=True)
class _Band:
    """One plane's median and background band (uint8 arrays): a value below ``lower`` or
    above ``upper`` is foreground."""

    median: np.ndarray
    lower: np.ndarray
    upper: np.ndarray


def _band(med: np.ndarray, lo: np.ndarray, hi: np.ndarray, t: float
          ) -> tuple[np.ndarray, np.ndarray]:
    """Background band ``[min(med - t, lo - t/2), max(med + t, hi + t/2)]`` (uint8, saturated):
    a still pixel's is ``med +- t``; a varying pixel's envelope ``[lo, hi]`` widens it."""
    def full(x: float) -> np.ndarray:
        return np.full_like(med, int(round(min(x, 255))))
    lower = cv2.min(cv2.subtract(med, full(t)), cv2.subtract(lo, full(t / 2)))
    upper = cv2.max(cv2.add(med, full(t)), cv2.add(hi, full(t / 2)))
    return lower, upper


def _envelope(vals: list[np.ndarray], vary: float, reach: int, *, open_noise: bool
              ) -> _Channels:
    """A plane's median and envelope from the samples' order statistics ``vals``.

    Where the samples vary by more than ``vary`` DN (over 2x2 pixels or more when
    ``open_noise``: noise varies a pixel here and there; a swaying branch or an edge the
    camera's shake moves, a band of them) the envelope is widened to its neighbours' within
    ``reach`` px: the samples catch part of a slow sway, not all of it.
    """
    n = len(vals)
    q = n // 3  # lower tercile order statistic (0 for fewer than 3 samples: the minimum)
    med, lo, hi = vals[(n - 1) // 2], vals[q], vals[n - 1 - q]
    varying = cv2.compare(cv2.subtract(hi, lo), int(round(vary)), cv2.CMP_GT)
    if open_noise:
        varying = cv2.morphologyEx(varying, cv2.MORPH_OPEN, np.ones((2, 2), np.uint8))
    if cv2.countNonZero(varying):
        k = np.ones((2 * reach + 1, 2 * reach + 1), np.uint8)
        near = cv2.dilate(varying, k) > 0
        lo, hi = lo.copy(), hi.copy()
        lo[near] = cv2.erode(lo, k)[near]
        hi[near] = cv2.dilate(hi, k)[near]
    return _Channels(med, lo, hi)


TILE = 64  # px: the full-resolution planes are computed in tiles of this size, when needed
TILE_MARGIN = 6  # px of neighbours a tile's computation reads (the envelope's widening: 4)


class _LazyPlanes:
    """Full-resolution median and widened envelope of one plane, interleaved as
    ``planes[..., (median, lo, hi)]`` (uint8), and the median's gradient magnitude (DN / px,
    float32, optional), computed tile by tile where a patch needs them.

    Every value equals that of the same computation over the whole plane: a tile is computed
    with :data:`TILE_MARGIN` px of neighbours (the widening reaches 4; OpenCV's morphology
    ignores pixels beyond the image, as it does at the plane's own border).
    """

    def __init__(self, samples: list[np.ndarray], vary: float, *, gradient: bool = False) -> None:
        self.samples, self.vary = samples, vary
        h, w = samples[0].shape
        self.planes = np.empty((h, w, 3), np.uint8)
        self.grad = np.empty((h, w), np.float32) if gradient else None
        self._done = np.zeros((-(-h // TILE), -(-w // TILE)), bool)

    def ensure(self, x0: int, y0: int, x1: int, y1: int) -> None:
        """Compute the tiles that cover pixels ``[x0, x1) x [y0, y1)`` (clipped) and are not
        yet computed."""
        h, w = self.planes.shape[:2]
        tx0, ty0 = max(0, x0 // TILE), max(0, y0 // TILE)
        tx1, ty1 = min(self._done.shape[1], -(-x1 // TILE)), min(self._done.shape[0], -(-y1 // TILE))
        if tx1 <= tx0 or ty1 <= ty0:
            return
        todo = ~self._done[ty0:ty1, tx0:tx1]
        if not todo.any():
            return
        rows, cols = np.nonzero(todo)  # one rectangle over the missing tiles
        ty0, ty1 = ty0 + int(rows.min()), ty0 + int(rows.max()) + 1
        tx0, tx1 = tx0 + int(cols.min()), tx0 + int(cols.max()) + 1
        X0, Y0, X1, Y1 = tx0 * TILE, ty0 * TILE, min(w, tx1 * TILE), min(h, ty1 * TILE)
        m = TILE_MARGIN
        a0, b0, a1, b1 = max(0, X0 - m), max(0, Y0 - m), min(w, X1 + m), min(h, Y1 + m)
        ch = _envelope(sorted_images([s[b0:b1, a0:a1] for s in self.samples]), self.vary,
                       SWAY_PX, open_noise=True)
        inner = (slice(Y0 - b0, Y1 - b0), slice(X0 - a0, X1 - a0))
        self.planes[Y0:Y1, X0:X1] = cv2.merge([ch.median, ch.lo, ch.hi])[inner]
        if self.grad is not None:
            gx, gy = _gradients(ch.median.astype(np.float32))
            self.grad[Y0:Y1, X0:X1] = cv2.magnitude(gx, gy)[inner]
        self._done[ty0:ty1, tx0:tx1] = True


class BackgroundModel:
    """Colour background of a fixed camera from sample frames spread over time.

    The coarse image's model (whole-frame search, registration) is built at once from the
    down-sampled samples; the full-resolution planes are computed only where a patch is
    looked at (:class:`_LazyPlanes`), so a model costs little more than the samples' coarse
    images however large the frame.

    Parameters
    ----------
    samples : sequence of (h, w) uint8 arrays
        Luma of frames spread over time (an odd number >= 3 is best). Kept, not copied: they
        must not change while the model is used.
    chroma : sequence of (2, ceil(h/2), ceil(w/2)) uint8 arrays, optional
        The same frames' 4:2:0 chroma planes (:attr:`tracking.video.Frame.chroma`); without
        them the model is luma only.
    low_scale : int
        Down-sampling factor (a power of 2) of the coarse image for whole-frame searches.

    Attributes
    ----------
    image : (h, w) uint8
        Per-pixel median luma (computed on first access).
    noise, chroma_noise : float
        Robust noise of a frame against the median, DN (luma; chroma or nan).
    """

    def __init__(self, samples: list[np.ndarray], *, chroma: list[np.ndarray] | None = None,
                 low_scale: int = LOW_SCALE) -> None:
        if not samples:
            raise ValueError("BackgroundModel needs at least one sample frame")
        if low_scale < 2 or low_scale & (low_scale - 1):
            raise ValueError(f"low_scale must be a power of 2 (>= 2), got {low_scale}")
        samples = [np.asarray(x) for x in samples]
        if any(x.dtype != np.uint8 or x.shape != samples[0].shape or x.ndim != 2 for x in samples):
            raise ValueError("BackgroundModel needs uint8 images of one size")
        self.low_scale = s = int(low_scale)
        mid = len(samples) // 2
        self.noise = _robust_noise(samples, mid)
        self.thr_y = threshold_for(self.noise)
        # down-sampling averages noise: the coarse threshold is lower, with a floor
        self.low_thr_y = max(8.0, self.thr_y / max(1.0, s / 2))
        self.y = _LazyPlanes(samples, max(2.0, self.thr_y / 4), gradient=True)
        self._low_y, spread = _coarse_band([coarse(x, s) for x in samples], self.low_thr_y)
        self.low = self._low_y.median
        self.c: tuple[_LazyPlanes, _LazyPlanes] | None = None
        self._low_c: tuple[_Band, _Band] | None = None
        self.chroma_noise = float("nan")
        self.thr_c = self.low_thr_c = math.inf
        if chroma is not None:
            if len(chroma) != len(samples):
                raise ValueError("BackgroundModel needs one chroma sample per luma sample")
            planes = [[np.asarray(c[k]) for c in chroma] for k in range(2)]
            self.chroma_noise = max(_robust_noise(p, mid) for p in planes)
            self.thr_c = threshold_for(self.chroma_noise, floor=8.0)
            self.low_thr_c = max(6.0, self.thr_c / max(1.0, s / 2))
            vary = max(2.0, self.thr_c / 4)
            self.c = tuple(_LazyPlanes(p, vary) for p in planes)
            self._low_c = tuple(_coarse_band([coarse(x, s // 2) for x in p], self.low_thr_c)[0]
                                for p in planes)
            self._low_c_bands = cv2.merge([b for band in self._low_c for b in (band.lower, band.upper)])
        self._bounds_key: tuple[float, bool] | None = None
        self._bounds: tuple[np.ndarray, np.ndarray] | None = None
        # Lucas-Kanade registration: the smoothed coarse luma and its gradients (DN / px), at
        # the coarse scale and (a first, cheap look) at twice it
        self._low_f = self.low.astype(np.float32)
        self._lk = _lk_points(self.low, spread)
        self._lk2 = _lk_points(half(self.low), half(spread))
        # a registered frame is off by up to REGISTRATION_ERROR_PX, which moves an edge's value
        # by that much times its gradient (DN / px): the coarse band widened by that
        lgx, lgy = _gradients(self._low_f)
        slack = cv2.magnitude(lgx, lgy) * (REGISTRATION_ERROR_PX / self.low_scale)
        slack = np.clip(np.round(slack), 0, 255).astype(np.uint8)
        self._low_y_registered = (cv2.subtract(self._low_y.lower, slack),
                                  cv2.add(self._low_y.upper, slack))

    @property
    def shape(self) -> tuple[int, int]:
        return self.y.planes.shape[:2]

    @property
    def image(self) -> np.ndarray:
        """Per-pixel median luma, (h, w) uint8 (the whole plane computed)."""
        h, w = self.shape
        self.y.ensure(0, 0, w, h)
        return np.ascontiguousarray(self.y.planes[..., 0])

    @property
    def has_colour(self) -> bool:
        return self.c is not None

    def ensure(self, x0: int, y0: int, x1: int, y1: int) -> None:
        """Compute the full-resolution planes over luma pixels ``[x0, x1) x [y0, y1)``."""
        self.y.ensure(x0, y0, x1, y1)
        if self.c is not None:
            for p in self.c:
                p.ensure(x0 // 2, y0 // 2, -(-x1 // 2), -(-y1 // 2))

    def compare(self, image: np.ndarray, chroma: np.ndarray | None = None, *,
                register: bool = True) -> Foreground:
        """The foreground of one frame against this background (see the module docstring).

        Parameters
        ----------
        image : (h, w) uint8
            The frame's luma.
        chroma : (2, h2, w2) uint8, optional
            Its chroma planes (ignored by a luma-only model).
        register : bool
            Estimate the frame's gain and shift (else both are the identity).
        """
        if image.shape != self.shape:
            raise ValueError(f"frame is {image.shape[1]}x{image.shape[0]} but the background is "
                             f"{self.shape[1]}x{self.shape[0]}")
        low = coarse(image, self.low_scale)
        gain, shift = 1.0, (0.0, 0.0)
        if register:
            gain = self._gain(low)
            shift = self._shift(low, gain)
        return Foreground(self, image, chroma if self.c is not None else None, low, gain, shift)

    # ------------------------------------------------------------------ global corrections
    def _gain(self, low: np.ndarray) -> float:
        """Median ratio of the frame's coarse luma to the background's (sparse grid)."""
        b = self._low_f[::6, ::6]
        f = low[::6, ::6].astype(np.float32)
        ok = b >= 24.0
        if np.count_nonzero(ok) < 30:
            return 1.0
        g = float(np.median(f[ok] / b[ok]))
        return g if abs(g - 1.0) > GAIN_DEADBAND else 1.0

    def _shift(self, low: np.ndarray, gain: float, *, deadband: float = SHIFT_DEADBAND_PX
               ) -> tuple[float, float]:
        """Translation (du, dv) of the frame against the background, full-resolution px.

        Lucas-Kanade (:func:`_lucas_kanade`): one step at twice the coarse scale (a quarter
        of its pixels) first: a frame that moved by less than half the dead band there is
        taken as still (a fixed camera's frames cost little more); else refined on the
        coarse image from that estimate (:data:`LK_ITERATIONS` steps). Accurate to ~0.05 px
        on rendered frames of a shaking camera; swaying trees and people in view add
        ~0.1-0.4 px along the sway.
        """
        s = self.low_scale
        d2 = _lucas_kanade(_smooth(half(low)), self._lk2, gain, self.low_thr_y,
                           np.zeros(2), 2 * s, 0.0, iterations=1)
        if d2 is None or np.hypot(*d2) * 2 * s < 0.5 * deadband:
            return (0.0, 0.0)
        d = _lucas_kanade(_smooth(low), self._lk, gain, self.low_thr_y, 2.0 * d2, s, deadband)
        if d is None or np.hypot(*d) * s < deadband:
            return (0.0, 0.0)
        return float(d[0] * s), float(d[1] * s)

    def low_bounds(self, gain: float, *, registered: bool = False
                   ) -> tuple[np.ndarray, np.ndarray]:
        """Coarse luma background band scaled by the frame's gain (uint8, saturated); for a
        registered frame widened by the registration's error times the local gradient."""
        key = (gain, registered)
        if self._bounds_key != key:
            lo, hi = self._low_y_registered if registered else (self._low_y.lower, self._low_y.upper)
            if gain != 1.0:
                lo, hi = cv2.convertScaleAbs(lo, alpha=gain), cv2.convertScaleAbs(hi, alpha=gain)
            self._bounds = (lo, hi)
            self._bounds_key = key
        return self._bounds


def _coarse_band(samples: list[np.ndarray], t: float) -> tuple[_Band, np.ndarray]:
    """The coarse image's median and band (:func:`_band`, threshold ``t``) from the samples'
    coarse images (where they vary beyond noise, which down-sampling leaves at a quarter or
    less, the envelope is widened to the neighbouring coarse pixels'), and the samples' own
    spread (tercile range before widening, uint8)."""
    vals = sorted_images(samples)
    q = len(vals) // 3
    ch = _envelope(vals, max(2.0, t / 4), 1, open_noise=False)
    return _Band(ch.median, *_band(ch.median, ch.lo, ch.hi, t)), cv2.subtract(vals[-1 - q], vals[q])


def _lk_points(low: np.ndarray, spread: np.ndarray) -> tuple[np.ndarray, ...]:
    """Registration points of a (coarse) background luma: its best-textured tenth of pixels
    (at least 200, away from the border) among those that move with the camera, as
    ``(ys, xs, b, gx, gy, images)``: their positions, the smoothed luma and its gradients
    there, and the three images (for resampling).

    A pixel moved by the camera's shake varies over the samples by its gradient times the
    shake (``spread ~ |grad b| a``), the same ``a`` everywhere; a swaying branch or a person
    varies more. Pixels whose ``spread / |grad b|`` exceeds twice its median over the
    best-textured third (plus the noise's share, 2 DN) are left out: registered on swaying
    trees a frame follows their sway.
    """
    smooth = _smooth(low)
    gx, gy = _gradients(smooth)
    mag = gx**2 + gy**2
    mag[:3], mag[-3:], mag[:, :3], mag[:, -3:] = 0.0, 0.0, 0.0, 0.0
    grad = np.sqrt(mag)
    ratio = spread.astype(np.float32) / np.maximum(grad, 1e-3)
    textured = grad >= np.quantile(grad, 2 / 3)
    limit = 2.0 * float(np.median(ratio[textured])) + 2.0 / np.maximum(grad, 1e-3)
    mag[ratio > limit] = 0.0
    n = min(mag.size, max(600, mag.size // LK_SHARE))
    idx = np.sort(np.argpartition(mag.ravel(), -n)[-n:])
    ys, xs = np.unravel_index(idx, mag.shape)
    stack = cv2.merge([smooth, gx, gy])
    return _LKPoints(idx, xs.astype(np.float32)[None], ys.astype(np.float32)[None],
                     np.ascontiguousarray(stack.reshape(-1, 3)[idx].T), stack)


@dataclass(frozen=True)
class _LKPoints:
    """Registration points (:func:`_lk_points`): positions (flat indices, and the float32
    (1, n) maps of ``x`` and ``y``), the smoothed background luma and its gradients there
    ``(3, n)``, and as an image (h, w, 3) for resampling at moved positions."""

    flat: np.ndarray
    mx: np.ndarray
    my: np.ndarray
    values: np.ndarray
    image: np.ndarray


def _lucas_kanade(f: np.ndarray, pts: _LKPoints, gain: float, thr: float, d: np.ndarray,
                  scale: int, deadband: float, iterations: int = LK_ITERATIONS) -> np.ndarray | None:
    """Shift ``d`` (px of this image, ``scale`` full px each) of the smoothed frame ``f``
    against the background at the points ``pts``, from the start ``d``.

    ``f(x) = g b(x - d)``, linearised, ``r = f - g b(x - d) ~ -g grad b . delta``, solved by
    least squares over the points away from anything that moves, iterated on the resampled
    background (at most ``iterations`` steps; stopped once the shift is inside ``deadband``
    full px or a step is under 0.005 px). None without texture.
    """
    d = np.array(d, dtype=float)
    values = pts.values if not d.any() else _moved_values(pts, d)
    fp = f.ravel()[pts.flat]
    # leave out what moves: points beside anything far off the background (the smoothed edge
    # of a blob is off by less; the camera's shift moves an edge by less), and at each step
    # the points still off by more than a threshold once the shift is applied
    off = cv2.compare(cv2.absdiff(f, gain * pts.image[..., 0]), OUTLIER_FACTOR * thr, cv2.CMP_GE)
    still = cv2.dilate(off, np.ones((5, 5), np.uint8)).ravel()[pts.flat] == 0
    for _ in range(iterations):
        r = fp - gain * values[0]
        ok = still & (np.abs(r) < thr)
        # float64 sums in numpy's own (pairwise, single-threaded) order: a threaded BLAS
        # dot product's rounding depends on the threads it gets, and the dead band is sharp
        a, c, rv = (x[ok].astype(np.float64) for x in (values[1], values[2], r))
        saa, sac, scc = float(np.sum(a * a)), float(np.sum(a * c)), float(np.sum(c * c))
        A = gain * gain * np.array([[saa, sac], [sac, scc]])
        if not A[0, 0] > 0 or np.linalg.det(A) < 1e-6 * A[0, 0] * A[1, 1]:
            return None  # no texture to register on
        step = -np.linalg.solve(A, gain * np.array([np.sum(a * rv), np.sum(c * rv)]))
        d += step
        if np.hypot(*d) * scale < deadband or np.hypot(*step) < 0.005:
            break
        values = _moved_values(pts, d)  # the background and its gradients at x - d
    return d


def _moved_values(pts: _LKPoints, d: np.ndarray) -> np.ndarray:
    """The smoothed background and its gradients at the points moved by ``-d`` (bilinear,
    border replicated), (3, n)."""
    got = cv2.remap(pts.image, pts.mx - np.float32(d[0]), pts.my - np.float32(d[1]),
                    cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    return got[0].T


def _smooth(low: np.ndarray) -> np.ndarray:
    """The coarse luma smoothed for registration (3x3 box twice, ~1 px: the coarse image
    aliases, and an aliased pattern does not shift as a whole), float32."""
    f = low.astype(np.float32)
    return cv2.blur(cv2.blur(f, (3, 3)), (3, 3))


def _gradients(img: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Sobel derivatives of a float32 image per pixel (DN / px) along u and v."""
    return (cv2.Sobel(img, cv2.CV_32F, 1, 0, ksize=3, scale=1.0 / 8),
            cv2.Sobel(img, cv2.CV_32F, 0, 1, ksize=3, scale=1.0 / 8))


def _outside(img: np.ndarray, lo_t: np.ndarray, hi_t: np.ndarray) -> np.ndarray:
    """uint8 mask (0/1): ``img < lo_t`` or ``img > hi_t`` (saturating uint8 arithmetic)."""
    return cv2.compare(cv2.max(cv2.subtract(lo_t, img), cv2.subtract(img, hi_t)), 0,
                       cv2.CMP_GT) // 255


class Foreground:
    """One frame against a :class:`BackgroundModel`: its gain, shift, coarse mask and patches.

    Attributes
    ----------
    gain : float
        Frame / background luma ratio applied to the background (1: none).
    shift : (float, float)
        The frame's translation against the background, full-resolution px ((0, 0): none).
    """

    def __init__(self, bg: BackgroundModel, image: np.ndarray, chroma: np.ndarray | None,
                 low: np.ndarray, gain: float, shift: tuple[float, float]) -> None:
        self.bg, self.image, self.chroma, self.low = bg, image, chroma, low
        self.gain, self.shift = gain, shift
        self._mask: np.ndarray | None = None
        self._cache: dict[tuple[int, int, int, int], list[tuple[np.ndarray, ...]]] = {}

    @property
    def shape(self) -> tuple[int, int]:
        return self.image.shape[:2]

    @property
    def registered(self) -> bool:
        return self.shift != (0.0, 0.0)

    def coarse_mask(self) -> np.ndarray:
        """Foreground of the coarse image, (h / s, w / s) uint8 0/1: any channel outside its
        envelope by more than its coarse threshold (luma after gain; the background moved by
        the frame's shift when registered, its luma band widened by the registration's error
        times the local gradient). Frame pixel coordinates."""
        if self._mask is not None:
            return self._mask
        bg = self.bg
        s = bg.low_scale
        lo_t, hi_t = bg.low_bounds(self.gain, registered=self.registered)
        if self.registered:
            lo_t, hi_t = cv2.split(self._moved(cv2.merge([lo_t, hi_t]), s))
        mask = _outside(self.low, lo_t, hi_t)
        if self.chroma is not None and bg._low_c is not None:
            bands = self._moved(bg._low_c_bands, s)
            for k in range(2):
                plane = coarse(self.chroma[k], s // 2)
                h, w = min(plane.shape[0], mask.shape[0]), min(plane.shape[1], mask.shape[1])
                mask[:h, :w] |= _outside(plane[:h, :w], bands[:h, :w, 2 * k],
                                         bands[:h, :w, 2 * k + 1])
        self._mask = mask
        return mask

    def _moved(self, img: np.ndarray, scale: int) -> np.ndarray:
        """A coarse background image (``scale`` full px per pixel) moved by the frame's shift."""
        if not self.registered:
            return img
        M = np.float32([[1, 0, self.shift[0] / scale], [0, 1, self.shift[1] / scale]])
        return cv2.warpAffine(img, M, (img.shape[1], img.shape[0]), flags=cv2.INTER_LINEAR,
                              borderMode=cv2.BORDER_REPLICATE)

    def patch(self, box: tuple[int, int, int, int], *, sensitivity: float = 1.0) -> Patch:
        """Difference, foreground masks and frame values at full resolution inside ``box``
        (``x0, y0, x1, y1``, px, inside the image); see :class:`Patch`.

        ``sensitivity`` scales the thresholds (< 1 where the disc is expected: a small region
        where a few false pixels are harmless).
        """
        bg = self.bg
        frame, (med, lo, hi) = self._planes(box)
        nc = len(frame)
        # per channel: the gain (luma only) and the threshold
        gains = np.array([self.gain] + [1.0] * (nc - 1), np.float32).reshape(-1, 1, 1)
        t = sensitivity * np.array([bg.thr_y] + [bg.thr_c] * (nc - 1), np.float32).reshape(-1, 1, 1)
        if self.registered:  # its registration's error moves edges: widen the luma band there
            slack = REGISTRATION_ERROR_PX * _sample(bg.y.grad, *box, self.shift[0], self.shift[1], 1)
            t = np.concatenate([t[:1] + slack, np.broadcast_to(t[1:], (nc - 1, *slack.shape))])
        outside = ((frame < gains * np.minimum(med - t, lo - 0.5 * t))
                   | (frame > gains * np.maximum(med + t, hi + 0.5 * t)))
        diff = np.ascontiguousarray(np.moveaxis(frame - gains * med, 0, -1))
        values = np.ascontiguousarray(np.moveaxis(frame, 0, -1))
        luma = outside[0]
        if nc == 1:
            m = luma.astype(np.uint8)
            return Patch(diff, m, m, values)
        # a shadow: darker by a factor r in SHADOW_RATIO, the background's colour scaled by r
        # (in gamma-encoded YCbCr a shade scales luma and the chroma's offset from neutral)
        ratio = frame[0] / np.maximum(gains[0] * med[0], 1.0)
        shadow = (ratio > SHADOW_RATIO[0]) & (ratio < SHADOW_RATIO[1])
        for k in range(1, nc):
            shadow &= np.abs(frame[k] - 128.0 - ratio * (med[k] - 128.0)) < 0.5 * t[k]
        colour = outside[0] | outside[1]
        for k in range(2, nc):
            colour |= outside[k]
        return Patch(diff, (luma & ~shadow).astype(np.uint8), (colour & ~shadow).astype(np.uint8),
                     values)

    def _planes(self, box: tuple[int, int, int, int]) -> tuple[np.ndarray, np.ndarray]:
        """The frame's values (C, h, w) and the background's ``(median, lo, hi)`` (3, C, h, w)
        at the box's pixels, channels Y, U, V (C = 3; chroma up-sampled) or Y (C = 1),
        float32, the background moved by the frame's shift; cached for the frame (a box is
        looked at again with other thresholds)."""
        if box in self._cache:
            return self._cache[box]
        x0, y0, x1, y1 = box
        bg = self.bg
        du, dv = self.shift
        # the background's pixels the box reads (moved by the shift; bilinear, chroma sited)
        m = int(math.ceil(max(abs(du), abs(dv)))) + 6
        bg.ensure(x0 - m, y0 - m, x1 + m, y1 + m)
        colour = self.chroma is not None and bg.c is not None
        nc = 3 if colour else 1
        frame = np.empty((nc, y1 - y0, x1 - x0), np.float32)
        back = np.empty((3, nc, y1 - y0, x1 - x0), np.float32)
        frame[0] = self.image[y0:y1, x0:x1]
        back[:, 0] = np.moveaxis(_sample(bg.y.planes, x0, y0, x1, y1, du, dv, 1), -1, 0)
        if colour:
            for k in range(2):
                frame[k + 1] = _sample(self.chroma[k], x0, y0, x1, y1, 0.0, 0.0, 2)
            for k, p in enumerate(bg.c):
                back[:, k + 1] = np.moveaxis(_sample(p.planes, x0, y0, x1, y1, du, dv, 2), -1, 0)
        self._cache[box] = frame, back
        return frame, back


@dataclass(frozen=True)
class Patch:
    """One box of a frame against the background, full resolution.

    Attributes
    ----------
    diff : (h, w, C) float32
        Frame minus background median per channel, DN: ``C = 3`` (Y, U, V; chroma up-sampled
        to full resolution with its siting) or 1 (luma only).
    luma : (h, w) uint8
        1 where the luma leaves its envelope by more than its threshold (shadows excepted).
    colour : (h, w) uint8
        1 where any channel does (shadows excepted); ``luma`` without chroma.
    frame : (h, w, C) float32
        The frame's own values, DN (same channels).
    """

    diff: np.ndarray
    luma: np.ndarray
    colour: np.ndarray
    frame: np.ndarray


def _sample(plane: np.ndarray, x0: int, y0: int, x1: int, y1: int, du: float, dv: float,
            step: int) -> np.ndarray:
    """``plane`` ((H, W), or (H, W, C) with C = 3 or 4: OpenCV's warps of other channel counts
    are several times slower; full resolution for ``step`` 1, 4:2:0 chroma for 2) at the
    full-resolution pixels ``(x, y)`` of the box moved by ``-(du, dv)``, i.e. at
    ``(x - du, y - dv)``, as float32 (bilinear, in float: no rounding)."""
    w, h = x1 - x0, y1 - y0
    if step == 1 and du == 0.0 and dv == 0.0:
        return plane[y0:y1, x0:x1].astype(np.float32)
    # full-res (x, y) -> plane coordinates ((x - du) / step, (y - dv - off) / step), off = 0.5
    # for chroma rows (siting), 0 for luma; read a float copy of the region that covers them
    off = 0.5 if step == 2 else 0.0
    px0, py0 = (x0 - du) / step, (y0 - dv - off) / step
    px1, py1 = (x1 - 1 - du) / step, (y1 - 1 - dv - off) / step
    H, W = plane.shape[:2]
    ax0, ay0 = max(0, int(math.floor(px0)) - 1), max(0, int(math.floor(py0)) - 1)
    ax1, ay1 = min(W, int(math.ceil(px1)) + 2), min(H, int(math.ceil(py1)) + 2)
    region = plane[ay0:ay1, ax0:ax1].astype(np.float32)
    M = np.float32([[1.0 / step, 0, px0 - ax0], [0, 1.0 / step, py0 - ay0]])
    return cv2.warpAffine(region, M, (w, h), flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP,
                          borderMode=cv2.BORDER_REPLICATE)
