"""The disc seen by a camera: rim geometry, pixel truth (centre + ellipse) and anti-aliased painting.

The disc is a flat circle of diameter ``d`` (``Disc().diameter``) centred at the state's
position, in the plane spanned by the rows ``R[0]``, ``R[1]`` of ``R = B(theta) C(phi)``
(lab coordinates); its normal is ``R[2]``. It is drawn as a bright body with a coloured rim
band (outer 18 % of the radius), shaded by the sun and darker seen from below.
"""

from __future__ import annotations

import math
from typing import Any

import cv2
import numpy as np

from tracking.camera import Camera

N_RIM = 96  # rim points of the projected polygon
RIM_FRACTION = 0.82  # body radius / disc radius; the band outside it is the coloured rim
SUPERSAMPLE = 4  # sub-pixels per pixel per axis when painting
BODY_RGB = np.array([250.0, 248.0, 240.0], dtype=np.float32)
RIM_RGB = np.array([235.0, 80.0, 35.0], dtype=np.float32)
SUN = np.array([0.35, 0.45, 0.82]) / np.linalg.norm([0.35, 0.45, 0.82])

_ANGLES = np.linspace(0.0, 2.0 * np.pi, N_RIM, endpoint=False)
# Second moment of a regular N-gon inscribed in the unit circle relative to the circle's (1/4):
# polygon moments are scaled by 1/_POLY_FACTOR to recover the exact ellipse.
_POLY_FACTOR = (math.sin(2 * math.pi / N_RIM) * (2 + math.cos(2 * math.pi / N_RIM)) / 3) \
    / (2 * math.pi / N_RIM) / (math.sin(2 * math.pi / N_RIM) / (2 * math.pi / N_RIM))


