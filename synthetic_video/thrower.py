"""A thrower who holds the disc, swings it to the release state and follows through.

Geometry (lab frame, m, s). Let ``x0, v0`` be the disc's position and velocity at release
(t = 0), ``u = v0 / |v0|`` and ``l`` the horizontal unit vector to the left of ``u``. The
disc's centre moves on a circle of radius ``r = REACH`` about the pivot ``c = x0 + r n``
(``n = -l`` for a right-handed backhand, ``+l`` for a forehand)::

    p(theta) = c + r (-n cos(theta) + u sin(theta))        so p(0) = x0, dp/dtheta(0) = r u

The swing angle ``theta(t)`` rises from ``-SWING`` with zero rate to 0 at t = 0 with rate
``w0 = |v0| / r`` (the disc's velocity at release is ``v0``), along a smoothstep in rate over
the swing time ``T = 2 SWING / w0``::

    theta'(t) = w0 (3 s^2 - 2 s^3),   s = (t + T) / T in [0, 1]   (theta = -SWING for t <= -T)

After release the hand follows through on the same circle, its rate falling back to 0 over
``FOLLOW`` s with the mirror-image profile. The held disc keeps the release attitude
(``phi, theta, gamma``) and does not spin (rates 0) until it is let go.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from dynamics.state import ANGLES, POSITION, VELOCITY
from tracking.camera import Camera

from .scene import Primitive, Sprite

REACH = 0.7  # radius of the hand's arc, m
SWING = math.radians(120.0)  # angle swept from wind-up to release, rad
FOLLOW = 0.25  # follow-through time, s
SHOULDER_Z, HIP_Z = 1.42, 0.95  # heights, m
SKIN, SHIRT, TROUSERS = (205, 150, 120), (30, 62, 150), (42, 42, 52)


def _capsule(a: np.ndarray, b: np.ndarray, width: float, rgb: tuple[int, int, int]) -> list[Primitive]:
    """A limb from pixel ``a`` to ``b`` of ``width`` px: a rectangle with round ends."""
    d = b - a
    n = np.linalg.norm(d)
    prims: list[Primitive] = []
    if n > 1e-6:
        side = np.array([-d[1], d[0]]) / n * (0.5 * width)
        prims.append(("poly", np.array([a + side, b + side, b - side, a - side]), rgb))
    prims += [("circle", (a, 0.5 * width), rgb), ("circle", (b, 0.5 * width), rgb)]
    return prims


class Thrower:
    """A right-handed thrower releasing the disc in ``release`` (the state at t = 0).

    Parameters
    ----------
    release : array-like (12,)
        Disc state at release (lab frame, SI); its speed must be >= 1 m/s.
    style : {"backhand", "forehand"}
    diameter : float
        Disc diameter, m (the hand grips the rim).
    """

    def __init__(self, release: Any, *, style: str = "backhand", diameter: float = 0.27) -> None:
        s0 = np.asarray(release, dtype=np.float64).reshape(12)
        self.release = s0
        self.grip = REACH - 0.5 * float(diameter)
        v0 = s0[VELOCITY]
        speed = float(np.linalg.norm(v0))
        if speed < 1.0:
            raise ValueError(f"a thrower needs a release speed >= 1 m/s, got {speed:.3g} m/s")
        self.u = v0 / speed
        horiz = np.array([self.u[0], self.u[1], 0.0])
        if np.linalg.norm(horiz) < 1e-6:
            horiz = np.array([1.0, 0.0, 0.0])
        horiz /= np.linalg.norm(horiz)
        left = np.cross([0.0, 0.0, 1.0], horiz)
        self.n = -left if style == "backhand" else left
        self.c = s0[POSITION] + REACH * self.n
        self.w0 = speed / REACH
        self.swing_time = 2.0 * SWING / self.w0
        # the body stands behind the pivot; shoulders point at the target (backhand) or across
        self.base = np.array([self.c[0], self.c[1], 0.0]) + 0.12 * np.array([self.n[0], self.n[1], 0.0])
        self.axis0 = horiz if style == "backhand" else -np.array([self.n[0], self.n[1], 0.0])
        # the body turns with the arm: same sense about z as the hand's circle
        self.turn = float(np.sign(np.cross(-self.n, self.u)[2]) or 1.0)

    # ---- the swing ---------------------------------------------------------------------------
    def angle(self, times: Any) -> tuple[np.ndarray, np.ndarray]:
        """Swing angle ``theta`` (rad, 0 at release) and its rate (rad/s) at ``times`` (s)."""
        t = np.asarray(times, dtype=np.float64)
        T, F, w0 = self.swing_time, FOLLOW, self.w0
        s = np.clip((t + T) / T, 0.0, 1.0)
        q = np.clip(t / F, 0.0, 1.0)
        before = t <= 0
        theta = np.where(before, w0 * T * (s**3 - 0.5 * s**4 - 0.5), w0 * F * (q - q**3 + 0.5 * q**4))
        rate = np.where(before, w0 * (3 * s**2 - 2 * s**3), w0 * (1 - 3 * q**2 + 2 * q**3))
        return theta, rate

    def arc(self, theta: np.ndarray, radius: float = REACH) -> np.ndarray:
        """Points (n, 3) at swing angles ``theta`` on the circle of ``radius`` about the pivot."""
        th = np.asarray(theta, dtype=np.float64)[:, None]
        return self.c + radius * (-self.n * np.cos(th) + self.u * np.sin(th))

    def states(self, times: Any) -> np.ndarray:
        """The held disc's states (n, 12) at ``times`` (s, meaningful for t <= 0)."""
        t = np.asarray(times, dtype=np.float64).reshape(-1)
        theta, rate = self.angle(t)
        out = np.zeros((len(t), 12))
        out[:, POSITION] = self.arc(theta)
        th = theta[:, None]
        out[:, VELOCITY] = REACH * rate[:, None] * (self.n * np.sin(th) + self.u * np.cos(th))
        out[:, ANGLES] = self.release[ANGLES]
        return out

    # ---- the body ----------------------------------------------------------------------------
    def sprites(self, camera: Camera, t: float, disc_depth: float,
                image_size: tuple[int, int]) -> list[Sprite]:
        """The thrower at time ``t`` (s) seen by ``camera``: body, arms and hand as sprites.

        While the disc is held (t < 0) the hand is drawn over it (``depth`` just in front of
        ``disc_depth``, m), gripping its rim on the thrower's side.
        """
        theta, _ = self.angle(np.array([t]))
        th = float(theta[0])

        def turned(a: float) -> np.ndarray:  # shoulder/hip axis turned by a rad about z
            c, s = math.cos(self.turn * a), math.sin(self.turn * a)
            x, y = self.axis0[0], self.axis0[1]
            return np.array([c * x - s * y, s * x + c * y, 0.0])

        sh_axis, hip_axis = turned(0.5 * th), turned(0.25 * th)
        neck = self.base + [0, 0, SHOULDER_Z]
        hip = self.base + [0, 0, HIP_Z]
        sh_r, sh_l = neck + 0.19 * sh_axis, neck - 0.19 * sh_axis
        hip_r, hip_l = hip + 0.13 * hip_axis, hip - 0.13 * hip_axis
        foot_r, foot_l = self.base + 0.28 * hip_axis, self.base - 0.28 * hip_axis
        hand = self.arc(np.array([th]), self.grip)[0]  # the grip: the disc's rim
        elbow = 0.5 * (sh_r + hand) + [0, 0, -0.08]
        off_hand = hip_l + 0.12 * np.array([-self.n[0], -self.n[1], 0.0]) + [0, 0, 0.05]
        head = neck + [0, 0, 0.22]
        pts = np.array([sh_r, sh_l, hip_r, hip_l, foot_r, foot_l, hand, elbow, off_hand, head, hip, neck])
        uv = camera.project(pts)
        if not np.all(np.isfinite(uv)):
            return []
        z = camera.to_camera(pts)[:, 2]
        ppm = camera.K[0, 0] / z  # px per metre at each point
        dist = np.linalg.norm(pts - camera.center, axis=1)
        P = dict(zip(("sh_r", "sh_l", "hip_r", "hip_l", "foot_r", "foot_l", "hand", "elbow",
                      "off_hand", "head", "hip", "neck"), range(len(pts)), strict=True))

        def cap(a: str, b: str, w: float, rgb: tuple[int, int, int]) -> list[Primitive]:
            return _capsule(uv[P[a]], uv[P[b]], w * 0.5 * (ppm[P[a]] + ppm[P[b]]), rgb)

        body = (cap("hip_r", "foot_r", 0.15, TROUSERS) + cap("hip_l", "foot_l", 0.15, TROUSERS)
                + [("fill", uv[[P["sh_r"], P["sh_l"], P["hip_l"], P["hip_r"]]], SHIRT)]
                + cap("sh_r", "sh_l", 0.12, SHIRT) + cap("hip_r", "hip_l", 0.1, SHIRT)
                + [("circle", (uv[P["head"]], 0.11 * ppm[P["head"]]), SKIN)])
        parts = [
            (body, 0.5 * (dist[P["hip"]] + dist[P["neck"]])),
            (cap("sh_l", "off_hand", 0.085, SHIRT), 0.5 * (dist[P["sh_l"]] + dist[P["off_hand"]])),
            (cap("sh_r", "elbow", 0.09, SHIRT), 0.5 * (dist[P["sh_r"]] + dist[P["elbow"]])),
            (cap("elbow", "hand", 0.075, SKIN), 0.5 * (dist[P["elbow"]] + dist[P["hand"]])),
            ([("circle", (uv[P["hand"]], 0.055 * ppm[P["hand"]]), SKIN)],
             min(dist[P["hand"]], disc_depth - 0.01) if t < 0 else dist[P["hand"]]),
        ]
        w_img, h_img = image_size
        out = []
        for prims, depth in parts:
            out.append(Sprite(prims, _box(prims, w_img, h_img), float(depth)))
        return out


