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
from .integrator import DEFAULT_ATOL, DEFAULT_RTOL, integrate_batch, integrate_one
from .model import angle_of_attack, rhs, rotation_matrix
from .rrlog import body_to_lab_rotations, log_trajectory, trajectory_blueprint
from .simulate import BatchResult, simulate, simulate_batch, validate_times
from .state import (
    N_STATE,
    REFERENCE_THROW,
    STATE_NAMES,
    THETA_LIMIT,
    InitialState,
    as_state_vector,
    parse_throw,
)
from .statefile import load_initial_state
from .trajectory import CSV_HEADER, Trajectory

__all__ = [
    "BatchResult",
    "COEFFICIENT_NAMES",
    "CSV_HEADER",
    "Coefficients",
    "DEFAULT_ATOL",
    "DEFAULT_DISC",
    "DEFAULT_RTOL",
    "DISC_FIELDS",
    "Disc",
    "FITTABLE_NAMES",
    "InitialState",
    "LITERATURE",
    "N_STATE",
    "REFERENCE_THROW",
    "SEED_ALIASES",
    "STATE_NAMES",
    "THETA_LIMIT",
    "Trajectory",
    "angle_of_attack",
    "as_state_vector",
    "body_to_lab_rotations",
    "canonical_name",
    "integrate_batch",
    "integrate_one",
    "load_initial_state",
    "log_trajectory",
    "parse_throw",
    "resolve_coefficients",
    "resolve_disc",
    "rhs",
    "rotation_matrix",
    "simulate",
    "simulate_batch",
    "trajectory_blueprint",
    "validate_times",
]
