"""A person drawn from 3D joints: capsule limbs, a torso and a head, as depth-ordered sprites.

Joints are world points (m); limb widths are metres, converted to pixels at each joint's
distance along the optical axis. The figure is split into sprites that can sit on either
side of the disc in depth: the body (legs, torso, head), each arm, and the right hand.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np

from tracking.camera import Camera

_SHIFT = 4  # fractional bits of cv2 drawing coordinates

#: One drawing primitive in pixel coordinates: ``("poly", (n, 2) convex polygon, rgb)``,
#: ``("fill", (n, 2) any polygon, rgb)`` or ``("circle", ((2,) centre, radius px), rgb)``.
Primitive = tuple[str, Any, tuple[int, int, int]]


def _fixed(points: np.ndarray) -> np.ndarray:
    """Pixel coordinates -> cv2 fixed-point polygon (``shift = _SHIFT``)."""
    return np.round(np.asarray(points) * (1 << _SHIFT)).astype(np.int32).reshape(-1, 1, 2)


@dataclass
class Sprite:
    """Something drawn over the background in one frame (a person, a thrower's limb).

    Attributes
    ----------
    prims : list of Primitive
        What to draw, in order (pixel coordinates of the image it is drawn into).
    box : (x0, y0, x1, y1) or None
        Pixels it may touch (exclusive end), clipped to the image; None if empty.
    depth : float
        Distance from the camera centre, m (larger is drawn first).
    ground : (float, float) or None
        Where it stands on the ground (x, y), m, for the light that falls on it.
    """

    prims: list[Primitive]
    box: tuple[int, int, int, int] | None
    depth: float
    ground: tuple[float, float] | None = None

    def lit(self, factor: float) -> Sprite:
        """The sprite with every colour scaled by ``factor`` (clipped to 0-255)."""
        prims = [(k, g, tuple(int(min(255.0, c * factor)) for c in rgb)) for k, g, rgb in self.prims]
        return Sprite(prims, self.box, self.depth, self.ground)


def draw_sprite(image: np.ndarray, prims: list[Primitive], *, offset: tuple[int, int] = (0, 0),
                value: Any = None) -> None:
    """Draw ``prims`` anti-aliased into ``image`` in place.

    ``offset`` (px, integers) is subtracted from every coordinate (draw into a crop whose
    top-left pixel is ``offset``); ``value`` replaces every colour (e.g. 255 for a coverage mask).
    """
    off = np.asarray(offset, dtype=np.float64)
    for kind, geom, rgb in prims:
        colour = rgb if value is None else value
        if kind == "poly":
            cv2.fillConvexPoly(image, _fixed(geom - off), colour, lineType=cv2.LINE_AA, shift=_SHIFT)
        elif kind == "fill":
            cv2.fillPoly(image, [_fixed(geom - off)], colour, lineType=cv2.LINE_AA, shift=_SHIFT)
        else:
            centre, radius = geom
            cv2.circle(image, tuple(int(c) for c in np.round((centre - off) * (1 << _SHIFT))),
                       int(round(radius * (1 << _SHIFT))), colour, -1, cv2.LINE_AA, _SHIFT)


#: Joint names a figure needs (world points, m).
JOINTS: tuple[str, ...] = ("hip_r", "hip_l", "knee_r", "knee_l", "foot_r", "foot_l", "sh_r", "sh_l",
                           "elbow_r", "elbow_l", "hand_r", "hand_l", "head")
SKIN, TROUSERS = (205, 150, 120), (42, 42, 52)


def capsule(a: np.ndarray, b: np.ndarray, width: float, rgb: tuple[int, int, int]) -> list[Primitive]:
    """A limb from pixel ``a`` to ``b`` of ``width`` px: a rectangle with round ends."""
    d = b - a
    n = np.linalg.norm(d)
    prims: list[Primitive] = []
    if n > 1e-6:
        side = np.array([-d[1], d[0]]) / n * (0.5 * width)
        prims.append(("poly", np.array([a + side, b + side, b - side, a - side]), rgb))
    prims += [("circle", (a, 0.5 * width), rgb), ("circle", (b, 0.5 * width), rgb)]
    return prims


def prims_box(prims: list[Primitive], image_size: tuple[int, int]) -> tuple[int, int, int, int] | None:
    """Integer pixel box (exclusive end) covering ``prims``, clipped to the image, or None."""
    lo, hi = np.full(2, np.inf), np.full(2, -np.inf)
    for kind, geom, _ in prims:
        if kind == "circle":
            c, r = geom
            lo, hi = np.minimum(lo, c - r), np.maximum(hi, c + r)
        else:
            lo, hi = np.minimum(lo, geom.min(axis=0)), np.maximum(hi, geom.max(axis=0))
    w_img, h_img = image_size
    x0, y0 = max(int(math.floor(lo[0])) - 2, 0), max(int(math.floor(lo[1])) - 2, 0)
    x1, y1 = min(int(math.ceil(hi[0])) + 3, w_img), min(int(math.ceil(hi[1])) + 3, h_img)
    return (x0, y0, x1, y1) if x1 > x0 and y1 > y0 else None


def figure_sprites(camera: Camera, joints: dict[str, Any], *, shirt: tuple[int, int, int],
                   image_size: tuple[int, int], hand_depth: float | None = None) -> list[Sprite]:
    """Sprites of a person with ``joints`` (world, m) seen by ``camera``.

    Returns the body (legs, torso, head), the left arm, the right arm and the right hand
    (``depth``: mean camera distance of their joints, m; ``hand_depth`` overrides the hand's).
    Empty if any joint is behind the camera.
    """
    pts = np.array([joints[j] for j in JOINTS], dtype=np.float64)
    uv = camera.project(pts)
    if not np.all(np.isfinite(uv)):
        return []
    ppm = camera.K[0, 0] / camera.to_camera(pts)[:, 2]  # px per metre at each joint
    dist = np.linalg.norm(pts - camera.center, axis=1)
    at = {j: i for i, j in enumerate(JOINTS)}

    def limb(a: str, b: str, width: float, rgb: tuple[int, int, int]) -> list[Primitive]:
        return capsule(uv[at[a]], uv[at[b]], width * 0.5 * (ppm[at[a]] + ppm[at[b]]), rgb)

    def depth(*names: str) -> float:
        return float(np.mean([dist[at[n]] for n in names]))

    body = (limb("hip_r", "knee_r", 0.16, TROUSERS) + limb("knee_r", "foot_r", 0.13, TROUSERS)
            + limb("hip_l", "knee_l", 0.16, TROUSERS) + limb("knee_l", "foot_l", 0.13, TROUSERS)
            + [("fill", uv[[at["sh_r"], at["sh_l"], at["hip_l"], at["hip_r"]]], shirt)]
            + limb("sh_r", "sh_l", 0.12, shirt) + limb("hip_r", "hip_l", 0.1, shirt)
            + [("circle", (uv[at["head"]], 0.11 * ppm[at["head"]]), SKIN)])
    arm_l = limb("sh_l", "elbow_l", 0.09, shirt) + limb("elbow_l", "hand_l", 0.075, SKIN)
    arm_r = limb("sh_r", "elbow_r", 0.09, shirt) + limb("elbow_r", "hand_r", 0.075, SKIN)
    hand = [("circle", (uv[at["hand_r"]], 0.055 * ppm[at["hand_r"]]), SKIN)]
    parts = [(body, depth("hip_r", "hip_l", "sh_r", "sh_l")),
             (arm_l, depth("sh_l", "elbow_l", "hand_l")),
             (arm_r, depth("sh_r", "elbow_r", "hand_r")),
             (hand, depth("hand_r") if hand_depth is None else hand_depth)]
    feet = 0.5 * (pts[at["foot_r"], :2] + pts[at["foot_l"], :2])
    return [Sprite(prims, prims_box(prims, image_size), d, (float(feet[0]), float(feet[1])))
            for prims, d in parts]


def walking_joints(position: np.ndarray, heading: np.ndarray, phase: float, *,
                   bob: float = 0.0) -> dict[str, np.ndarray]:
    """Joints of a person walking: feet on the ground at ``position`` (m), facing ``heading``.

    ``phase`` (rad) is the gait cycle: legs swing +-0.3 m, arms opposite, the lifted foot
    0.08 m up; ``bob`` (m) raises the upper body.
    """
    h = np.array([heading[0], heading[1], 0.0])
    h /= max(np.linalg.norm(h), 1e-9)
    side = np.cross([0.0, 0.0, 1.0], h)  # to the person's left
    p = np.array([position[0], position[1], 0.0])
    up = np.array([0.0, 0.0, 1.0])
    j: dict[str, np.ndarray] = {"head": p + up * (1.62 + bob)}
    for s, name in ((-1.0, "r"), (1.0, "l")):
        swing = math.sin(phase + (0.0 if name == "r" else math.pi))
        hip = p + s * 0.1 * side + up * (0.92 + bob)
        lift = max(0.0, 0.08 * math.cos(phase + (0.0 if name == "r" else math.pi)))
        foot = p + s * 0.1 * side + 0.3 * swing * h + up * lift
        j[f"hip_{name}"], j[f"foot_{name}"] = hip, foot
        j[f"knee_{name}"] = 0.5 * (hip + foot) + 0.06 * h
        sh = p + s * 0.19 * side + up * (1.42 + bob)
        j[f"sh_{name}"] = sh
        j[f"hand_{name}"] = p + s * 0.23 * side - 0.25 * swing * h + up * (0.82 + bob)
        j[f"elbow_{name}"] = 0.5 * (sh + j[f"hand_{name}"]) + s * 0.03 * side
    return j
