"""The disc and its environment: mass, area, inertia, air density, gravity (SI)."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields

import numpy as np

#: Order of :meth:`Disc.to_array` (the compiled kernels' layout).
DISC_FIELDS: tuple[str, ...] = ("mass", "area", "diameter", "Ixx", "Izz", "rho", "g")


@dataclass(frozen=True)
class Disc:
    """A flying disc in still air.

    Parameters
    ----------
    mass : float
        kg (default 0.175, a 175 g ultimate disc).
    area : float
        Planform area, m^2 (default 0.057). The diameter is ``2 sqrt(area / pi)``.
    Ixx : float
        Moment of inertia about any in-plane diameter, kg m^2 (Ixx = Iyy; default 0.00122).
    Izz : float
        Moment of inertia about the disc's symmetry axis, kg m^2 (default 0.00235).
    rho : float
        Air density, kg/m^3 (default 1.225).
    g : float
        Gravitational acceleration, m/s^2, acting along -z (default 9.81).
    """

    mass: float = 0.175
    area: float = 0.057
    Ixx: float = 0.00122
    Izz: float = 0.00235
    rho: float = 1.225
    g: float = 9.81

    def __post_init__(self) -> None:
        for f in fields(self):
            value = float(getattr(self, f.name))
            if not math.isfinite(value) or value <= 0:
                raise ValueError(f"disc field {f.name} must be a positive finite number, got {value}")
            object.__setattr__(self, f.name, value)

    @property
    def diameter(self) -> float:
        """Disc diameter d = 2 sqrt(A / pi), m."""
        return 2.0 * math.sqrt(self.area / math.pi)

    @property
    def radius(self) -> float:
        return 0.5 * self.diameter

    def to_array(self) -> np.ndarray:
        """Float64 vector in :data:`DISC_FIELDS` order."""
        return np.array([getattr(self, n) if n != "diameter" else self.diameter
                         for n in DISC_FIELDS], dtype=np.float64)

    def as_dict(self) -> dict[str, float]:
        return asdict(self)


DEFAULT_DISC = Disc()


def resolve_disc(disc: Disc | None) -> Disc:
    if disc is None:
        return DEFAULT_DISC
    if not isinstance(disc, Disc):
        raise ValueError(f"disc must be a Disc, got {type(disc).__name__}")
    return disc
