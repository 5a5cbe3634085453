"""Synthetic tracks with iid Gaussian noise: the seed thesis's parameter-recovery experiment.

The thesis (section 4.1) simulates the reference throw for 3 s at 300 Hz, adds 5 cm errors to
x, y and z, and keeps every third sample (100 Hz). The reference throw lands after about
2.16 s; samples after the landing are the disc lying at its landing point (plus noise), which
is what the likelihood compares with the model's landing point.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from dynamics import REFERENCE_THROW, Coefficients, simulate

from .data import TrackData


def true_positions(initial_state: Any, times: np.ndarray, *,
                   coefficients: Coefficients | str = "seed", ground: float = 0.0) -> np.ndarray:
    """Noise-free positions (T, 3) at ``times``; after landing, the landing point."""
    tr = simulate(initial_state, times, coefficients=coefficients, ground=ground)
    pos = np.empty((len(times), 3))
    n = len(tr)
    pos[:n] = tr.positions
    if n < len(times):
        pos[n:] = tr.landing_state[0:3]
    return pos


def synthetic_track(initial_state: Any = REFERENCE_THROW, *, coefficients: Coefficients | str = "seed",
                    duration: float = 3.0, rate: float = 300.0, thin: int = 3, sigma: float = 0.05,
                    seed: int = 0, ground: float = 0.0) -> TrackData:
    """A noisy track of a simulated throw (independent Gaussian noise on every sample).

    Parameters
    ----------
    initial_state : InitialState or array of 12
        State at t = 0 (default: the thesis's reference throw).
    coefficients : Coefficients or set name
        True coefficients (default ``seed``).
    duration, rate : float
        Observed span (s) and camera rate (Hz); samples at ``k / rate`` for ``k / rate < duration``.
    thin : int
        Keep every ``thin``-th sample (3: 300 Hz -> 100 Hz).
    sigma : float
        Noise standard deviation per axis, m.
    seed : int
        Noise seed.

    Returns
    -------
    TrackData
        ``t``, noisy ``positions``, constant ``sigma``; the same samples are attached as the
        raw measurements (they are independent).
    """
    n = int(np.ceil(duration * rate - 1e-9))
    t = np.arange(n) / rate
    pos = true_positions(initial_state, t, coefficients=coefficients, ground=ground)
    rng = np.random.default_rng(seed)
    obs = pos + rng.normal(0.0, sigma, pos.shape)
    t, obs = t[::thin], obs[::thin]
    sig = np.full(obs.shape, float(sigma))
    return TrackData(t=t, positions=obs, sigma=sig, raw_t=t, raw_positions=obs, raw_sigma=sig)
