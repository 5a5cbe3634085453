"""The field a camera looks at: grass ground plane, tree line, sky, walking people, sensor noise.

The background is a function of the world (textures are evaluated at the ground point each
pixel's ray hits, z = 0, or at the ray's direction for the sky), so all cameras of a rig see
the same field; it is deterministic from ``seed``. Colours are RGB, 0-255 DN.
"""

from __future__ import annotations

import math

import cv2
import numpy as np

from tracking.camera import Camera

_TILE = 256  # value-noise tile, cells


def _noise_tiles(seed: int, n: int) -> list[np.ndarray]:
    rng = np.random.default_rng([seed, 7919])
    return [rng.random((_TILE, _TILE), dtype=np.float32) for _ in range(n)]


def _sample(tile: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Bilinear value noise at cell coordinates (a, b), wrapped (float32, 0..1)."""
    return cv2.remap(tile, np.mod(a, _TILE).astype(np.float32), np.mod(b, _TILE).astype(np.float32),
                     interpolation=cv2.INTER_LINEAR, borderMode=cv2.BORDER_WRAP)


def render_background(camera: Camera, *, seed: int = 0) -> np.ndarray:
    """The static scene seen by ``camera``: (H, W, 3) uint8 RGB.

    Ground: grass with 3 m mowing stripes along x and multi-scale texture (octaves fade out
    where a wavelength covers fewer than ~2 px, so distant grass does not alias). Above the
    horizon: a dark tree line and a blue sky gradient with soft clouds, all dimmer than the disc.
    """
    w, h = camera.image_size
    uu, vv = np.meshgrid(np.arange(w, dtype=np.float64), np.arange(h, dtype=np.float64))
    rays = camera.rays(np.column_stack([uu.ravel(), vv.ravel()])).reshape(h, w, 3)
    c = camera.center
    tiles = _noise_tiles(seed, 6)
    dz = rays[..., 2]
    ground = dz < -1e-6
    # ---- ground plane z = 0: X = C + s d with s = -C_z / d_z
    s = np.where(ground, -c[2] / np.where(ground, dz, -1.0), 0.0)
    gx, gy = c[0] + s * rays[..., 0], c[1] + s * rays[..., 1]
    # ground metres per pixel: range / f across the ray, stretched by 1 / |d_z| along the ground
    footprint = s / camera.K[0, 0] / np.maximum(-dz, 0.05)
    tex = np.zeros((h, w), dtype=np.float32)
    for i, (lam, amp) in enumerate(((4.0, 0.10), (0.9, 0.10), (0.25, 0.10), (0.06, 0.12), (0.02, 0.12))):
        fade = np.clip((lam / np.maximum(footprint, 1e-6) - 2.0) / 3.0, 0.0, 1.0).astype(np.float32)
        tex += amp * fade * (_sample(tiles[i], gx / lam, gy / lam) - 0.5)
    stripes = 0.05 * np.tanh(3.0 * np.sin(np.pi * gx / 3.0)).astype(np.float32)
    level = (1.0 + tex + stripes)[..., None]
    grass = np.array([72.0, 118.0, 48.0], dtype=np.float32) * level
    haze = np.clip((s - 30.0) / 150.0, 0.0, 0.6).astype(np.float32)[..., None]  # aerial perspective
    grass = grass * (1 - haze) + np.array([140.0, 160.0, 150.0], dtype=np.float32) * haze
    # ---- above the horizon: tree line then sky, by elevation angle and azimuth
    elev = np.degrees(np.arcsin(np.clip(dz, -1, 1)))
    az = np.degrees(np.arctan2(rays[..., 1], rays[..., 0]))
    tree_top = 1.2 + 1.6 * _sample(tiles[5], az / 2.0, np.zeros_like(az)) \
        + 0.6 * _sample(tiles[5], az / 0.4, np.full_like(az, 40.0))
    trees = (~ground) & (elev < tree_top)
    leaf = 0.8 + 0.4 * _sample(tiles[4], az / 0.15, elev / 0.15)
    tree_rgb = np.array([38.0, 62.0, 34.0], dtype=np.float32) * leaf[..., None]
    t_sky = np.clip(elev / 35.0, 0.0, 1.0).astype(np.float32)[..., None]
    sky = (np.array([172.0, 190.0, 212.0], dtype=np.float32) * (1 - t_sky)
           + np.array([80.0, 125.0, 196.0], dtype=np.float32) * t_sky)
    cloud = np.clip(1.6 * (_sample(tiles[3], az / 9.0, elev / 4.0) - 0.55), 0, 1)
    cloud = cloud.astype(np.float32)[..., None]
    sky = sky * (1 - 0.6 * cloud) + np.array([190.0, 192.0, 198.0], dtype=np.float32) * 0.6 * cloud
    img = np.where(ground[..., None], grass, np.where(trees[..., None], tree_rgb, sky))
    return np.clip(img + 0.5, 0, 255).astype(np.uint8)


_SHIFT = 4  # fractional bits of cv2 drawing coordinates


def _fixed(points: np.ndarray) -> np.ndarray:
    """Pixel coordinates -> cv2 fixed-point polygon (``shift = _SHIFT``)."""
    return np.round(np.asarray(points) * (1 << _SHIFT)).astype(np.int32).reshape(-1, 1, 2)


class Walkers:
    """Slow distractors: ``n`` people (1.75 m tall, 0.45 m wide) walking across the far field.

    People walk along +-x at 1.0-1.5 m/s on lines y in [-14, -6] m (behind the flight, seen
    from the standard rigs), deterministic from ``seed``. Drawn at each frame's time without
    motion blur (they move < 0.1 px per exposure).
    """

    def __init__(self, n: int, *, seed: int = 0) -> None:
        rng = np.random.default_rng([seed, 104729])
        self.start = np.column_stack([rng.uniform(-2, 16, n), rng.uniform(-14, -6, n)])
        self.velocity = np.column_stack([rng.choice([-1, 1], n) * rng.uniform(1.0, 1.5, n), np.zeros(n)])
        shirts = np.array([[40, 50, 110], [120, 30, 35], [60, 60, 60], [30, 80, 70], [110, 80, 40]])
        self.shirt = shirts[rng.integers(0, len(shirts), n)]
        self.phase = rng.uniform(0, 2 * np.pi, n)

    def __len__(self) -> int:
        return len(self.start)

    def draw(self, image: np.ndarray, camera: Camera, t: float) -> list[tuple[int, int, int, int]]:
        """Draw everyone at time ``t`` (s) into ``image`` in place; returns the touched boxes."""
        boxes: list[tuple[int, int, int, int]] = []
        h_img, w_img = image.shape[:2]
        for i in range(len(self)):
            p = self.start[i] + self.velocity[i] * t
            bob = 0.03 * math.sin(2 * math.pi * 1.8 * t + self.phase[i])
            pts = np.array([[p[0], p[1], 0.0], [p[0], p[1], 0.9], [p[0], p[1], 1.45 + bob],
                            [p[0], p[1], 1.62 + bob]])
            uv = camera.project(pts)
            if not np.all(np.isfinite(uv)):
                continue
            dist = np.linalg.norm(camera.center - pts[1])
            px = camera.K[0, 0] / dist  # pixels per metre at the person
            if px * 1.8 < 2:
                continue
            foot, hip, neck, head = uv
            lo = min(uv[:, 0].min(), uv[:, 0].max()) - px * 0.4
            if lo > w_img or uv[:, 0].max() + px * 0.4 < 0 or head[1] - px * 0.2 > h_img or foot[1] < 0:
                continue
            shift = _SHIFT

            stride = 0.12 * math.sin(2 * math.pi * 0.9 * t + self.phase[i]) * px
            legs = np.array([hip + [-0.12 * px, 0], hip + [0.12 * px, 0],
                             foot + [0.1 * px + stride, 0], foot + [-0.1 * px - stride, 0]])
            torso = np.array([neck + [-0.22 * px, 0], neck + [0.22 * px, 0], hip + [0.18 * px, 0],
                              hip + [-0.18 * px, 0]])
            cv2.fillConvexPoly(image, _fixed(legs), (45, 45, 55), lineType=cv2.LINE_AA, shift=shift)
            cv2.fillConvexPoly(image, _fixed(torso), tuple(int(c) for c in self.shirt[i]),
                               lineType=cv2.LINE_AA, shift=shift)
            cv2.circle(image, tuple(int(c) for c in np.round((head + [0, 0.1 * px]) * (1 << shift))),
                       int(round(0.11 * px * (1 << shift))), (150, 110, 90), -1, cv2.LINE_AA, shift)
            x0 = max(int(min(uv[:, 0].min(), foot[0]) - 0.5 * px) - 2, 0)
            x1 = min(int(uv[:, 0].max() + 0.5 * px) + 3, w_img)
            y0 = max(int(head[1] - 0.1 * px) - 3, 0)
            y1 = min(int(foot[1]) + 3, h_img)
            if x1 > x0 and y1 > y0:
                boxes.append((x0, y0, x1, y1))
        return boxes


class SensorNoise:
    """Gaussian read noise of ``sigma`` DN per RGB channel, added with saturation.

    For speed, two i.i.d. Gaussian fields slightly larger than the image are drawn once and
    each frame uses a randomly chosen field and offset (deterministic from ``seed``): every
    frame's noise is an i.i.d. N(0, sigma^2) field (rounded to integers), and two frames share
    a pattern with probability ~1e-4.
    """

    PAD = (61, 89)

    def __init__(self, sigma: float, image_size: tuple[int, int], *, seed: int = 0) -> None:
        self.sigma = float(sigma)
        w, h = image_size
        self.size = (w, h)
        self.rng = np.random.default_rng([seed, 15485863])
        self.pos: list[np.ndarray] = []
        self.neg: list[np.ndarray] = []
        if self.sigma > 0:
            for _ in range(2):
                n = np.round(self.rng.normal(0.0, self.sigma, (h + self.PAD[0], w + self.PAD[1], 3)))
                self.pos.append(np.clip(n, 0, 255).astype(np.uint8))
                self.neg.append(np.clip(-n, 0, 255).astype(np.uint8))

    def apply(self, image: np.ndarray, out: np.ndarray) -> np.ndarray:
        """``out = clip(image + noise)`` (uint8); returns ``out`` (``image`` if sigma is 0)."""
        if self.sigma <= 0:
            return image
        w, h = self.size
        k = int(self.rng.integers(0, 2))
        dy, dx = (int(v) for v in self.rng.integers(0, self.PAD))
        cv2.add(image, self.pos[k][dy:dy + h, dx:dx + w], dst=out)
        cv2.subtract(out, self.neg[k][dy:dy + h, dx:dx + w], dst=out)
        return out
