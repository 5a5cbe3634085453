"""``simulate-throw``: simulate one throw, write ``trajectory.csv`` and ``simulate.rrd``.

Example::

    simulate-throw --out runs/ref --throw x=0,z=1,vx=10,theta=-0.25,dgamma=50 --duration 3

Outputs are written into a temporary folder beside ``--out`` and renamed into place only when
complete. Bad input prints one line ``error: ...`` and exits with status 2.
"""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Sequence
from pathlib import Path

import numpy as np
from tqdm import tqdm

from .cliutil import Parser, atomic_output_dir, check_output_dir, run_main
from .coefficients import LITERATURE
from .recording import close_recording, open_recording
from .rrlog import log_trajectory, trajectory_blueprint
from .simulate import simulate
from .state import STATE_NAMES, parse_throw
from .statefile import load_initial_state

CSV_NAME = "trajectory.csv"
RRD_NAME = "simulate.rrd"
DEFAULT_THROW = "x=0,z=1,vx=10,theta=-0.25,dgamma=50"


def _parser() -> argparse.ArgumentParser:
    p = Parser(
        prog="simulate-throw",
        description="Simulate one flying-disc throw with the Hummel 6-DOF model and write "
                    f"{CSV_NAME} (t,x,y,z,vx,vy,vz,phi,theta,gamma,dphi,dtheta,dgamma; SI, "
                    f"lab frame z up) and {RRD_NAME} (open with `rerun {RRD_NAME}`).",
    )
    p.add_argument("--out", required=True, type=Path, help="output folder (created)")
    src = p.add_mutually_exclusive_group()
    src.add_argument("--throw", default=None,
                     help="initial state as name=value pairs; names from: "
                          f"{' '.join(STATE_NAMES)} (SI units, radians); unspecified fields "
                          f"are 0 except z = 1 m (default: {DEFAULT_THROW})")
    src.add_argument("--initial-state", type=Path, default=None,
                     help="JSON file with the twelve named state fields, or a dynamics CSV "
                          "(its first row is used)")
    p.add_argument("--duration", type=float, default=3.0, help="seconds to simulate (default 3)")
    p.add_argument("--fps", type=float, default=300.0, help="samples per second (default 300)")
    p.add_argument("--coefficients", default="seed", choices=sorted(LITERATURE),
                   help="literature coefficient set (default seed)")
    p.add_argument("--ground", type=float, default=0.0, help="ground height, m (default 0)")
    p.add_argument("--overwrite", action="store_true", help="replace an existing --out folder")
    return p


def _sample_times(duration: float, fps: float) -> np.ndarray:
    if not (math.isfinite(duration) and duration > 0):
        raise ValueError(f"--duration must be a positive number of seconds, got {duration}")
    if not (math.isfinite(fps) and fps > 0):
        raise ValueError(f"--fps must be a positive number, got {fps}")
    n = int(math.floor(duration * fps + 1e-9))
    if n > 10_000_000:
        raise ValueError(f"--duration x --fps gives {n} samples; at most 10,000,000")
    return np.arange(n + 1) / fps


def run(args: argparse.Namespace) -> Path:
    """Simulate and write the outputs; returns the output folder."""
    out: Path = args.out
    check_output_dir(out, overwrite=args.overwrite)
    if args.initial_state is not None:
        state = load_initial_state(args.initial_state)
    else:
        state = parse_throw(args.throw if args.throw is not None else DEFAULT_THROW)
    times = _sample_times(args.duration, args.fps)
    # Progress on stderr, only when it is a terminal (disable=None).
    with tqdm(total=3, desc="simulate-throw", file=sys.stderr, leave=False, disable=None) as bar:
        traj = simulate(state, times, coefficients=args.coefficients, ground=args.ground)
        bar.update()
        with atomic_output_dir(out, overwrite=args.overwrite) as tmp:
            traj.to_csv(tmp / CSV_NAME)
            bar.update()
            rec = open_recording("simulate", tmp / RRD_NAME, blueprint=trajectory_blueprint())
            try:
                log_trajectory(rec, traj)
            finally:
                close_recording(rec)
            bar.update()
    landed = f"landed at t = {traj.landing_time:.4f} s" if traj.landed else "still airborne"
    print(f"wrote {out / CSV_NAME} and {out / RRD_NAME}: {len(traj)} samples, {landed}")
    return out


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``simulate-throw`` / ``python -m dynamics``; returns the exit status."""
    return run_main(lambda: run(_parser().parse_args(argv)) and 0)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
