"""Reference integration through ``scipy.integrate.solve_ivp`` (DOP853, tight tolerances).

Uses the same right-hand side (:func:`dynamics.model.rhs_into`) as the compiled integrator,
so the two differ only in the integration scheme. Slow; for validation and benchmarks.
"""

from __future__ import annotations

import numpy as np
from scipy.integrate import solve_ivp

from .model import rhs_into
from .state import THETA, THETA_LIMIT, Z


def integrate_reference(
    state0: np.ndarray,
    times: np.ndarray,
    coef: np.ndarray,
    disc: np.ndarray,
    *,
    ground: float = 0.0,
    rtol: float = 1e-12,
    atol: float = 1e-12,
) -> tuple[np.ndarray, bool, float, np.ndarray]:
    """Integrate one flight with scipy's DOP853.

    Returns ``(states, landed, landing_time, landing_state)`` where ``states`` holds only
    the requested times at or before landing.
    """
    buf = np.empty(12)

    def f(_t: float, y: np.ndarray) -> np.ndarray:
        rhs_into(y, coef, disc, buf)
        return buf.copy()

    def hit_ground(_t: float, y: np.ndarray) -> float:
        return y[Z] - ground

    hit_ground.terminal = True
    hit_ground.direction = -1

    def singular(_t: float, y: np.ndarray) -> float:
        return THETA_LIMIT - abs(y[THETA])

    singular.terminal = True

    t0, t1 = float(times[0]), float(times[-1])
    if t1 == t0:
        return state0[None, :].copy(), False, float("nan"), np.full(12, np.nan)
    sol = solve_ivp(f, (t0, t1), state0, method="DOP853", rtol=rtol, atol=atol,
                    dense_output=True, events=(hit_ground, singular))
    if not sol.success:
        raise RuntimeError(f"reference integration failed: {sol.message}")
    if sol.t_events[1].size:
        raise ValueError(
            f"theta reached the Euler-angle singularity (|theta| = {THETA_LIMIT:.4f} rad) "
            f"at t = {sol.t_events[1][0]:.4f} s"
        )
    landed = bool(sol.t_events[0].size)
    if landed:
        t_land = float(sol.t_events[0][0])
        s_land = sol.y_events[0][0].copy()
        keep = times <= t_land
    else:
        t_land, s_land = float("nan"), np.full(12, np.nan)
        keep = np.ones(times.shape, dtype=bool)
    states = sol.sol(times[keep]).T if keep.any() else np.empty((0, 12))
    return np.ascontiguousarray(states), landed, t_land, s_land
