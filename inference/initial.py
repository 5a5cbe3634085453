"""Weakly informative priors on the initial state for footage mode (initial state unknown).

Position and velocity at ``t0`` come from a weighted quadratic fit ``p(t) = a + b (t - t0)
+ c (t - t0)^2`` per axis to the track's first samples (the first ``window`` seconds, at least
``min_samples``). The priors are Gaussian, centred on ``a`` (position) and ``b`` (velocity)
with widths ``max(inflate * standard error, floor)``, so they constrain only what the early
track already shows. The orientation and rates are not visible in a point track and get wide
priors (:data:`ANGLE_PRIORS`):

=========  ==========================================  ==========================
parameter  prior                                       why
=========  ==========================================  ==========================
phi0       N(0, 0.5 rad), |phi0| < 1.2 rad             roll of the disc plane
theta0     N(0, 0.5 rad), |theta0| < 1.2 rad           pitch; singular at 89 deg
gamma0     N(0, pi rad)                                spin angle (axisymmetric disc)
dphi0      N(0, 5 rad/s)                               small wobble rates
dtheta0    N(0, 5 rad/s)
dgamma0    N(0, 80 rad/s)                              spin of a real throw, either hand
=========  ==========================================  ==========================
"""

from __future__ import annotations

import math

import numpy as np

from .priors import Prior

#: Wide priors on the orientation part of the initial state (rad, rad/s).
ANGLE_PRIORS: dict[str, Prior] = {
    "phi0": Prior.gaussian(0.0, 0.5, low=-1.2, high=1.2),
    "theta0": Prior.gaussian(0.0, 0.5, low=-1.2, high=1.2),
    "gamma0": Prior.gaussian(0.0, math.pi),
    "dphi0": Prior.gaussian(0.0, 5.0),
    "dtheta0": Prior.gaussian(0.0, 5.0),
    "dgamma0": Prior.gaussian(0.0, 80.0),
}
#: Candidate orientations/spins tried when searching the least-squares start in footage mode.
START_THETA: tuple[float, ...] = (0.0, -0.25)
START_SPIN: tuple[float, ...] = (50.0, -50.0)


def quadratic_fit(t: np.ndarray, positions: np.ndarray, sigma: np.ndarray, *, t0: float,
                  window: float = 0.25, min_samples: int = 10
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Weighted quadratic fit to the first samples: ``(p0, v0, p0_err, v0_err)`` at ``t0``.

    Parameters
    ----------
    t, positions, sigma : ndarray
        The observed series (s, m, m).
    t0 : float
        Time at which position and velocity are evaluated, s.
    window : float
        Seconds of track used from the first sample.
    min_samples : int
        Use at least this many samples even if the window is shorter.
    """
    k = max(min_samples, int(np.searchsorted(t, t[0] + window, side="right")))
    k = min(k, t.shape[0])
    if k < 3:
        raise ValueError("footage mode needs at least 3 track samples to estimate the initial state")
    dt = t[:k] - t0
    A = np.column_stack([np.ones(k), dt, dt * dt])
    p0, v0, e0, ev = (np.empty(3) for _ in range(4))
    for ax in range(3):
        w = 1.0 / sigma[:k, ax]
        coef, *_ = np.linalg.lstsq(A * w[:, None], positions[:k, ax] * w, rcond=None)
        cov = np.linalg.inv((A * w[:, None]).T @ (A * w[:, None]))
        p0[ax], v0[ax] = coef[0], coef[1]
        e0[ax], ev[ax] = math.sqrt(cov[0, 0]), math.sqrt(cov[1, 1])
    return p0, v0, e0, ev


def footage_priors(t: np.ndarray, positions: np.ndarray, sigma: np.ndarray, *, t0: float,
                   inflate: float = 5.0, position_floor: float = 0.1, velocity_floor: float = 1.0
                   ) -> tuple[dict[str, Prior], np.ndarray]:
    """Initial-state priors and a central starting state for footage mode.

    Returns
    -------
    priors : dict
        ``{"x0": Prior, ..., "dgamma0": Prior}``.
    centre : ndarray, shape (12,)
        Prior centres (the start of the least-squares search, before trying spins/pitches).
    """
    p0, v0, e0, ev = quadratic_fit(t, positions, sigma, t0=t0)
    priors: dict[str, Prior] = {}
    for i, ax in enumerate("xyz"):
        priors[f"{ax}0"] = Prior.gaussian(p0[i], max(inflate * e0[i], position_floor))
        priors[f"v{ax}0"] = Prior.gaussian(v0[i], max(inflate * ev[i], velocity_floor))
    priors.update(ANGLE_PRIORS)
    # Keep the initial height above ground (the model cannot start under it).
    z = priors["z0"]
    priors["z0"] = Prior.gaussian(z.mean, z.sigma, low=0.0)
    order = ("x0", "y0", "z0", "vx0", "vy0", "vz0", "phi0", "theta0", "gamma0",
             "dphi0", "dtheta0", "dgamma0")
    centre = np.array([priors[n].mean for n in order])
    return priors, centre
