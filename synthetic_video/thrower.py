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

from .figure import Sprite, figure_sprites

REACH = 0.7  # radius of the hand's arc, m
SWING = math.radians(120.0)  # angle swept from wind-up to release, rad
FOLLOW = 0.25  # follow-through time, s
SHOULDER_Z, HIP_Z = 1.42, 0.95  # heights, m
SHIRT = (30, 62, 150)  # the thrower's shirt, RGB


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
            raise ValueError(f"a thrower needs a release speed >= 1 m/s, got {speed:.3g} m/s "
                             "(or use a field scene without a thrower: thrower=False, --no-thrower)")
        self.u = v0 / speed
        horiz = np.array([self.u[0], self.u[1], 0.0])
        if np.linalg.norm(horiz) < 1e-6:
            horiz = np.array([1.0, 0.0, 0.0])
        horiz /= np.linalg.norm(horiz)
        left = np.cross([0.0, 0.0, 1.0], horiz)
        self.style = style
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
        up = np.array([0.0, 0.0, 1.0])
        front = np.cross(up, hip_axis) * (1.0 if self.style == "backhand" else -1.0)
        neck, hip = self.base + up * SHOULDER_Z, self.base + up * HIP_Z
        j = {"sh_r": neck + 0.19 * sh_axis, "sh_l": neck - 0.19 * sh_axis,
             "hip_r": hip + 0.13 * hip_axis, "hip_l": hip - 0.13 * hip_axis,
             "foot_r": self.base + 0.3 * hip_axis, "foot_l": self.base - 0.3 * hip_axis,
             "hand_r": self.arc(np.array([th]), self.grip)[0],  # the grip: the disc's rim
             "head": neck + up * 0.22}
        j["knee_r"] = 0.5 * (j["hip_r"] + j["foot_r"]) + 0.08 * front
        j["knee_l"] = 0.5 * (j["hip_l"] + j["foot_l"]) + 0.08 * front
        j["elbow_r"] = 0.5 * (j["sh_r"] + j["hand_r"]) - 0.08 * up
        j["hand_l"] = j["hip_l"] + 0.15 * front + 0.05 * up
        j["elbow_l"] = 0.5 * (j["sh_l"] + j["hand_l"]) - 0.04 * hip_axis
        hand = float(np.linalg.norm(j["hand_r"] - camera.center))
        return figure_sprites(camera, j, shirt=SHIRT, image_size=image_size,
                              hand_depth=min(hand, disc_depth - 0.01) if t < 0 else None)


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
