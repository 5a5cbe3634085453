"""When each camera samples the flight, and the flight's state at those times.

Frame ``k`` of a camera is centred at ``t_k = time_offset + k / fps`` (s of flight); its
shutter is open over ``[t_k - exposure/2, t_k + exposure/2]``. Motion blur averages the disc
over ``n`` sub-frame samples at the midpoints of ``n`` equal slices of that window. With a
rolling shutter of readout time ``T_r`` (s, first to last row), row ``r`` is exposed around
``t_k + T_r (r / (H - 1) - 1/2)``; the disc is rendered at the time of the row through its centre.

All states come from one continuous trajectory: :func:`dynamics.simulate` is called once with
every needed time (frame centres and sub-frame samples of all cameras). Before release
(t < 0) the disc is held at the initial state; after landing it rests flat on the ground at
the landing point (z = ground, phi = theta = 0, all rates 0, gamma frozen).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from scipy.interpolate import CubicSpline

from dynamics import Trajectory, simulate
from dynamics.state import PHI, POSITION, RATES, THETA, VELOCITY, Z


def n_frames(fps: float, duration: float) -> int:
    """Frames in a clip of ``duration`` s at ``fps`` (at least 1): ``round(duration * fps)``."""
    return max(1, int(round(float(duration) * float(fps))))


def subframe_offsets(exposure: float, n: int) -> np.ndarray:
    """Offsets (n,) from the frame centre, s, of ``n`` blur samples over the exposure."""
    if n <= 1 or exposure <= 0:
        return np.zeros(1)
    return exposure * ((np.arange(n) + 0.5) / n - 0.5)


def rest_state(landing_state: np.ndarray, ground: float) -> np.ndarray:
    """The disc lying flat at its landing point: position kept (z = ground), all else at rest."""
    s = np.array(landing_state, dtype=np.float64)
    s[Z] = ground
    s[VELOCITY] = 0.0
    s[PHI] = s[THETA] = 0.0
    s[RATES] = 0.0
    return s


class FlightSampler:
    """States of one flight at arbitrary times (s).

    Parameters
    ----------
    source : InitialState, array-like of 12, mapping, or Trajectory
        A throw (state at t = 0, simulated on demand at exactly the requested times) or a
        precomputed :class:`~dynamics.Trajectory` (interpolated with cubic splines; before its
        first sample the first state is held; after its last the rest state if it landed,
        else the last state).
    coefficients, disc, ground
        Passed to :func:`dynamics.simulate` for a throw.
    """

    def __init__(self, source: Any, *, coefficients: Any = "seed", disc: Any = None,
                 ground: float = 0.0) -> None:
        self.source = source
        self.coefficients = coefficients
        self.disc = disc
        self.ground = float(ground)
        self.landing_time = float("nan")
        if isinstance(source, Trajectory):
            if len(source) == 0:
                raise ValueError("the trajectory has no samples")
            self.landing_time = source.landing_time if source.landed else float("nan")

    def states(self, times: Any) -> np.ndarray:
        """States (n, 12) at ``times`` (any order, repeats allowed), lab frame, SI."""
        t = np.asarray(times, dtype=np.float64).reshape(-1)
        if isinstance(self.source, Trajectory):
            return self._interpolate(t)
        t0 = 0.0
        uniq, inverse = np.unique(np.maximum(t, t0), return_inverse=True)
        query = uniq if uniq[0] == t0 else np.concatenate([[t0], uniq])
        traj = simulate(self.source, query, coefficients=self.coefficients, disc=self.disc,
                        ground=self.ground)
        out = np.empty((len(query), 12))
        k = len(traj)
        out[:k] = traj.states
        if k < len(query):
            if not traj.landed:
                raise RuntimeError(f"simulation stopped at t = {query[k - 1]:g} s without landing")
            out[k:] = rest_state(traj.landing_state, self.ground)
        if traj.landed:
            self.landing_time = traj.landing_time
        offset = len(query) - len(uniq)
        return out[offset:][inverse]

    def _interpolate(self, t: np.ndarray) -> np.ndarray:
        tr: Trajectory = self.source
        if len(tr) == 1:
            out = np.repeat(tr.states[:1], len(t), axis=0)
        else:
            spline = CubicSpline(tr.t, tr.states, axis=0)
            out = spline(np.clip(t, tr.t[0], tr.t[-1]))
        if tr.landed:
            out[t > tr.landing_time] = rest_state(tr.landing_state, self.ground)
        return out

    def positions(self, times: Any) -> np.ndarray:
        """Positions (n, 3), m."""
        return self.states(times)[:, POSITION]
