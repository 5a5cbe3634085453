"""The field a camera looks at: grass ground plane, tree line, sky, walking people, sensor noise.

The background is a function of the world (textures are evaluated at the ground point each
pixel's ray hits, z = 0, or at the ray's direction for the sky), so all cameras of a rig see
the same field; it is deterministic from ``seed``. Colours are RGB, 0-255 DN.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np

from tracking.camera import Camera

from .figure import Primitive, Sprite, draw_sprite, figure_sprites, walking_joints

_TILE = 256  # value-noise tile, cells


def _noise_tiles(seed: int, n: int) -> list[np.ndarray]:
    rng = np.random.default_rng([seed, 7919])
    return [rng.random((_TILE, _TILE), dtype=np.float32) for _ in range(n)]


def _sample(tile: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Bilinear value noise at cell coordinates (a, b), wrapped (float32, 0..1)."""
    return cv2.remap(tile, np.mod(a, _TILE).astype(np.float32), np.mod(b, _TILE).astype(np.float32),
                     interpolation=cv2.INTER_LINEAR, borderMode=cv2.BORDER_WRAP)


@dataclass(frozen=True)
class BackgroundLook:
    """Colours and shapes of the static field (RGB, 0-255 DN; lengths in m; angles in degrees).

    The defaults are the clean scene of :func:`render_background`; :class:`~synthetic_video.FieldScene`
    builds other looks (stronger stripes, gaps in the tree line, a floodlit night).

    Attributes
    ----------
    grass_rgb : (3,) floats
        Mean grass colour.
    stripe_contrast : float
        Mowing-stripe brightness amplitude (fraction of the grass level).
    stripe_width : float
        Stripe width, m (stripes run along x).
    texture : float
        Scale of the multi-scale grass texture (1 = clean scene).
    tree_cover : float
        Fraction of the horizon covered by the tree line (1 = unbroken; the line rises
        1.2-3.4 deg above the horizon).
    tree_rgb, sky_low_rgb, sky_high_rgb, cloud_rgb, haze_rgb : (3,) floats
        Tree line, sky at the horizon and at 35 deg elevation, clouds, distant-grass haze.
    cloud : float
        Cloud opacity (0-1).
    haze : float
        Largest weight (0-1) of ``haze_rgb`` in distant grass (aerial perspective, from 30 m
        rising over 150 m).
    pools : tuple of (x, y, radius, level)
        Floodlit pools on the ground (m, m, m, brightness added at the centre); when given the
        grass is lit by ``ambient`` plus the pools (a floodlit night).
    ambient : float
        Grass brightness outside the pools (with ``pools`` only).
    """

    grass_rgb: tuple[float, float, float] = (72.0, 118.0, 48.0)
    stripe_contrast: float = 0.05
    stripe_width: float = 3.0
    texture: float = 1.0
    tree_cover: float = 1.0
    tree_rgb: tuple[float, float, float] = (38.0, 62.0, 34.0)
    sky_low_rgb: tuple[float, float, float] = (172.0, 190.0, 212.0)
    sky_high_rgb: tuple[float, float, float] = (80.0, 125.0, 196.0)
    cloud_rgb: tuple[float, float, float] = (190.0, 192.0, 198.0)
    cloud: float = 0.6
    haze_rgb: tuple[float, float, float] = (140.0, 160.0, 150.0)
    haze: float = 0.6
    pools: tuple[tuple[float, float, float, float], ...] = ()
    ambient: float = 1.0

    def light(self, x: Any, y: Any) -> np.ndarray:
        """Light on the ground at points ``(x, y)`` (m, arrays): 1 without pools, else
        ``ambient + sum(level exp(-d^2 / (2 radius^2)))`` over the pools (float32)."""
        x, y = np.asarray(x), np.asarray(y)
        if not self.pools:
            return np.ones(np.broadcast_shapes(x.shape, y.shape), dtype=np.float32)
        lit = np.full(np.broadcast_shapes(x.shape, y.shape), self.ambient, dtype=np.float32)
        for px, py, radius, add in self.pools:
            lit += (add * np.exp(-((x - px) ** 2 + (y - py) ** 2) / (2 * radius**2))).astype(np.float32)
        return lit


