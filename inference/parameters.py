"""The fitted parameter vector: free coefficients, then (footage mode) the 12 initial-state values.

A walker position ``theta`` is ``[free coefficients..., x0 y0 z0 vx0 vy0 vz0 phi0 theta0
gamma0 dphi0 dtheta0 dgamma0]`` (the last twelve only in footage mode), in SI units / radians.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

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
        Known initial state (known-throw mode) or ``None`` (footage mode: 12 nuisance values).
    """

    free: tuple[str, ...]
    base: np.ndarray
    initial_state: np.ndarray | None

    @property
    def footage(self) -> bool:
        return self.initial_state is None

    @property
    def names(self) -> tuple[str, ...]:
        return self.free + (INITIAL_NAMES if self.footage else ())

    @property
    def ndim(self) -> int:
        return len(self.names)

    @property
    def coef_index(self) -> np.ndarray:
        return np.array([COEFFICIENT_NAMES.index(n) for n in self.free], dtype=np.int64)

    def unpack(self, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(initial_states (n, 12), coefficients (n, 11))`` for walker rows ``theta (n, ndim)``."""
        theta = np.atleast_2d(np.asarray(theta, dtype=np.float64))
        n, k = theta.shape[0], len(self.free)
        coefs = np.repeat(self.base[None, :], n, axis=0)
        coefs[:, self.coef_index] = theta[:, :k]
        if self.footage:
            states = np.ascontiguousarray(theta[:, k:k + len(STATE_NAMES)])
        else:
            states = np.repeat(self.initial_state[None, :], n, axis=0)
        return states, coefs

    def coefficients(self, theta: np.ndarray) -> Coefficients:
        """The full :class:`Coefficients` at one parameter vector."""
        return Coefficients.from_array(self.unpack(theta)[1][0])
