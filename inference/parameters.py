"""The fitted parameter vector: free coefficients, then (footage mode) the initial-state nuisance.

A walker position ``theta`` is ``[free coefficients..., nuisance...]`` in SI units / radians.
In footage mode the nuisance is, by default, :data:`FOOTAGE_NUISANCE` = ``x0 y0 z0 vx0 vy0 vz0
phi0 theta0 dgamma0``; the other three initial-state values are held at :data:`HELD_INITIAL`:

* ``gamma0`` (spin angle) has no effect at all: the disc is axisymmetric, so no force or moment
  depends on it.
* ``dphi0, dtheta0`` (initial wobble) start a nutation at about ``Izz r / Ixx`` (~100 rad/s)
  whose only lasting effect on the flight is a shift of the mean disc orientation, which
  ``phi0, theta0`` already describe: a throw with 1 rad/s of wobble is reproduced by a
  wobble-free throw with adjusted ``phi0, theta0, dgamma0, v0`` to 6 um RMS (tested in
  ``tests/test_inference_footage.py``), far below any camera's error. Leaving them free gives
  the posterior near-flat curved ridges that no ensemble sampler crosses in reasonable time.

Giving a prior for a held name frees it (see :func:`inference.fitting.build_posterior`).
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from dynamics import (
    COEFFICIENT_NAMES,
    FITTABLE_NAMES,
    LITERATURE,
    STATE_NAMES,
    Coefficients,
    canonical_name,
)

#: Nuisance-parameter names of the initial state (state names with a trailing 0).
INITIAL_NAMES: tuple[str, ...] = tuple(f"{n}0" for n in STATE_NAMES)
#: Initial-state values held fixed in footage mode unless given a prior (see the module doc).
HELD_INITIAL: dict[str, float] = {"gamma0": 0.0, "dphi0": 0.0, "dtheta0": 0.0}
#: Default footage-mode nuisance parameters (initial-state order).
FOOTAGE_NUISANCE: tuple[str, ...] = tuple(n for n in INITIAL_NAMES if n not in HELD_INITIAL)
#: The thesis's four.
DEFAULT_FREE: tuple[str, ...] = ("CL0", "CLa", "CD0", "CDa")


def parse_free(free: str | Iterable[str] | None) -> tuple[str, ...]:
    """Canonical, de-duplicated names of the free coefficients (default CL0 CLa CD0 CDa)."""
    if free is None:
        return DEFAULT_FREE
    items = free.split(",") if isinstance(free, str) else list(free)
    names: list[str] = []
    for raw in items:
        raw = raw.strip()
        if not raw:
            continue
        try:
            name = canonical_name(raw)
        except ValueError:
            raise ValueError(f"unknown parameter {raw!r}; free coefficients must be among "
                             f"{', '.join(FITTABLE_NAMES)} (or PL0 PLa PD0 PDa)") from None
        if name not in FITTABLE_NAMES:
            raise ValueError(f"{name} is not fittable; free coefficients must be among "
                             f"{', '.join(FITTABLE_NAMES)}")
        if name not in names:
            names.append(name)
    if not names:
        raise ValueError("no free parameters given")
    return tuple(names)


def literature_mean() -> Coefficients:
    """The mean of the named literature sets (a starting point that is none of them)."""
    arr = np.mean([c.to_array() for c in LITERATURE.values()], axis=0)
    return Coefficients.from_array(arr)


@dataclass(frozen=True)
class ParameterSpace:
    """Maps walker positions to batch-integrator inputs.

    Attributes
    ----------
    free : tuple of str
        Free coefficient names (Hummel's spelling).
    base : ndarray, shape (11,)
        The fixed coefficient set (``COEFFICIENT_NAMES`` order); free entries are overwritten.
    initial_state : ndarray, shape (12,) or None
        Known initial state (known-throw mode) or ``None`` (footage mode).
    nuisance : tuple of str
        Footage mode: the free initial-state names (``INITIAL_NAMES`` order; default
        :data:`FOOTAGE_NUISANCE`); the others are held at :data:`HELD_INITIAL`. Ignored in
        known-throw mode.
    """

    free: tuple[str, ...]
    base: np.ndarray
    initial_state: np.ndarray | None
    nuisance: tuple[str, ...] = FOOTAGE_NUISANCE

    def __post_init__(self) -> None:
        unknown = [n for n in self.nuisance if n not in INITIAL_NAMES]
        if unknown:
            raise ValueError(f"unknown initial-state name(s) {', '.join(unknown)}; expected "
                             f"{' '.join(INITIAL_NAMES)}")
        ordered = tuple(n for n in INITIAL_NAMES if n in self.nuisance)
        object.__setattr__(self, "nuisance", ordered if self.initial_state is None else ())

    @property
    def footage(self) -> bool:
        return self.initial_state is None

    @property
    def names(self) -> tuple[str, ...]:
        return self.free + self.nuisance

    @property
    def ndim(self) -> int:
        return len(self.names)

    @cached_property
    def state_index(self) -> np.ndarray:
        """Positions of the nuisance parameters in the 12-vector state (footage mode)."""
        return np.array([INITIAL_NAMES.index(n) for n in self.nuisance], dtype=np.int64)

    @cached_property
    def held_state(self) -> np.ndarray:
        """The 12-vector initial state with held values filled in (free entries 0)."""
        out = np.zeros(len(STATE_NAMES))
        for n, v in HELD_INITIAL.items():
            out[INITIAL_NAMES.index(n)] = v
        return out

    def nuisance_from_state(self, state: np.ndarray) -> np.ndarray:
        """The nuisance sub-vector of a 12-vector state (footage mode)."""
        return np.asarray(state, dtype=np.float64)[self.state_index]

    @cached_property
    def coef_index(self) -> np.ndarray:
        return np.array([COEFFICIENT_NAMES.index(n) for n in self.free], dtype=np.int64)

    def unpack(self, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(initial_states (n, 12), coefficients (n, 11))`` for walker rows ``theta (n, ndim)``."""
        theta = np.atleast_2d(np.asarray(theta, dtype=np.float64))
        n, k = theta.shape[0], len(self.free)
        coefs = np.repeat(self.base[None, :], n, axis=0)
        coefs[:, self.coef_index] = theta[:, :k]
        if self.footage:
            states = np.repeat(self.held_state[None, :], n, axis=0)
            states[:, self.state_index] = theta[:, k:k + len(self.nuisance)]
        else:
            states = np.repeat(self.initial_state[None, :], n, axis=0)
        return states, coefs

    def coefficients(self, theta: np.ndarray) -> Coefficients:
        """The full :class:`Coefficients` at one parameter vector."""
        return Coefficients.from_array(self.unpack(theta)[1][0])