def _box(prims: list[Primitive], w_img: int, h_img: int) -> tuple[int, int, int, int] | None:
    """Integer pixel box (exclusive end) covering ``prims``, clipped to the image, or None."""
    lo, hi = np.full(2, np.inf), np.full(2, -np.inf)
    for kind, geom, _ in prims:
        if kind == "circle":
            c, r = geom
            lo, hi = np.minimum(lo, c - r), np.maximum(hi, c + r)
        else:
            lo, hi = np.minimum(lo, geom.min(axis=0)), np.maximum(hi, geom.max(axis=0))
    x0, y0 = max(int(math.floor(lo[0])) - 2, 0), max(int(math.floor(lo[1])) - 2, 0)
    x1, y1 = min(int(math.ceil(hi[0])) + 3, w_img), min(int(math.ceil(hi[1])) + 3, h_img)
    return (x0, y0, x1, y1) if x1 > x0 and y1 > y0 else None


class HeldFlight:
    """States of a flight whose disc is in the thrower's hand before release (t < 0).

    Parameters
    ----------
    flight : FlightSampler
        The free flight (t >= 0).
    thrower : Thrower
    """

    def __init__(self, flight: Any, thrower: Thrower) -> None:
        self.flight = flight
        self.thrower = thrower

    @property
    def landing_time(self) -> float:
        return self.flight.landing_time

    def states(self, times: Any) -> np.ndarray:
        """States (n, 12) at ``times`` (s): the hand's before release, the flight's after."""
        t = np.asarray(times, dtype=np.float64).reshape(-1)
        out = self.flight.states(t)
        held = t < 0
        if held.any():
            out[held] = self.thrower.states(t[held])
        return out

    def positions(self, times: Any) -> np.ndarray:
        """Positions (n, 3), m."""
        return self.states(times)[:, POSITION]
