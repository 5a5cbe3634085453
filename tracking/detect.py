"""Disc detection in one frame of a fixed camera (OpenCV only, no learned model).

Background: per-pixel median of a sparse sample of frames (a moving disc covers any pixel in
fewer than half of them). Foreground: ``|I - B| > threshold`` with the threshold set from the
robust noise level of the difference image. Blobs: external contours; each is measured at full
resolution inside its bounding box:

* ``cv2.fitEllipse`` on the contour gives a first ellipse (and rejects shapes that are not one),
* the sub-pixel centre and axes come from intensity-weighted moments of the coverage
  ``alpha = s (I - B) / c`` (``s`` the blob's polarity, ``c`` its full-coverage contrast), which
  handles anti-aliased edges exactly: a filled ellipse with semi-axes ``a, b`` has second central
  moments ``a^2/4, b^2/4`` along its axes, so ``a = 2 sqrt(lambda_max)``;
* the apparent size (``size``, single-camera depth) comes from the second moments of the filled
  outline (the thresholded blob): a band of the disc whose colour is close to the background's
  (a coloured rim in grey) counts fully there, where the coverage weights it by its contrast
  against the body's and shortens the axes (~11 % for the synthetic disc's rim seen open).

Pixel convention: OpenCV, pixel ``(u, v)`` is the centre of column ``u``, row ``v``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np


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
        Coverage-weighted second central moments, px^2 (kept for motion-blur correction).
    size : float
        Full major axis of the ellipse with the filled outline's second moments, px: the
        apparent diameter (see the module docstring).
    s_uu, s_uv, s_vv : float
        The filled outline's second central moments, px^2 (motion-blur correction of ``size``).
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


class BackgroundModel:
    """Per-pixel median of sample frames of a fixed camera.

    Parameters
    ----------
    samples : sequence of (h, w) uint8 arrays
        Grey frames spread over time (an odd number >= 3 is best).
    low_scale : int
        Down-sampling factor of the coarse image used for whole-frame searches.
    """

    def __init__(self, samples: list[np.ndarray], *, low_scale: int = 4) -> None:
        if not samples:
            raise ValueError("BackgroundModel needs at least one sample frame")
        # per-pixel median in uint8 (the lower middle value for an even count)
        self.image = median_image(samples)
        self.low_scale = int(low_scale)
        self.low = _downsample(self.image, self.low_scale)
        # robust noise level of a frame minus the background (MAD), grey levels
        d = np.abs(samples[len(samples) // 2][::2, ::2].astype(np.int16)
                   - self.image[::2, ::2].astype(np.int16))
        self.noise = max(1.0, 1.4826 * float(np.median(d)))

    @property
    def shape(self) -> tuple[int, int]:
        return self.image.shape[:2]


def median_image(samples: list[np.ndarray]) -> np.ndarray:
    """Per-pixel median of equally sized uint8 images (the lower middle value for an even count).

    An odd-even transposition sorting network of ``cv2.min``/``cv2.max`` compare-exchanges
    (``n`` rounds sort ``n`` values exactly), so it equals ``np.partition(stack, (n-1)//2,
    axis=0)[(n-1)//2]`` without stacking the frames, at memory speed. It works in place on
    copies of the samples plus one spare image (no fresh memory per exchange).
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
    return vals[(n - 1) // 2]


def _downsample(img: np.ndarray, s: int) -> np.ndarray:
    if s <= 1:
        return img
    h, w = img.shape[:2]
    return cv2.resize(img, (max(1, w // s), max(1, h // s)), interpolation=cv2.INTER_AREA)


def threshold_for(noise: float) -> float:
    """Foreground threshold on ``|I - B|``, grey levels: 6 robust sigmas, at least 12."""
    return max(12.0, 6.0 * noise)


def coarse_candidates(image: np.ndarray, bg: BackgroundModel, *, min_area_px: float = 4.0
                      ) -> list[tuple[int, int, int, int]]:
    """Bounding boxes (x0, y0, x1, y1, full-res px) of foreground blobs in a down-sampled search."""
    s = bg.low_scale
    low = _downsample(image, s)
    diff = cv2.absdiff(low, bg.low)
    # down-sampling averages noise by ~s, keep a floor for compression artefacts
    thr = max(8.0, threshold_for(bg.noise) / max(1.0, s / 2))
    mask = (diff > thr).astype(np.uint8)
    n, _, stats, _ = cv2.connectedComponentsWithStats(mask, connectivity=8)
    boxes = []
    for i in range(1, n):
        x, y, w, h, area = stats[i]
        if area * s * s < min_area_px:
            continue
        pad = s + 2
        boxes.append((x * s - pad, y * s - pad, (x + w) * s + pad, (y + h) * s + pad))
    return boxes


def measure_blobs(image: np.ndarray, bg: BackgroundModel, box: tuple[int, int, int, int], *,
                  min_major: float = 3.0, max_major: float = 1e9) -> list[Blob]:
    """Find and measure the ellipse-like blobs inside a full-resolution box.

    Parameters
    ----------
    image : (h, w) uint8
        Grey frame.
    bg : BackgroundModel
    box : (x0, y0, x1, y1)
        Region of interest, px (clipped to the image).
    min_major, max_major : float
        Accepted range of the blob's full major axis, px.

    Returns
    -------
    list of Blob
        Blobs with an ellipse-like shape (solidity > 0.75) in the size range.
    """
    h, w = image.shape[:2]
    x0, y0 = max(0, int(box[0])), max(0, int(box[1]))
    x1, y1 = min(w, int(math.ceil(box[2]))), min(h, int(math.ceil(box[3])))
    if x1 - x0 < 3 or y1 - y0 < 3:
        return []
    patch = image[y0:y1, x0:x1].astype(np.float32)
    diff = patch - bg.image[y0:y1, x0:x1].astype(np.float32)
    thr = threshold_for(bg.noise)
    mask = (np.abs(diff) > thr).astype(np.uint8)
    mask = cv2.morphologyEx(mask, cv2.MORPH_CLOSE, np.ones((3, 3), np.uint8))
    contours, _ = cv2.findContours(mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    out: list[Blob] = []
    for c in contours:
        if len(c) < 5:
            continue
        (cx, cy), (a1, a2), _ = cv2.fitEllipse(c)
        (_, _), (r1, r2), _ = cv2.minAreaRect(c)
        if min(a1, a2) < 0.5 or max(a1, a2) < 0.8 * max(r1, r2):  # degenerate fit (1-2 px line)
            a1, a2 = max(r1, r2) + 1.0, min(r1, r2) + 1.0
        fit_major = max(a1, a2)
        if not (min_major <= fit_major <= max_major):
            continue
        ell_area = math.pi * a1 * a2 / 4.0
        solidity = float(cv2.contourArea(c)) / ell_area if ell_area > 0 else 0.0
        # thin (edge-on) blobs: pixel contours of a 1-3 px line do not fill their ellipse
        if min(a1, a2) >= 4.0 and not 0.75 < solidity < 1.25:
            continue
        if min(a1, a2) < 4.0 and fit_major > 25 * max(min(a1, a2), 0.5):
            continue
        blob = _moments(diff, c, x0, y0)
        if blob is None:
            continue
        bx, by, bw, bh = cv2.boundingRect(c)
        touches = bool(bx + x0 <= 1 or by + y0 <= 1 or bx + x0 + bw >= w - 1 or by + y0 + bh >= h - 1)
        out.append(Blob(**blob, solidity=solidity, touches_border=touches))
    return out


def _moments(diff: np.ndarray, contour: np.ndarray, x0: int, y0: int) -> dict | None:
    """Coverage-weighted centroid and second moments of one blob (see the module docstring).

    Coverage ``alpha`` is 1 on the blob's core (the filled contour eroded by 2 px); in the rim
    zone (3 px outside to 2 px inside the contour) it is ``diff(p) / diff(q)`` with ``q`` the
    nearest core pixel: a pixel covering a fraction ``alpha`` of a disc whose local colour has
    contrast ``diff(q)`` against the background differs by ``alpha diff(q)``. This keeps the
    edge unbiased for discs of several colours (body and rim) and for motion-blur ramps.
    """
    ph, pw = diff.shape
    filled = np.zeros((ph, pw), np.uint8)
    cv2.drawContours(filled, [contour], -1, 1, thickness=-1)
    inside = diff[filled > 0]
    if inside.size == 0:
        return None
    # brighter or darker than the background: the sign of the median difference (at least
    # half the blob's pixels brighter)
    polarity = 1.0 if 2 * int(np.count_nonzero(inside >= 0)) >= inside.size else -1.0
    sd = polarity * diff
    core = cv2.erode(filled, np.ones((3, 3), np.uint8), iterations=2)
    if int(core.sum()) < 3:
        core = cv2.erode(filled, np.ones((3, 3), np.uint8), iterations=1)
    zone = cv2.dilate(filled, np.ones((3, 3), np.uint8), iterations=3).astype(bool)
    alpha = np.zeros((ph, pw), np.float32)
    if int(core.sum()) >= 3:
        src = (core == 0).astype(np.uint8)
        _, labels = cv2.distanceTransformWithLabels(src, cv2.DIST_L2, 5,
                                                    labelType=cv2.DIST_LABEL_PIXEL)
        core_vals = sd[core > 0]  # row-major order = label order
        ref = core_vals[np.clip(labels - 1, 0, len(core_vals) - 1)]
        ring = zone & (core == 0)
        ok = ring & (ref > 8.0)
        alpha[ok] = np.clip(sd[ok] / ref[ok], -0.5, 1.0)
        weak = ring & ~ok  # the disc's colour there is close to the background's: use the mask
        alpha[weak] = filled[weak]
        alpha[core > 0] = 1.0
    else:  # a blob too thin for a core (edge-on, far): contrast of the brightest pixel
        c = float(np.max(sd[filled > 0]))
        if c <= 0:
            return None
        alpha[zone] = np.clip(sd[zone] / c, -0.5, 1.0)
    m = cv2.moments(alpha, binaryImage=False)
    if m["m00"] <= 1.0:
        return None
    cu, cv = m["m10"] / m["m00"], m["m01"] / m["m00"]
    muu, muv, mvv = m["mu20"] / m["m00"], m["mu11"] / m["m00"], m["mu02"] / m["m00"]
    # the filled outline's moments: the thresholded region, whose boundary sits where the
    # coverage exceeds threshold / contrast
    mb = cv2.moments(filled, binaryImage=True)
    suu, suv, svv = (mb["mu20"] / mb["m00"], mb["mu11"] / mb["m00"], mb["mu02"] / mb["m00"]) \
        if mb["m00"] >= 3 else (muu, muv, mvv)
    if int(core.sum()) < 3:
        # Thin blob: no pixel is fully covered, so the coverage cannot be normalised by the
        # disc's local colour (body and rim differ) and the faint tapered tips are
        # under-weighted. Its extent is taken from the outline instead.
        muu, muv, mvv = suu, suv, svv
    major, minor, angle = axes_from_moments(muu, muv, mvv)
    return {"u": cu + x0, "v": cv + y0, "major": major, "minor": minor, "angle": angle,
            "m_uu": muu, "m_uv": muv, "m_vv": mvv, "area": float(m["m00"]),
            "size": axes_from_moments(suu, suv, svv)[0], "s_uu": suu, "s_uv": suv, "s_vv": svv}


def axes_from_moments(m_uu: float, m_uv: float, m_vv: float) -> tuple[float, float, float]:
    """Full axes (px) and major-axis angle (deg, +u towards +v, [0, 180)) of a filled ellipse
    with second central moments ``[[m_uu, m_uv], [m_uv, m_vv]]`` (``a = 2 sqrt(lambda)``)."""
    tr, det = m_uu + m_vv, m_uu * m_vv - m_uv * m_uv
    disc = math.sqrt(max(0.0, tr * tr / 4 - det))
    l1, l2 = tr / 2 + disc, max(0.0, tr / 2 - disc)
    angle = 0.5 * math.degrees(math.atan2(2 * m_uv, m_uu - m_vv)) % 180.0
    return 4.0 * math.sqrt(max(l1, 0.0)), 4.0 * math.sqrt(l2), angle
