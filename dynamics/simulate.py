"""Public entry points: :func:`simulate` (one flight) and :func:`simulate_batch` (many)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from .coefficients import COEFFICIENT_NAMES, Coefficients, resolve_coefficients
from .disc import Disc, resolve_disc
from .integrator import (
    DEFAULT_ATOL,
    DEFAULT_MAX_STEPS,
    DEFAULT_RTOL,
    STATUS_LANDED,
    STATUS_NAMES,
    STATUS_OK,
    STATUS_THETA,
    integrate_batch,
    integrate_one,
)
from .reference import integrate_reference
from .state import N_STATE, THETA_LIMIT, InitialState, as_state_vector, validate_initial_state
from .trajectory import Trajectory


def validate_times(times: Any) -> np.ndarray:
    """Times as a float64 1-D array, finite and strictly increasing (s)."""
    t = np.asarray(times, dtype=np.float64)
    if t.ndim == 0:
        t = t.reshape(1)
    if t.ndim != 1 or t.size == 0:
        raise ValueError(f"times must be a non-empty 1-D sequence of seconds, got shape {t.shape}")
    if not np.all(np.isfinite(t)):
        raise ValueError("times must be finite")
    if t.size > 1 and not np.all(np.diff(t) > 0):
        raise ValueError("times must be strictly increasing")
    return np.ascontiguousarray(t)


def simulate(
    initial_state: InitialState | Any,
    times: Any,
    *,
    coefficients: Coefficients | str | None = None,
    disc: Disc | None = None,
    ground: float = 0.0,
    method: str = "compiled",
    rtol: float = DEFAULT_RTOL,
    atol: float = DEFAULT_ATOL,
) -> Trajectory:
    """Simulate one throw of the Hummel model.

    Parameters
    ----------
    initial_state : InitialState or array-like of 12
        State at ``times[0]`` in ``x y z vx vy vz phi theta gamma dphi dtheta dgamma`` order
        (lab frame, z up, SI units, radians).
    times : array-like
        Strictly increasing sample times, s (e.g. camera timestamps).
    coefficients : Coefficients or str, optional
        A coefficient object or a literature-set name (default ``"seed"``).
    disc : Disc, optional
        Disc and environment (default :class:`Disc()`).
    ground : float
        Ground height, m; the flight stops at the first downward crossing of ``z = ground``.
    method : {"compiled", "reference"}
        ``compiled`` (default): the numba Dormand-Prince 5(4) integrator
        (:mod:`dynamics.integrator`); ``reference``: scipy DOP853 at rtol = atol = 1e-12.
    rtol, atol : float
        Tolerances of the compiled integrator's local error control (ignored by
        ``reference``). The defaults (1e-6, 1e-7) keep it within 1e-6 m of the reference
        over 3 s for spin-stabilised throws (|dgamma| >~ 30 rad/s); a violent low-spin
        tumble can drift a few 1e-6 m, use ``rtol=1e-7`` there.

    Returns
    -------
    Trajectory
        States at the requested times up to landing, with ``landed`` and ``landing_time``.

    Raises
    ------
    ValueError
        For bad input (naming the field), or when theta reaches the Euler-angle singularity
        ``|theta| >= THETA_LIMIT`` during the flight (or the compiled integrator fails).
    """
    state0 = as_state_vector(initial_state)
    t = validate_times(times)
    ground = float(ground)
    validate_initial_state(state0, ground=ground)
    coef = resolve_coefficients(coefficients).to_array()
    dvec = resolve_disc(disc).to_array()
    if method == "compiled":
        rtol, atol = _validate_tolerances(rtol, atol)
        status, states, t_land, s_land = integrate_one(state0, t, coef, dvec, ground, rtol, atol,
                                                       DEFAULT_MAX_STEPS)
        if status == STATUS_THETA:
            t_fail = t[states.shape[0] - 1] if states.shape[0] else t[0]
            raise ValueError(
                f"theta reached the Euler-angle singularity (|theta| = {THETA_LIMIT:.4f} rad) "
                f"after t = {t_fail:.4f} s"
            )
        if status not in (STATUS_OK, STATUS_LANDED):
            raise ValueError(f"integration failed: {STATUS_NAMES[status]} "
                             f"(after {states.shape[0]} of {t.size} samples)")
        landed = status == STATUS_LANDED
    elif method == "reference":
        states, landed, t_land, s_land = integrate_reference(state0, t, coef, dvec, ground=ground)
    else:
        raise ValueError(f"unknown method {method!r}; use 'compiled' or 'reference'")
    return Trajectory(t=t[: states.shape[0]], states=states, landed=landed,
                      landing_time=t_land, landing_state=s_land)


def _validate_tolerances(rtol: float, atol: float) -> tuple[float, float]:
    rtol, atol = float(rtol), float(atol)
    if not (math.isfinite(rtol) and 1e-14 <= rtol < 1.0):
        raise ValueError(f"rtol must be in [1e-14, 1), got {rtol}")
    if not (math.isfinite(atol) and atol > 0.0):
        raise ValueError(f"atol must be a positive finite number, got {atol}")
    return rtol, atol


@dataclass(frozen=True)
class BatchResult:
    """Many flights sampled at one shared set of times.

    Attributes
    ----------
    states : ndarray, shape (n, T, 12)
        States at each requested time; rows after a flight's landing are ``nan``.
    n_valid : ndarray of int, shape (n,)
        Number of leading valid samples per flight.
    landed : ndarray of bool, shape (n,)
    landing_time : ndarray, shape (n,)
        s; ``nan`` where not landed.
    landing_state : ndarray, shape (n, 12)
    ok : ndarray of bool, shape (n,)
        False where the integration failed (singularity, non-finite values, step limit).
    """

    states: np.ndarray
    n_valid: np.ndarray
    landed: np.ndarray
    landing_time: np.ndarray
    landing_state: np.ndarray
    ok: np.ndarray


def _broadcast_rows(values: Any, width: int, n: int | None, what: str) -> np.ndarray:
    arr = np.asarray(values, dtype=np.float64)
    if arr.ndim == 1:
        arr = arr[None, :]
    if arr.ndim != 2 or arr.shape[1] != width:
        raise ValueError(f"{what} must have shape (n, {width}) or ({width},), got {arr.shape}")
    if n is not None and arr.shape[0] == 1 and n > 1:
        arr = np.repeat(arr, n, axis=0)
    return np.ascontiguousarray(arr)


def simulate_batch(
    initial_states: Any,
    times: Any,
    *,
    coefficients: Any,
    disc: Disc | None = None,
    ground: float = 0.0,
    rtol: float = DEFAULT_RTOL,
    atol: float = DEFAULT_ATOL,
) -> BatchResult:
    """Simulate many flights at once (for MCMC ensembles and sweeps).

    Parameters
    ----------
    initial_states : array-like, shape (n, 12) or (12,)
        Initial states at ``times[0]`` (lab frame, SI). A single row is broadcast.
    times : array-like, shape (T,)
        Shared, strictly increasing sample times, s.
    coefficients : array-like, shape (n, 11) or (11,), or Coefficients / set name
        Coefficient vectors in :data:`dynamics.coefficients.COEFFICIENT_NAMES` order.
    disc : Disc, optional
    ground : float
        Ground height, m.
    rtol, atol : float
        Tolerances of the compiled integrator (as :func:`simulate`).

    Returns
    -------
    BatchResult
        Failed flights (theta singularity, non-finite state, step cap, a state starting
        under ground or at the singularity) are flagged ``ok = False`` (never raise), so
        samplers can return -inf. Flights run in parallel (numba ``prange``).
    """
    t = validate_times(times)
    if isinstance(coefficients, (Coefficients, str)) or coefficients is None:
        coefficients = resolve_coefficients(coefficients).to_array()
    s0 = _broadcast_rows(initial_states, N_STATE, None, "initial_states")
    c = _broadcast_rows(coefficients, len(COEFFICIENT_NAMES), s0.shape[0], "coefficients")
    if s0.shape[0] == 1 and c.shape[0] > 1:
        s0 = np.repeat(s0, c.shape[0], axis=0)
    if s0.shape[0] != c.shape[0]:
        raise ValueError(f"{s0.shape[0]} initial states but {c.shape[0]} coefficient vectors")
    dvec = resolve_disc(disc).to_array()
    rtol, atol = _validate_tolerances(rtol, atol)
    states, status, n_valid, t_land, s_land = integrate_batch(
        s0, t, c, dvec, float(ground), rtol, atol, DEFAULT_MAX_STEPS)
    ok = (status == STATUS_OK) | (status == STATUS_LANDED)
    landed = status == STATUS_LANDED
    return BatchResult(states, n_valid, landed, t_land, s_land, ok)
