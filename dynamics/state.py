"""The one state layout of the project.

Lab frame: z up, ground at z = 0, x downrange by convention, y to the left (right-handed).
SI units: metres, seconds, radians.

State vector (length 12), in this order::

    x y z vx vy vz phi theta gamma dphi dtheta dgamma

``phi`` and ``theta`` orient the disc plane through ``R = B(theta) C(phi)`` (lab -> disc
plane frame, see :mod:`dynamics.model`); ``gamma`` is the spin angle about the disc normal.
Velocities are lab-frame; ``dphi dtheta dgamma`` are the Euler-angle rates.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields
from typing import Any

import numpy as np

STATE_NAMES: tuple[str, ...] = (
    "x", "y", "z", "vx", "vy", "vz",
    "phi", "theta", "gamma", "dphi", "dtheta", "dgamma",
)
N_STATE = len(STATE_NAMES)

# Index constants (use these, never bare integers, outside the compiled kernels).
X, Y, Z, VX, VY, VZ, PHI, THETA, GAMMA, DPHI, DTHETA, DGAMMA = range(N_STATE)
POSITION = slice(0, 3)
VELOCITY = slice(3, 6)
ANGLES = slice(6, 9)
RATES = slice(9, 12)

# |theta| at or beyond this is the Euler-angle singularity of R = B(theta) C(phi).
THETA_LIMIT = math.radians(89.0)


@dataclass(frozen=True)
class InitialState:
    """A named initial state. All fields default to 0 except ``z`` (1 m).

    Attributes are lab-frame positions (m), velocities (m/s), Euler angles (rad) and
    Euler-angle rates (rad/s), in the order of :data:`STATE_NAMES`.
    """

    x: float = 0.0
    y: float = 0.0
    z: float = 1.0
    vx: float = 0.0
    vy: float = 0.0
    vz: float = 0.0
    phi: float = 0.0
    theta: float = 0.0
    gamma: float = 0.0
    dphi: float = 0.0
    dtheta: float = 0.0
    dgamma: float = 0.0

    def to_array(self) -> np.ndarray:
        """The state as a float64 array of length 12 in :data:`STATE_NAMES` order."""
        return np.array([getattr(self, n) for n in STATE_NAMES], dtype=np.float64)

    @classmethod
    def from_array(cls, values: Any) -> InitialState:
        """Build from a length-12 array-like in :data:`STATE_NAMES` order."""
        arr = as_state_vector(values)
        return cls(**{n: float(v) for n, v in zip(STATE_NAMES, arr, strict=True)})

    @classmethod
    def from_mapping(cls, values: dict[str, Any]) -> InitialState:
        """Build from a mapping of field names; unknown names raise ``ValueError``."""
        unknown = sorted(set(values) - set(STATE_NAMES))
        if unknown:
            raise ValueError(
                f"unknown state field(s) {', '.join(unknown)}; "
                f"expected names from: {' '.join(STATE_NAMES)}"
            )
        return cls.from_array(
            [float(values.get(n, getattr(cls(), n))) for n in STATE_NAMES]
        )

    def as_dict(self) -> dict[str, float]:
        return asdict(self)


assert tuple(f.name for f in fields(InitialState)) == STATE_NAMES


def as_state_vector(values: Any, *, name: str = "initial_state") -> np.ndarray:
    """Validate and convert a state to a float64 array of length 12.

    Accepts an :class:`InitialState`, a mapping of field names, or an array-like.
    Raises ``ValueError`` naming the offending field for wrong length or non-finite values.
    """
    if isinstance(values, InitialState):
        return values.to_array()
    if isinstance(values, dict):
        return InitialState.from_mapping(values).to_array()
    arr = np.asarray(values, dtype=np.float64)
    if arr.shape != (N_STATE,):
        raise ValueError(
            f"{name} must have {N_STATE} values ({' '.join(STATE_NAMES)}), got shape {arr.shape}"
        )
    bad = [STATE_NAMES[i] for i in np.flatnonzero(~np.isfinite(arr))]
    if bad:
        raise ValueError(f"{name} field(s) {', '.join(bad)} must be finite")
    return arr


def validate_initial_state(state: np.ndarray, *, ground: float = 0.0) -> None:
    """Raise ``ValueError`` for a physically unusable initial state."""
    if state[Z] < ground:
        raise ValueError(
            f"initial_state field z = {state[Z]:g} m starts under the ground (z = {ground:g} m)"
        )
    if abs(state[THETA]) >= THETA_LIMIT:
        raise ValueError(
            f"initial_state field theta = {state[THETA]:g} rad is at the Euler-angle "
            f"singularity (|theta| must be < {THETA_LIMIT:.4f} rad)"
        )


def parse_throw(text: str) -> InitialState:
    """Parse a throw given as ``name=value`` pairs, e.g. ``"x=0,z=1,vx=10,theta=-0.25,dgamma=50"``.

    Names are the state fields (:data:`STATE_NAMES`; SI units, radians, lab frame); pairs
    are separated by commas; fields not given take the :class:`InitialState` defaults
    (all 0 except z = 1 m). Unknown, repeated or non-numeric fields raise ``ValueError``
    naming the field. Shared by the ``simulate-throw`` and ``render-throw`` commands.
    """
    if not isinstance(text, str):
        raise ValueError(f"throw must be a string of name=value pairs, got {type(text).__name__}")
    values: dict[str, float] = {}
    for part in text.split(","):
        part = part.strip()
        if not part:
            continue
        name, sep, raw = part.partition("=")
        name, raw = name.strip(), raw.strip()
        if not sep or not name:
            raise ValueError(f"throw item {part!r} must look like name=value (e.g. vx=10)")
        if name not in STATE_NAMES:
            raise ValueError(
                f"unknown throw field {name!r}; expected names from: {' '.join(STATE_NAMES)}"
            )
        if name in values:
            raise ValueError(f"throw field {name} is given twice")
        try:
            value = float(raw)
        except ValueError:
            raise ValueError(f"throw field {name} must be a number, got {raw!r}") from None
        if not math.isfinite(value):
            raise ValueError(f"throw field {name} must be finite, got {raw!r}")
        values[name] = value
    return InitialState.from_mapping(values)


#: The seed thesis's reference throw: z = 1 m, vx = 10 m/s, theta = -0.25 rad (nose up),
#: dgamma = 50 rad/s (counter-clockwise seen from above), everything else 0.
REFERENCE_THROW = InitialState(x=0.0, y=0.0, z=1.0, vx=10.0, theta=-0.25, dgamma=50.0)
