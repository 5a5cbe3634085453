"""Flight dynamics of a spinning disc: the Hummel (2003) 6-DOF model (z-up lab frame, SI)."""

from .coefficients import (
    COEFFICIENT_NAMES,
    FITTABLE_NAMES,
    LITERATURE,
    SEED_ALIASES,
    Coefficients,
    canonical_name,
    resolve_coefficients,
)
from .disc import DEFAULT_DISC, DISC_FIELDS, Disc, resolve_disc
from .model import angle_of_attack, rhs, rotation_matrix
from .simulate import BatchResult, simulate, simulate_batch, validate_times
from .state import N_STATE, REFERENCE_THROW, STATE_NAMES, InitialState, as_state_vector
from .trajectory import CSV_HEADER, Trajectory

__all__ = [
    "BatchResult",
    "COEFFICIENT_NAMES",
    "CSV_HEADER",
    "Coefficients",
    "DEFAULT_DISC",
    "DISC_FIELDS",
    "Disc",
    "FITTABLE_NAMES",
    "InitialState",
    "LITERATURE",
    "N_STATE",
    "REFERENCE_THROW",
    "SEED_ALIASES",
    "STATE_NAMES",
    "Trajectory",
    "angle_of_attack",
    "as_state_vector",
    "canonical_name",
    "resolve_coefficients",
    "resolve_disc",
    "rhs",
    "rotation_matrix",
    "simulate",
    "simulate_batch",
    "validate_times",
]