def disc_axes(states: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Disc-plane axes and normal in lab coordinates, each (n, 3): rows of ``R = B(theta) C(phi)``."""
    s = np.asarray(states, dtype=np.float64).reshape(-1, 12)
    cp, sp = np.cos(s[:, 6]), np.sin(s[:, 6])
    ct, st = np.cos(s[:, 7]), np.sin(s[:, 7])
    zero = np.zeros_like(cp)
    e1 = np.column_stack([ct, sp * st, -st * cp])
    e2 = np.column_stack([zero, cp, sp])
    n = np.column_stack([st, -sp * ct, cp * ct])
    return e1, e2, n


def rim_points(states: np.ndarray, diameter: float, *, fraction: float = 1.0) -> np.ndarray:
    """World points (n, N_RIM, 3), m, on the circle of radius ``fraction * diameter / 2``."""
    s = np.asarray(states, dtype=np.float64).reshape(-1, 12)
    e1, e2, _ = disc_axes(s)
    r = 0.5 * diameter * fraction
    c, w = np.cos(_ANGLES)[None, :, None], np.sin(_ANGLES)[None, :, None]
    return s[:, None, 0:3] + r * (c * e1[:, None, :] + w * e2[:, None, :])


def polygon_ellipse(poly: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Ellipse (full axes, px) with the area moments of rim polygons (n, m, 2).

    Returns ``major, minor, angle_deg`` and the area centroid (n, 2). ``angle`` follows
    :func:`cv2.fitEllipse` with ``size = (minor, major)``: it is the direction of the minor
    axis in degrees, in [0, 180), measured from +u towards +v (the major axis is at angle - 90).
    """
    x, y = poly[..., 0], poly[..., 1]
    x1, y1 = np.roll(x, -1, axis=-1), np.roll(y, -1, axis=-1)
    cr = x * y1 - x1 * y
    area = 0.5 * cr.sum(-1)
    safe = np.where(np.abs(area) < 1e-12, 1e-12, area)
    cx = ((x + x1) * cr).sum(-1) / (6 * safe)
    cy = ((y + y1) * cr).sum(-1) / (6 * safe)
    sxx = ((x * x + x * x1 + x1 * x1) * cr).sum(-1) / (12 * safe) - cx * cx
    syy = ((y * y + y * y1 + y1 * y1) * cr).sum(-1) / (12 * safe) - cy * cy
    sxy = ((x * y1 + 2 * x * y + 2 * x1 * y1 + x1 * y) * cr).sum(-1) / (24 * safe) - cx * cy
    sxx, syy, sxy = sxx / _POLY_FACTOR, syy / _POLY_FACTOR, sxy / _POLY_FACTOR
    tr, det = sxx + syy, sxx * syy - sxy * sxy
    disc = np.sqrt(np.maximum(0.25 * tr * tr - det, 0.0))
    l1, l2 = 0.5 * tr + disc, np.maximum(0.5 * tr - disc, 0.0)
    # a filled ellipse with semi-axes a, b has variances a^2/4, b^2/4 along its axes
    major, minor = 4.0 * np.sqrt(l1), 4.0 * np.sqrt(l2)
    major_dir = 0.5 * np.degrees(np.arctan2(2 * sxy, sxx - syy))
    angle = np.mod(major_dir + 90.0, 180.0)
    return major, minor, angle, np.column_stack([cx, cy])


def pixel_truth(camera: Camera, states: np.ndarray, diameter: float) -> dict[str, np.ndarray]:
    """Per-state pixel truth of the disc in ``camera``.

    Returns
    -------
    dict
        ``u, v``: projection of the disc centre (distorted pixels, OpenCV convention: pixel
        centres at integers); ``major, minor, angle``: the rim's ellipse as in
        :func:`polygon_ellipse` (full axis lengths, px; degrees); ``visible``: centre in
        front of the camera and inside the image.
    """
    s = np.asarray(states, dtype=np.float64).reshape(-1, 12)
    uv = camera.project(s[:, 0:3])
    rim = rim_points(s, diameter)
    ruv = camera.project(rim.reshape(-1, 3)).reshape(len(s), N_RIM, 2)
    front = np.all(np.isfinite(ruv), axis=(1, 2)) & np.all(np.isfinite(uv), axis=1)
    major, minor, angle, _ = polygon_ellipse(np.where(front[:, None, None], ruv, 0.0))
    visible = front & camera.in_view(np.where(np.isfinite(uv), uv, -1.0))
    nan = np.full(len(s), np.nan)
    return {"u": uv[:, 0], "v": uv[:, 1], "major": np.where(front, major, nan),
            "minor": np.where(front, minor, nan), "angle": np.where(front, angle, nan),
            "visible": visible}


def shade(camera: Camera, states: np.ndarray) -> np.ndarray:
    """Brightness factor (n,) of the disc body: sunlit top 0.92-1.0, underside 0.9."""
    s = np.asarray(states, dtype=np.float64).reshape(-1, 12)
    _, _, n = disc_axes(s)
    to_cam = camera.center[None, :] - s[:, 0:3]
    top = np.einsum("ij,ij->i", n, to_cam) > 0
    lit = 0.92 + 0.08 * np.abs(n @ SUN)
    return np.where(top, lit, 0.9)


class DiscPainter:
    """Paints the disc into image regions of one camera (anti-aliased by supersampling).

    Parameters
    ----------
    camera : Camera
    diameter : float
        Disc diameter, m.
    body_rgb, rim_rgb : (3,) floats
        Colours (RGB, 0-255 DN) of the body (before shading) and of the rim band.
    """

    def __init__(self, camera: Camera, diameter: float, *, body_rgb: Any = BODY_RGB,
                 rim_rgb: Any = RIM_RGB) -> None:
        self.camera = camera
        self.diameter = float(diameter)
        self.body_rgb = np.asarray(body_rgb, dtype=np.float32).reshape(3)
        self.rim_rgb = np.asarray(rim_rgb, dtype=np.float32).reshape(3)

    def outlines(self, states: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Projected outer rim, body outline (n, N_RIM, 2) px, and body shade (n,)."""
        s = np.asarray(states, dtype=np.float64).reshape(-1, 12)
        both = np.concatenate([rim_points(s, self.diameter),
                               rim_points(s, self.diameter, fraction=RIM_FRACTION)], axis=0)
        uv = self.camera.project(both.reshape(-1, 3)).reshape(2 * len(s), N_RIM, 2)
        return uv[: len(s)], uv[len(s):], shade(self.camera, s)

    def bbox(self, outer: np.ndarray, *, pad: int = 2) -> tuple[int, int, int, int] | None:
        """Integer pixel box ``(x0, y0, x1, y1)`` (exclusive end) covering all outlines, or None."""
        pts = outer.reshape(-1, 2)
        if not np.all(np.isfinite(pts)):
            return None
        w, h = self.camera.image_size
        x0 = max(int(math.floor(pts[:, 0].min())) - pad, 0)
        y0 = max(int(math.floor(pts[:, 1].min())) - pad, 0)
        x1 = min(int(math.ceil(pts[:, 0].max())) + pad + 1, w)
        y1 = min(int(math.ceil(pts[:, 1].max())) + pad + 1, h)
        if x1 <= x0 or y1 <= y0:
            return None
        return x0, y0, x1, y1

    def paint(self, background: np.ndarray,
              states: np.ndarray) -> tuple[tuple[int, int, int, int], np.ndarray] | None:
        """Average of the disc over sub-frame ``states`` composited on ``background`` (H, W, 3 uint8).

        Returns the box and its painted uint8 pixels, or None when the disc is not in the image.
        Each sample's coverage is computed on a ``SUPERSAMPLE``-times finer grid (polygon fill)
        and area-averaged, so the blob's intensity centroid keeps sub-pixel accuracy.
        """
        done = self.composite(background, states)
        return None if done is None else done[:2]

    def composite(self, background: np.ndarray, states: np.ndarray
                  ) -> tuple[tuple[int, int, int, int], np.ndarray, np.ndarray] | None:
        """As :meth:`paint`, also returning the disc's coverage of each box pixel (h, w) float32.

        The coverage (0-1) is the fraction of the exposure each pixel's area is covered by the
        disc (outer rim), averaged over the sub-frame samples; its sum is the disc's area, px^2.
        """
        outer, inner, body = self.outlines(states)
        box = self.bbox(outer)
        if box is None:
            return None
        x0, y0, x1, y1 = box
        S = SUPERSAMPLE
        bg = background[y0:y1, x0:x1].astype(np.float32)
        acc = np.zeros_like(bg)
        cover = np.zeros(bg.shape[:2] + (1,), dtype=np.float32)
        big = np.zeros(((y1 - y0) * S, (x1 - x0) * S), dtype=np.uint8)
        origin = np.array([x0, y0], dtype=np.float64)
        for k in range(len(outer)):
            alphas = []
            for poly in (outer[k], inner[k]):
                # pixel u -> sub-pixel S (u + 0.5) - 0.5 (pixel centres at integers on both grids)
                p = (S * (poly - origin + 0.5) - 0.5) * 256.0
                big.fill(0)
                cv2.fillPoly(big, [np.round(p).astype(np.int32).reshape(-1, 1, 2)], 255,
                             lineType=cv2.LINE_AA, shift=8)
                a = cv2.resize(big, (x1 - x0, y1 - y0), interpolation=cv2.INTER_AREA)
                alphas.append(a.astype(np.float32)[..., None] * (1.0 / 255.0))
            ao, ai = alphas
            ai = np.minimum(ai, ao)
            acc += bg * (1.0 - ao) + self.rim_rgb * (ao - ai) + (self.body_rgb * np.float32(body[k])) * ai
            cover += ao
        acc *= 1.0 / len(outer)
        cover *= 1.0 / len(outer)
        return box, np.clip(acc + 0.5, 0, 255).astype(np.uint8), cover[..., 0]
