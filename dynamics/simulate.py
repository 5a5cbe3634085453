"""Public entry points: :func:`simulate` (one flight) and :func:`simulate_batch` (many)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from .coefficients import COEFFICIENT_NAMES, Coefficients, resolve_coefficients
from .disc import Disc, resolve_disc
from .reference import integrate_reference
from .state import N_STATE, InitialState, as_state_vector, validate_initial_state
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
    method: str = "reference",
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
        ``compiled``: the numba integrator; ``reference``: scipy DOP853 at rtol = atol = 1e-12.

    Returns
    -------
    Trajectory
        States at the requested times up to landing, with ``landed`` and ``landing_time``.
    """
    state0 = as_state_vector(initial_state)
    t = validate_times(times)
    ground = float(ground)
    validate_initial_state(state0, ground=ground)
    coef = resolve_coefficients(coefficients).to_array()
    dvec = resolve_disc(disc).to_array()
    if method == "reference":
        states, landed, t_land, s_land = integrate_reference(state0, t, coef, dvec, ground=ground)
    else:
        raise ValueError(f"unknown method {method!r}; use 'compiled' or 'reference'")
    return Trajectory(t=t[: states.shape[0]], states=states, landed=landed,
                      landing_time=t_land, landing_state=s_land)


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

    Returns
    -------
    BatchResult
        Failed flights are flagged in ``ok`` (never raise), so samplers can return -inf.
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
    n, T = s0.shape[0], t.shape[0]
    out = np.full((n, T, N_STATE), np.nan)
    n_valid = np.zeros(n, dtype=np.int64)
    landed = np.zeros(n, dtype=bool)
    t_land = np.full(n, np.nan)
    s_land = np.full((n, N_STATE), np.nan)
    ok = np.zeros(n, dtype=bool)
    for i in range(n):
        try:
            st, ld, tl, sl = integrate_reference(s0[i], t, c[i], dvec, ground=float(ground))
        except (ValueError, RuntimeError):
            continue
        k = st.shape[0]
        out[i, :k] = st
        n_valid[i], landed[i], t_land[i], s_land[i] = k, ld, tl, sl
        ok[i] = bool(np.all(np.isfinite(st)))
    return BatchResult(out, n_valid, landed, t_land, s_land, ok)
