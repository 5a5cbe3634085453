"""The initial-state file: a JSON object of the twelve named fields, or a dynamics CSV."""

from __future__ import annotations

import json
from pathlib import Path

from .state import STATE_NAMES, InitialState
from .trajectory import Trajectory


def load_initial_state(path: str | Path) -> InitialState:
    """An initial state from a JSON file (twelve named fields) or a dynamics CSV (first row).

    Values are lab-frame SI (m, m/s, rad, rad/s); errors are one-line ``ValueError``s.
    """
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"--initial-state file {path} does not exist")
    if path.suffix.lower() == ".json":
        try:
            data = json.loads(path.read_text())
        except json.JSONDecodeError as exc:
            raise ValueError(f"--initial-state {path} is not valid JSON: {exc}") from None
        if not isinstance(data, dict):
            raise ValueError(f"--initial-state {path} must hold a JSON object of state fields")
        missing = [n for n in STATE_NAMES if n not in data]
        if missing:
            raise ValueError(f"--initial-state {path} is missing field(s) {', '.join(missing)}")
        for name, value in data.items():
            if not isinstance(value, int | float) or isinstance(value, bool):
                raise ValueError(f"--initial-state field {name} must be a number, got {value!r}")
        return InitialState.from_mapping(data)
    if path.suffix.lower() == ".csv":
        traj = Trajectory.from_csv(path)
        if len(traj) == 0:
            raise ValueError(f"--initial-state {path} has no rows")
        return InitialState.from_array(traj.states[0])
    raise ValueError(f"--initial-state {path} must be a .json or .csv file")