def render_background(camera: Camera, *, seed: int = 0) -> np.ndarray:
    """The static scene seen by ``camera``: (H, W, 3) uint8 RGB.

    Ground: grass with 3 m mowing stripes along x and multi-scale texture (octaves fade out
    where a wavelength covers fewer than ~2 px, so distant grass does not alias). Above the
    horizon: a dark tree line and a blue sky gradient with soft clouds, all dimmer than the disc.
    """
    return background_layers(camera, seed=seed)[0]


def background_layers(camera: Camera, *, seed: int = 0,
                      look: BackgroundLook | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The static scene of ``look`` (default: the clean scene) and where its trees are.

    Returns
    -------
    image : (H, W, 3) uint8
        RGB.
    trees : (H, W) bool
        Pixels of the tree line.
    tree_frac : (H, W) float32
        Elevation of each pixel as a fraction of the local tree top (0 at the horizon, 1 at
        the top; meaningful on ``trees``).
    """
    lk = BackgroundLook() if look is None else look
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
        tex += amp * lk.texture * fade * (_sample(tiles[i], gx / lam, gy / lam) - 0.5)
    stripes = lk.stripe_contrast * np.tanh(3.0 * np.sin(np.pi * gx / lk.stripe_width)).astype(np.float32)
    level = (1.0 + tex + stripes)[..., None]
    if lk.pools:  # floodlit: ambient light plus Gaussian pools of light on the grass
        level = level * lk.light(gx, gy)[..., None]
    grass = np.array(lk.grass_rgb, dtype=np.float32) * level
    haze = np.clip((s - 30.0) / 150.0, 0.0, lk.haze).astype(np.float32)[..., None]  # aerial perspective
    grass = grass * (1 - haze) + np.array(lk.haze_rgb, dtype=np.float32) * haze
    # ---- above the horizon: tree line then sky, by elevation angle and azimuth
    elev = np.degrees(np.arcsin(np.clip(dz, -1, 1)))
    az = np.degrees(np.arctan2(rays[..., 1], rays[..., 0]))
    tree_top = 1.2 + 1.6 * _sample(tiles[5], az / 2.0, np.zeros_like(az)) \
        + 0.6 * _sample(tiles[5], az / 0.4, np.full_like(az, 40.0))
    if lk.tree_cover < 1.0:  # gaps in the tree line: clumps where smooth noise is low, tapered
        around = np.linspace(-180.0, 180.0, 3601, dtype=np.float32)[None, :] / 6.0
        level_cut = np.quantile(_sample(tiles[2], around, np.full_like(around, 90.0)), lk.tree_cover)
        clump = _sample(tiles[2], az / 6.0, np.full_like(az, 90.0))
        tree_top = tree_top * np.sqrt(np.clip((level_cut - clump) / 0.06, 0.0, 1.0))
    trees = (~ground) & (elev < tree_top)
    leaf = 0.8 + 0.4 * _sample(tiles[4], az / 0.15, elev / 0.15)
    tree_rgb = np.array(lk.tree_rgb, dtype=np.float32) * leaf[..., None]
    t_sky = np.clip(elev / 35.0, 0.0, 1.0).astype(np.float32)[..., None]
    sky = (np.array(lk.sky_low_rgb, dtype=np.float32) * (1 - t_sky)
           + np.array(lk.sky_high_rgb, dtype=np.float32) * t_sky)
    cloud = np.clip(1.6 * (_sample(tiles[3], az / 9.0, elev / 4.0) - 0.55), 0, 1)
    cloud = cloud.astype(np.float32)[..., None]
    sky = sky * (1 - lk.cloud * cloud) + np.array(lk.cloud_rgb, dtype=np.float32) * lk.cloud * cloud
    img = np.where(ground[..., None], grass, np.where(trees[..., None], tree_rgb, sky))
    frac = np.clip(elev / np.maximum(tree_top, 1e-6), 0.0, 1.0).astype(np.float32)
    return np.clip(img + 0.5, 0, 255).astype(np.uint8), trees, frac


class Walkers:
    """People (1.75 m tall, 0.45 m wide) walking along +-x across the field.

    By default ``n`` slow distractors in the far field: 1.0-1.5 m/s on lines y in [-14, -6] m
    (behind the flight, seen from the standard rigs), deterministic from ``seed``. Drawn at
    each frame's time without motion blur (far away they move < 0.1 px per exposure).

    Parameters
    ----------
    n : int
        Number of people.
    seed : int
    x_range, y_range : (float, float)
        Start x and walking line y are uniform in these ranges, m.
    speed : (float, float)
        Walking speed range, m/s.
    limbs : bool
        Draw articulated people (:func:`~synthetic_video.figure.figure_sprites`: swinging legs
        and arms, one sprite per body part) instead of the far field's flat silhouettes.
    """

    def __init__(self, n: int, *, seed: int = 0, x_range: tuple[float, float] = (-2.0, 16.0),
                 y_range: tuple[float, float] = (-14.0, -6.0),
                 speed: tuple[float, float] = (1.0, 1.5), limbs: bool = False) -> None:
        self.limbs = limbs
        rng = np.random.default_rng([seed, 104729])
        self.start = np.column_stack([rng.uniform(*x_range, n), rng.uniform(*y_range, n)])
        self.velocity = np.column_stack([rng.choice([-1, 1], n) * rng.uniform(*speed, n), np.zeros(n)])
        shirts = np.array([[40, 50, 110], [120, 30, 35], [60, 60, 60], [30, 80, 70], [110, 80, 40]])
        self.shirt = shirts[rng.integers(0, len(shirts), n)]
        self.phase = rng.uniform(0, 2 * np.pi, n)

    @classmethod
    def along(cls, paths: Any, *, seed: int = 0, limbs: bool = False) -> Walkers:
        """People on given straight paths: rows ``(x0, y0, vx, vy)`` (m at t = 0 s, m/s)."""
        p = np.asarray(paths, dtype=np.float64).reshape(-1, 4)
        w = cls(len(p), seed=seed, limbs=limbs)
        w.start, w.velocity = p[:, 0:2].copy(), p[:, 2:4].copy()
        return w

    def __len__(self) -> int:
        return len(self.start)

    def sprites(self, camera: Camera, t: float, image_size: tuple[int, int]) -> list[Sprite]:
        """Everyone in view of ``camera`` at time ``t`` (s), as sprites in an image of ``image_size``."""
        out: list[Sprite] = []
        w_img, h_img = image_size
        for i in range(len(self)):
            p = self.start[i] + self.velocity[i] * t
            bob = 0.03 * math.sin(2 * math.pi * 1.8 * t + self.phase[i])
            if self.limbs:
                gait = 2 * math.pi * 0.9 * t + self.phase[i]
                joints = walking_joints(p, self.velocity[i], gait, bob=bob)
                shirt = tuple(int(c) for c in self.shirt[i])
                out += [s for s in figure_sprites(camera, joints, shirt=shirt, image_size=image_size)
                        if s.box is not None]
                continue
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
            stride = 0.12 * math.sin(2 * math.pi * 0.9 * t + self.phase[i]) * px
            legs = np.array([hip + [-0.12 * px, 0], hip + [0.12 * px, 0],
                             foot + [0.1 * px + stride, 0], foot + [-0.1 * px - stride, 0]])
            torso = np.array([neck + [-0.22 * px, 0], neck + [0.22 * px, 0], hip + [0.18 * px, 0],
                              hip + [-0.18 * px, 0]])
            prims: list[Primitive] = [
                ("poly", legs, (45, 45, 55)),
                ("poly", torso, tuple(int(c) for c in self.shirt[i])),
                ("circle", (head + [0, 0.1 * px], 0.11 * px), (150, 110, 90)),
            ]
            x0 = max(int(min(uv[:, 0].min(), foot[0]) - 0.5 * px) - 2, 0)
            x1 = min(int(uv[:, 0].max() + 0.5 * px) + 3, w_img)
            y0 = max(int(head[1] - 0.1 * px) - 3, 0)
            y1 = min(int(foot[1]) + 3, h_img)
            out.append(Sprite(prims, (x0, y0, x1, y1) if x1 > x0 and y1 > y0 else None, float(dist)))
        return out

    def draw(self, image: np.ndarray, camera: Camera, t: float) -> list[tuple[int, int, int, int]]:
        """Draw everyone at time ``t`` (s) into ``image`` in place; returns the touched boxes."""
        boxes: list[tuple[int, int, int, int]] = []
        for sp in self.sprites(camera, t, (image.shape[1], image.shape[0])):
            draw_sprite(image, sp.prims)
            if sp.box is not None:
                boxes.append(sp.box)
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
