"""The :class:`Trajectory` result type and its CSV form."""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .state import N_STATE, STATE_NAMES

CSV_HEADER: tuple[str, ...] = ("t", *STATE_NAMES)


@dataclass(frozen=True)
class Trajectory:
    """A simulated flight sampled at requested times.

    Attributes
    ----------
    t : ndarray, shape (n,)
        Sample times, s, strictly increasing; only times at or before landing are present.
    states : ndarray, shape (n, 12)
        State at each time in :data:`dynamics.state.STATE_NAMES` order (lab frame, SI).
    landed : bool
        Whether the disc reached the ground within the requested time span.
    landing_time : float
        Time of ground contact, s (``nan`` if not landed).
    landing_state : ndarray, shape (12,)
        State at ground contact (all ``nan`` if not landed).
    """

    t: np.ndarray
    states: np.ndarray
    landed: bool = False
    landing_time: float = float("nan")
    landing_state: np.ndarray | None = None

    def __post_init__(self) -> None:
        t = np.asarray(self.t, dtype=np.float64).reshape(-1)
        s = np.asarray(self.states, dtype=np.float64).reshape(-1, N_STATE)
        if s.shape[0] != t.shape[0]:
            raise ValueError(f"states has {s.shape[0]} rows but t has {t.shape[0]} samples")
        object.__setattr__(self, "t", t)
        object.__setattr__(self, "states", s)
        ls = self.landing_state
        ls = np.full(N_STATE, np.nan) if ls is None else np.asarray(ls, dtype=np.float64)
        object.__setattr__(self, "landing_state", ls)
        object.__setattr__(self, "landed", bool(self.landed))
        object.__setattr__(self, "landing_time", float(self.landing_time))

    def __len__(self) -> int:
        return self.t.shape[0]

    def __getattr__(self, name: str) -> np.ndarray:
        # Column access: traj.x, traj.dgamma, ...
        if name in STATE_NAMES:
            return self.states[:, STATE_NAMES.index(name)]
        raise AttributeError(name)

    @property
    def positions(self) -> np.ndarray:
        """(n, 3) lab positions, m."""
        return self.states[:, 0:3]

    def to_csv(self, path: str | os.PathLike) -> None:
        """Write ``t,x,y,z,vx,vy,vz,phi,theta,gamma,dphi,dtheta,dgamma`` rows (SI units)."""
        data = np.column_stack([self.t, self.states])
        np.savetxt(path, data, delimiter=",", header=",".join(CSV_HEADER), comments="",
                   fmt="%.12g")

    @classmethod
    def from_csv(cls, path: str | os.PathLike) -> Trajectory:
        """Read a dynamics CSV (header must be exactly :data:`CSV_HEADER`)."""
        path = Path(path)
        if not path.is_file():
            raise ValueError(f"trajectory CSV {path} does not exist")
        with path.open() as fh:
            header = fh.readline().strip().split(",")
        if tuple(h.strip() for h in header) != CSV_HEADER:
            raise ValueError(
                f"{path}: header must be {','.join(CSV_HEADER)}, got {','.join(header)}"
            )
        data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
        if data.size == 0:
            data = np.empty((0, len(CSV_HEADER)))
        if not np.all(np.isfinite(data)):
            raise ValueError(f"{path}: contains non-finite values")
        return cls(t=data[:, 0], states=data[:, 1:])
