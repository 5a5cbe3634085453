"""Aerodynamic coefficient sets of the Hummel (2003) flying-disc model.

Lift and drag (dimensionless, alpha in radians)::

    CL = CL0 + CLa * alpha
    CD = CD0 + CDa * (alpha - alpha0)**2

Moments (Hummel's body axes: x forward along the in-plane velocity, y right, z down;
body rates p q r in rad/s; Q = 1/2 rho A v**2; d the disc diameter)::

    roll      Mx = (sqrt(d/g) * CRr * r + CRp * p) * Q * d     (right wing down +)
    pitch     My = (CM0 + CMa * alpha + CMq * q) * Q * d       (nose up +)
    spin-down Mz = CNr * r                                      (not scaled by Q d)

The seed thesis calls CL0 CLa CD0 CDa "PL0 PLa PD0 PDa"; both spellings are accepted.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields, replace
from typing import Any

import numpy as np

COEFFICIENT_NAMES: tuple[str, ...] = (
    "CL0", "CLa", "CD0", "CDa", "CM0", "CMa", "CMq", "CRr", "CRp", "CNr", "alpha0",
)
#: The ten fittable coefficients (alpha0 belongs to each set but is not fitted).
FITTABLE_NAMES: tuple[str, ...] = COEFFICIENT_NAMES[:10]
#: The seed thesis's spellings of the lift/drag four.
SEED_ALIASES: dict[str, str] = {"PL0": "CL0", "PLa": "CLa", "PD0": "CD0", "PDa": "CDa"}


def canonical_name(name: str) -> str:
    """Map a coefficient name (Hummel's or the seed's spelling) to Hummel's name."""
    key = SEED_ALIASES.get(name, name)
    if key not in COEFFICIENT_NAMES:
        raise ValueError(
            f"unknown coefficient {name!r}; expected one of {', '.join(COEFFICIENT_NAMES)} "
            f"(or the seed's {', '.join(SEED_ALIASES)})"
        )
    return key


@dataclass(frozen=True)
class Coefficients:
    """A validated, immutable set of Hummel-model coefficients.

    Parameters
    ----------
    CL0, CLa : float
        Lift at zero angle of attack, and lift slope (per radian).
    CD0, CDa : float
        Minimum drag, and quadratic drag growth (per radian squared) about ``alpha0``.
    CM0, CMa, CMq : float
        Pitching moment at zero alpha, its slope (per rad), pitch damping (per rad/s).
    CRr, CRp : float
        Roll moment from spin (via sqrt(d/g) r) and roll damping (per rad/s).
    CNr : float
        Spin-down moment coefficient (N m s / rad), applied as ``CNr * r``.
    alpha0 : float
        Angle of attack of minimum drag, radians.
    """

    CL0: float
    CLa: float
    CD0: float
    CDa: float
    CM0: float
    CMa: float
    CMq: float
    CRr: float
    CRp: float
    CNr: float
    alpha0: float

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            try:
                value = float(value)
            except (TypeError, ValueError):
                raise ValueError(f"coefficient {f.name} must be a number, got {value!r}") from None
            if not math.isfinite(value):
                raise ValueError(f"coefficient {f.name} must be finite, got {value!r}")
            object.__setattr__(self, f.name, value)
        if abs(self.alpha0) >= math.pi / 2:
            raise ValueError(f"coefficient alpha0 must be within (-pi/2, pi/2) rad, got {self.alpha0}")

    @classmethod
    def from_mapping(cls, values: dict[str, Any], *, base: Coefficients | str | None = None
                     ) -> Coefficients:
        """Build from a mapping; missing names are taken from ``base`` (default: all required).

        Seed spellings (PL0 PLa PD0 PDa) are accepted.
        """
        given = {canonical_name(k): v for k, v in values.items()}
        if base is not None:
            return replace(resolve_coefficients(base), **given)
        missing = [n for n in COEFFICIENT_NAMES if n not in given]
        if missing:
            raise ValueError(f"missing coefficient(s): {', '.join(missing)}")
        return cls(**given)

    def replace(self, **changes: float) -> Coefficients:
        """A copy with some coefficients changed (seed spellings accepted)."""
        return replace(self, **{canonical_name(k): v for k, v in changes.items()})

    def to_array(self) -> np.ndarray:
        """Float64 vector in :data:`COEFFICIENT_NAMES` order (the batch-integrator layout)."""
        return np.array([getattr(self, n) for n in COEFFICIENT_NAMES], dtype=np.float64)

    @classmethod
    def from_array(cls, values: Any) -> Coefficients:
        arr = np.asarray(values, dtype=np.float64)
        if arr.shape != (len(COEFFICIENT_NAMES),):
            raise ValueError(
                f"coefficient vector must have {len(COEFFICIENT_NAMES)} values "
                f"({' '.join(COEFFICIENT_NAMES)}), got shape {arr.shape}"
            )
        return cls(**dict(zip(COEFFICIENT_NAMES, arr.tolist(), strict=True)))

    def as_dict(self) -> dict[str, float]:
        return asdict(self)


# The seed thesis's torque values (DEVELOPERS.md; Hummel's names).
_SEED_TORQUES = dict(CM0=-0.082, CMa=0.43, CMq=-0.014, CRr=0.0017, CRp=-0.013, CNr=-3.4e-5)
_SEED_ALPHA0 = math.radians(-4.0)


def _with_seed_torques(CL0: float, CLa: float, CD0: float, CDa: float) -> Coefficients:
    return Coefficients(CL0=CL0, CLa=CLa, CD0=CD0, CDa=CDa, alpha0=_SEED_ALPHA0, **_SEED_TORQUES)


#: Named literature sets.
LITERATURE: dict[str, Coefficients] = {
    "seed": _with_seed_torques(0.33, 1.9, 0.18, 0.69),
    "hummel2003": Coefficients(
        CL0=0.3331, CLa=1.9124, CD0=0.1769, CDa=0.685, alpha0=-0.3331 / 1.9124,
        CM0=-0.0821, CMa=0.4338, CMq=-0.0144, CRr=0.00171, CRp=-0.0125, CNr=-3.41e-5,
    ),
    "potts_crowther": _with_seed_torques(0.2, 2.96, 0.08, 2.72),
    "yasuda": _with_seed_torques(0.08, 2.4, 0.1, 2.3),
    "stilley_carstens": _with_seed_torques(0.15, 2.8, 0.1, 2.5),
}


def resolve_coefficients(coefficients: Coefficients | str | None) -> Coefficients:
    """A :class:`Coefficients` from an object, a literature-set name, or ``None`` (``seed``)."""
    if coefficients is None:
        return LITERATURE["seed"]
    if isinstance(coefficients, Coefficients):
        return coefficients
    if isinstance(coefficients, str):
        try:
            return LITERATURE[coefficients]
        except KeyError:
            raise ValueError(
                f"unknown coefficient set {coefficients!r}; known sets: {', '.join(LITERATURE)}"
            ) from None
    raise ValueError(
        f"coefficients must be a Coefficients object or a set name, got {type(coefficients).__name__}"
    )
