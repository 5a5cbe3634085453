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
  measured centres are moved back by it. The camera's own shift
  (:attr:`Foreground.camera`) is refined from it away from what moves and kept only along
  the axes the scene fixes (:mod:`tracking.registration`); :func:`tracking.detect_video.detect_video`
  moves the accepted detections by it into the background's image frame.

Shadows (a ball's on the floor, a person's on the grass) are not foreground: pixels darker
than the background by a factor ``r`` in :data:`SHADOW_RATIO` whose chroma's offset from
neutral is the background's times ``r`` to half the chroma threshold (colour models only).

Chroma siting: sample ``(i, j)`` of a 4:2:0 plane sits at luma position ``u = 2 j,
v = 2 i + 0.5`` (H.264's default, "left").

Pixel convention: OpenCV, pixel ``(u, v)`` is the centre of column ``u``, row ``v``.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable
from dataclasses import dataclass

import cv2
import numpy as np

from . import background_fast
from .order_statistics import terciles
from .registration import REGISTRATION_ERROR_PX, SHIFT_DEADBAND_PX, Registration, gradients, translated

LOW_SCALE = 4  # coarse image = luma / 4 (chroma / 2) per axis
GAIN_DEADBAND = 0.01  # |gain - 1| below this: no gain correction
SWAY_PX = 2  # px a varying pixel's envelope is widened to its neighbours'
SHADOW_RATIO = (0.4, 0.92)  # luma / background luma of a shadow (with the background's chroma)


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


def _robust_noise(a: np.ndarray, b: np.ndarray) -> float:
    """Robust sigma (1.4826 MAD) of ``a - b`` on every second pixel, DN (at least 1)."""
    d = cv2.absdiff(a, b)[::2, ::2]
    return max(1.0, 1.4826 * _median_of_counts(np.bincount(d.ravel(), minlength=256)))


def _median_of_counts(counts: np.ndarray) -> float:
    """``np.median`` of the integers whose histogram (counts of 0, 1, ...) is ``counts``: the
    middle value, or the mean of the two middle ones for an even count."""
    n = int(counts.sum())
    cum = np.cumsum(counts)
    lo, hi = (int(np.searchsorted(cum, k, side="right")) for k in ((n - 1) // 2, n // 2))
    return (lo + hi) / 2


@dataclass(frozen=True)
class _Channels:
    """One plane's median and tercile envelope (uint8 arrays)."""

    median: np.ndarray
    lo: np.ndarray
    hi: np.ndarray

    @functools.cached_property
    def stacked(self) -> np.ndarray:
        """The median, ``lo`` and ``hi`` as the channels of one (h, w, 3) uint8 image: one
        resampling of a box moves all three (built on first use)."""
        return cv2.merge((self.median, self.lo, self.hi))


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


def _outside_band(img: np.ndarray, med: np.ndarray, lo: np.ndarray, hi: np.ndarray, t: float,
                  gain: float = 1.0) -> np.ndarray:
    """Bool mask of float arrays: ``img`` outside ``gain`` times the band of :func:`_band`."""
    lower = np.minimum(med - t, lo - 0.5 * t)
    upper = np.maximum(med + t, hi + 0.5 * t)
    return (img < gain * lower) | (img > gain * upper)


def _channels(med: np.ndarray, lo: np.ndarray, hi: np.ndarray, vary: float, t_low: float,
              factor: int) -> tuple[_Channels, _Band]:
    """A plane's median and envelope from the samples' order statistics (median ``med``,
    terciles ``lo``, ``hi``: :func:`terciles`), and the band of the plane down-sampled by
    ``factor`` for the coarse threshold ``t_low``.

    Where the samples vary by more than ``vary`` DN over 2x2 pixels or more (a swaying
    branch, an edge the camera's shake moves; noise varies a pixel here and there) the
    envelope is widened to its neighbours' within :data:`SWAY_PX` px: the samples catch part
    of a slow sway, not all of it.
    """
    varying = cv2.compare(cv2.subtract(hi, lo), int(round(vary)), cv2.CMP_GT)
    # a sway or a shaken edge varies over a band of pixels; noise, here and there: opened away
    varying = cv2.morphologyEx(varying, cv2.MORPH_OPEN, np.ones((2, 2), np.uint8))
    if cv2.countNonZero(varying):
        k = np.ones((2 * SWAY_PX + 1, 2 * SWAY_PX + 1), np.uint8)
        near = cv2.dilate(varying, k) > 0
        lo, hi = lo.copy(), hi.copy()
        np.copyto(lo, cv2.erode(lo, k), where=near)
        np.copyto(hi, cv2.dilate(hi, k), where=near)
    cm = coarse(med, factor)
    return _Channels(med, lo, hi), _Band(cm, *_band(cm, coarse(lo, factor), coarse(hi, factor), t_low))


class BackgroundModel:
    """Colour background of a fixed camera from sample frames spread over time.

    Parameters
    ----------
    samples : sequence of (h, w) uint8 arrays
        Luma of frames spread over time (an odd number >= 3 is best).
    chroma : sequence of (2, ceil(h/2), ceil(w/2)) uint8 arrays (or pairs of planes), optional
        The same frames' 4:2:0 chroma planes U, V (:attr:`tracking.video.Frame.planes`); without
        them the model is luma only.
    low_scale : int
        Down-sampling factor (a power of 2) of the coarse image for whole-frame searches.

    Attributes
    ----------
    image : (h, w) uint8
        Per-pixel median luma.
    noise, chroma_noise : float
        Robust noise of a frame against the median, DN (luma; chroma or nan).
    """

    def __init__(self, samples: list[np.ndarray], *, chroma: list[np.ndarray] | None = None,
                 low_scale: int = LOW_SCALE) -> None:
        if not samples:
            raise ValueError("BackgroundModel needs at least one sample frame")
        if low_scale < 1 or low_scale & (low_scale - 1):
            raise ValueError(f"low_scale must be a power of 2, got {low_scale}")
        self.low_scale = s = int(low_scale)
        mid = len(samples) // 2
        y = terciles(samples)
        self.image = y[0]
        self.noise = _robust_noise(samples[mid], self.image)
        self.thr_y = threshold_for(self.noise)
        # down-sampling averages noise: the coarse threshold is lower, with a floor
        self.low_thr_y = max(8.0, self.thr_y / max(1.0, s / 2))
        self.y, self._low_y = _channels(*y, max(2.0, self.thr_y / 4), self.low_thr_y, s)
        self.low = self._low_y.median
        self.c: tuple[_Channels, _Channels] | None = None
        self._low_c: tuple[_Band, _Band] | None = None
        self.chroma_noise = float("nan")
        self.thr_c = self.low_thr_c = math.inf
        if chroma is not None:
            if len(chroma) != len(samples):
                raise ValueError("BackgroundModel needs one chroma sample per luma sample")
            planes = [terciles([c[k] for c in chroma]) for k in range(2)]
            self.chroma_noise = max(_robust_noise(chroma[mid][k], v[0])
                                    for k, v in enumerate(planes))
            self.thr_c = threshold_for(self.chroma_noise, floor=8.0)
            self.low_thr_c = max(6.0, self.thr_c / max(1.0, s / 2))
            both = [_channels(*v, max(2.0, self.thr_c / 4), self.low_thr_c, s // 2) for v in planes]
            self.c = (both[0][0], both[1][0])
            self._low_c = (both[0][1], both[1][1])
        self._bounds_gain: float | None = None
        self._bounds_y: tuple[np.ndarray, np.ndarray] | None = None
        self._low_f = self.low.astype(np.float32)
        self._registration = Registration(self.low, s)
        # the gain's sparse grid: where the background is bright enough, and its values there
        grid = self._low_f[::6, ::6]
        self._gain_ok = grid >= 24.0
        self._gain_b = grid[self._gain_ok]

    @property
    def shape(self) -> tuple[int, int]:
        return self.image.shape[:2]

    # the median's gradient (DN / px): a registered frame is off by up to REGISTRATION_ERROR_PX,
    # which moves an edge's value by that much times its gradient (read only in the boxes a
    # registered frame measures, so computed there)
    def y_grad(self, rows: slice, cols: slice) -> np.ndarray:
        """Gradient magnitude of the median luma at ``[rows, cols]`` (float32, DN / px): the
        whole image's Sobel derivatives there, from the region and a 1 px margin (equal to
        the whole image's to an ulp: OpenCV's vector and scalar loops round differently)."""
        h, w = self.image.shape
        r0, c0 = max(0, rows.start - 1), max(0, cols.start - 1)
        around = self.image[r0:min(h, rows.stop + 1), c0:min(w, cols.stop + 1)]
        grad = cv2.magnitude(*gradients(around.astype(np.float32)))
        return grad[rows.start - r0:rows.stop - r0, cols.start - c0:cols.stop - c0]

    @functools.cached_property
    def _low_grad(self) -> np.ndarray:
        """The coarse luma's band widening for a registered frame, (h / s, w / s) float32, DN:
        its gradient magnitude times the registration error in coarse px."""
        return cv2.magnitude(*gradients(self._low_f)) * (REGISTRATION_ERROR_PX / self.low_scale)

    @property
    def has_colour(self) -> bool:
        return self.c is not None

    def compare(self, image: np.ndarray, chroma: np.ndarray | None = None, *,
                register: bool = True) -> Foreground:
        """The foreground of one frame against this background (see the module docstring).

        Parameters
        ----------
        image : (h, w) uint8
            The frame's luma.
        chroma : (2, h2, w2) uint8, or a pair of (h2, w2) uint8 planes, optional
            Its chroma planes U, V (ignored by a luma-only model).
        register : bool
            Estimate the frame's gain and shift (else both are the identity).
        """
        if image.shape != self.image.shape:
            raise ValueError(f"frame is {image.shape[1]}x{image.shape[0]} but the background is "
                             f"{self.image.shape[1]}x{self.image.shape[0]}")
        low = coarse(image, self.low_scale)
        gain, shift = 1.0, (0.0, 0.0)
        camera = shift
        if register:
            gain = self._gain(low)
            shift, camera = self._shift(low, gain)
        return Foreground(self, image, chroma if self.c is not None else None, low, gain, shift,
                          camera=camera)

    # ------------------------------------------------------------------ global corrections
    def _gain(self, low: np.ndarray) -> float:
        """Median ratio of the frame's coarse luma to the background's (sparse grid)."""
        if self._gain_b.size < 30:
            return 1.0
        f = low[::6, ::6][self._gain_ok].astype(np.float32)
        g = float(background_fast.median(f / self._gain_b))  # np.median's value, compiled
        return g if abs(g - 1.0) > GAIN_DEADBAND else 1.0

    def _shift(self, low: np.ndarray, gain: float, *, deadband: float = SHIFT_DEADBAND_PX,
               compiled: bool = True) -> tuple[tuple[float, float], tuple[float, float]]:
        """Translation (du, dv) of the frame against the background and the camera's shift,
        full-resolution px (:meth:`tracking.registration.Registration.shift`); what moves is
        what lies outside this model's coarse luma band widened by the gradient times the
        translation plus its error (:data:`REGISTRATION_ERROR_PX`)."""

        def moving(align: np.ndarray) -> np.ndarray:
            slack = self._low_grad * np.float32(1.0 + np.hypot(*align) / REGISTRATION_ERROR_PX)
            return background_fast.coarse_outside(low, *self.low_bounds(gain), slack)

        return self._registration.shift(low, gain, threshold=self.low_thr_y, moving=moving,
                                        deadband=deadband, compiled=compiled)

    def low_bounds(self, gain: float) -> tuple[np.ndarray, np.ndarray]:
        """Coarse luma background band scaled by the frame's gain (uint8, saturated)."""
        if self._bounds_gain != gain:
            lo, hi = self._low_y.lower, self._low_y.upper
            if gain != 1.0:
                lo, hi = cv2.convertScaleAbs(lo, alpha=gain), cv2.convertScaleAbs(hi, alpha=gain)
            self._bounds_y = (lo, hi)
            self._bounds_gain = gain
        return self._bounds_y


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
        The frame's translation against the background, full-resolution px ((0, 0): none):
        where the background is compared with the frame.
    camera : (float, float)
        The camera's: ``shift`` along the axes the scene fixes, 0 along the others
        (:meth:`BackgroundModel._shift`); measured positions are moved back by it into the
        background's image frame.
    """

    def __init__(self, bg: BackgroundModel, image: np.ndarray, chroma: np.ndarray | None,
                 low: np.ndarray, gain: float, shift: tuple[float, float], *,
                 camera: tuple[float, float] | None = None) -> None:
        self.bg, self.image, self.chroma, self.low = bg, image, chroma, low
        self.gain, self.shift = gain, shift
        self.camera = shift if camera is None else camera
        self._mask: np.ndarray | None = None
        self._cache: dict[tuple[int, int, int, int], list[tuple[np.ndarray, np.ndarray]]] = {}
        self._fixed: dict[tuple[tuple[int, int, int, int], bool], tuple] = {}
        self._zero = np.zeros((0, 0), np.float32)

    @property
    def shape(self) -> tuple[int, int]:
        return self.image.shape[:2]

    @property
    def registered(self) -> bool:
        return self.shift != (0.0, 0.0)

    def coarse_mask(self, *, compiled: bool = True) -> np.ndarray:
        """Foreground of the coarse image, (h / s, w / s) uint8 0/1: any channel outside its
        envelope by more than its coarse threshold (luma after gain; the background moved by
        the frame's shift when registered). Frame pixel coordinates. ``compiled`` tests the
        luma in one compiled pass (:func:`tracking.background_fast.coarse_outside`, the same
        mask as the numpy reference's); the mask is kept for the frame."""
        if self._mask is not None:
            return self._mask
        bg = self.bg
        s = bg.low_scale
        lo_t, hi_t = (self._moved(b, s) for b in bg.low_bounds(self.gain))
        # a registered frame's registration error moves edges: the band is widened there
        slack = self._moved(bg._low_grad, s) if self.registered else self._zeros((0, 0))
        if compiled:
            mask = background_fast.coarse_outside(self.low, lo_t, hi_t, slack)
        else:
            if self.registered:
                lo_t = np.clip(lo_t - slack, 0, 255).astype(np.uint8)
                hi_t = np.clip(hi_t + slack, 0, 255).astype(np.uint8)
            mask = _outside(self.low, lo_t, hi_t)
        if self.chroma is not None and bg._low_c is not None:
            for k, ch in enumerate(bg._low_c):
                clo, chi = ch.lower, ch.upper
                plane = coarse(self.chroma[k], s // 2)
                h, w = min(plane.shape[0], mask.shape[0]), min(plane.shape[1], mask.shape[1])
                clo, chi = (self._moved(b, s)[:h, :w] for b in (clo, chi))
                mask[:h, :w] |= _outside(plane[:h, :w], clo, chi)
        self._mask = mask
        return mask

    def _moved(self, img: np.ndarray, scale: int) -> np.ndarray:
        """A coarse background image (``scale`` full px per pixel) moved by the frame's shift."""
        return translated(img, np.asarray(self.shift) / scale)

    def patch(self, box: tuple[int, int, int, int], *, sensitivity: float = 1.0,
              compiled: bool = True) -> Patch:
        """Difference, foreground masks and frame values at full resolution inside ``box``
        (``x0, y0, x1, y1``, px, inside the image); see :class:`Patch`.

        ``sensitivity`` scales the thresholds (< 1 where the disc is expected: a small region
        where a few false pixels are harmless). ``compiled`` does a colour model's per-pixel
        work in :mod:`tracking.background_fast` (equal to the numpy reference, ``False``, to the bit).
        """
        bg = self.bg
        planes = self._planes(box)
        compiled = compiled and len(planes) > 1
        key = (box, compiled)
        if key not in self._fixed:
            self._fixed[key] = self._box_constants(box, planes, compiled=compiled)
        diff, values, slack, shadow, devs = self._fixed[key]
        t = sensitivity * bg.thr_y
        if compiled:
            tc = sensitivity * bg.thr_c
            (img, y), (u, us), (v, vs) = planes
            luma, colour = background_fast.box_masks(
                img, y, u, us, v, vs, self._zeros(img.shape) if slack is None else slack,
                np.float32(t), np.float32(self.gain), np.float32(tc), np.float32(0.5 * tc),
                shadow, devs)
            return Patch(diff, luma, colour, values)
        (img, y), *chroma = planes
        if slack is not None:  # its registration's error moves edges: widen the band there
            t = t + slack
        luma = _outside_band(img, y[..., 0], y[..., 1], y[..., 2], t, self.gain)
        if not chroma:
            m = luma.astype(np.uint8)
            return Patch(diff, m, m, values)
        colour = luma.copy()
        tc = sensitivity * bg.thr_c
        for (plane, c), dev in zip(chroma, devs, strict=True):
            colour |= _outside_band(plane, c[..., 0], c[..., 1], c[..., 2], tc)
            shadow = shadow & (dev < 0.5 * tc)
        luma &= ~shadow
        colour &= ~shadow
        return Patch(diff, luma.astype(np.uint8), colour.astype(np.uint8), values)

    def _zeros(self, shape: tuple[int, int]) -> np.ndarray:
        """A float32 zero image of ``shape`` (no registration slack), shared by the frame's
        boxes: read only (writable, so that the kernels see one array type)."""
        z = self._zero
        if z.shape[0] < shape[0] or z.shape[1] < shape[1]:
            z = self._zero = np.zeros((max(shape[0], z.shape[0]), max(shape[1], z.shape[1])),
                                      np.float32)
        return z[:shape[0], :shape[1]]

    def _box_constants(self, box: tuple[int, int, int, int], planes: list[tuple[np.ndarray, ...]],
                       *, compiled: bool
                       ) -> tuple[np.ndarray, np.ndarray, np.ndarray | None, np.ndarray | None,
                                  np.ndarray | list]:
        """What :meth:`patch` needs of a box whatever its thresholds: the difference and
        frame stacks, the registration's slack of the luma threshold (None unregistered), and
        for colour the shadow test's luma part and each chroma plane's distance from a shade
        of the background (DN)."""
        img, y = planes[0]
        g = self.gain
        slack = None
        if self.registered:
            slack = REGISTRATION_ERROR_PX * _sample(self.bg.image, *box, *self.shift, 1,
                                                    read=self.bg.y_grad)
        if compiled:
            (u, us), (v, vs) = planes[1:]
            diff, values, shadow, devs = background_fast.box_constants(
                img, y, u, us, v, vs, np.float32(g), np.float32(SHADOW_RATIO[0]),
                np.float32(SHADOW_RATIO[1]))
        else:
            med = y[..., 0]
            diff_y = img - g * med
            if len(planes) == 1:
                return diff_y[..., None], img[..., None], slack, None, []
            # a shadow: darker by a factor r in SHADOW_RATIO, the background's colour scaled by
            # r (in gamma-encoded YCbCr a shade scales luma and the chroma's offset from neutral)
            ratio = img / np.maximum(g * med, 1.0)
            shadow = (ratio > SHADOW_RATIO[0]) & (ratio < SHADOW_RATIO[1])
            devs = [np.abs(plane - 128.0 - ratio * (c[..., 0] - 128.0)) for plane, c in planes[1:]]
            diff = np.stack([diff_y] + [plane - c[..., 0] for plane, c in planes[1:]], axis=-1)
            values = np.stack([img] + [plane for plane, _ in planes[1:]], axis=-1)
        for a in (diff, values):  # shared by the box's patches
            a.setflags(write=False)
        return diff, values, slack, shadow, devs

    def _planes(self, box: tuple[int, int, int, int]) -> list[tuple[np.ndarray, np.ndarray]]:
        """Per channel: the frame and the background's median, ``lo`` and ``hi`` as the
        channels of one (h, w, 3) array at the box's pixels (float32; the background moved by
        the frame's shift, chroma up-sampled), cached for the frame (a box is looked at again
        with other thresholds)."""
        if box in self._cache:
            return self._cache[box]
        x0, y0, x1, y1 = box
        bg = self.bg
        du, dv = self.shift
        out = [(self.image[y0:y1, x0:x1].astype(np.float32),
                _sample(bg.y.stacked, x0, y0, x1, y1, du, dv, 1))]
        if self.chroma is not None and bg.c is not None:
            for k, ch in enumerate(bg.c):
                out.append((_sample(self.chroma[k], x0, y0, x1, y1, 0.0, 0.0, 2),
                            _sample(ch.stacked, x0, y0, x1, y1, du, dv, 2)))
        self._cache[box] = out
        return out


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
            step: int, *, read: Callable[[slice, slice], np.ndarray] | None = None) -> np.ndarray:
    """``plane`` ((h, w) or (h, w, channels); full resolution for ``step`` 1, 4:2:0 chroma for
    2) at the full-resolution pixels ``(x, y)`` of the box moved by ``-(du, dv)``, i.e. at
    ``(x - du, y - dv)``, as float32 (bilinear, in float: no rounding). ``read(rows, cols)``,
    if given, computes the pixels of an image of ``plane``'s size in place of reading them
    (:meth:`BackgroundModel.y_grad`)."""
    w, h = x1 - x0, y1 - y0
    if read is None:
        def read(rows: slice, cols: slice) -> np.ndarray:
            return plane[rows, cols].astype(np.float32)
    if step == 1 and du == 0.0 and dv == 0.0:
        return read(slice(y0, y1), slice(x0, x1))
    # full-res (x, y) -> plane coordinates ((x - du) / step, (y - dv - off) / step), off = 0.5
    # for chroma rows (siting), 0 for luma; read a float copy of the region that covers them
    off = 0.5 if step == 2 else 0.0
    px0, py0 = (x0 - du) / step, (y0 - dv - off) / step
    px1, py1 = (x1 - 1 - du) / step, (y1 - 1 - dv - off) / step
    H, W = plane.shape[:2]
    ax0, ay0 = max(0, int(math.floor(px0)) - 1), max(0, int(math.floor(py0)) - 1)
    ax1, ay1 = min(W, int(math.ceil(px1)) + 2), min(H, int(math.ceil(py1)) + 2)
    region = read(slice(ay0, ay1), slice(ax0, ax1))
    M = np.float32([[1.0 / step, 0, px0 - ax0], [0, 1.0 / step, py0 - ay0]])
    return cv2.warpAffine(region, M, (w, h), flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP,
                          borderMode=cv2.BORDER_REPLICATE)
