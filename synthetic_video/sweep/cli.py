"""``camera-sweep``: which camera (frame rate, accuracy, setup) recovers the disc's coefficients.

Settings come from, in rising precedence: the defaults (the thesis setup), ``--quick``,
``--config FILE`` (TOML or JSON, the keys of
:data:`~synthetic_video.sweep.grid.SWEEP_FILE_KEYS`), and the flags.
"""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from dynamics.cliutil import Parser, run_main
from dynamics.statefile import load_initial_state

from .experiment import SUMMARY_JSON, SWEEP_RRD, run_sweep
from .grid import QUICK_SETTINGS, THESIS_FPS, build_config, load_sweep_file
from .store import RUNS_CSV
from .summary import format_table


def build_parser() -> argparse.ArgumentParser:
    """The ``camera-sweep`` argument parser."""
    p = Parser(prog="camera-sweep", description=(
        "Sweep camera frame rate x tracking accuracy / camera setup x replicas; fit each run's "
        "track and report the minimum frame rate that recovers each parameter."))
    p.add_argument("--mode", choices=("direct", "video"), default=None,
                   help="direct: simulate + Gaussian noise at the camera's timestamps (default); "
                        "video: render footage, track it, fit in footage mode")
    p.add_argument("--fps", nargs="+", type=float, metavar="FPS",
                   help="frame rates, frames/s (default the thesis list "
                        f"{' '.join(f'{f:g}' for f in THESIS_FPS)})")
    p.add_argument("--sigma-cm", nargs="+", type=float, metavar="CM",
                   help="direct mode: tracking accuracies, cm per axis (default 5)")
    p.add_argument("--rig", nargs="+", choices=("single", "stereo"),
                   help="video mode: rig kinds (default stereo)")
    p.add_argument("--resolution", nargs="+", metavar="WxH", help="video mode: image sizes, e.g. 1280x720")
    p.add_argument("--exposure", nargs="+", type=float, metavar="S", help="video mode: exposure times, s")
    p.add_argument("--sensor-noise", nargs="+", type=float, metavar="DN",
                   help="video mode: sensor noise sigma, grey levels")
    p.add_argument("--replicas", type=int, help="independent noise seeds per grid point (default 1)")
    p.add_argument("--free", help="free coefficients, comma separated (default CL0,CLa,CD0,CDa)")
    p.add_argument("--coefficients",
                   help="literature set of the truth and the fixed coefficients (default seed)")
    p.add_argument("--throw", metavar="FILE",
                   help="initial state: JSON object with the twelve named fields (x ... dgamma) or a "
                        "dynamics CSV whose first row is used (default the reference throw)")
    p.add_argument("--duration", type=float, help="observation window, s (default 3)")
    p.add_argument("--walkers", type=int, help="emcee walkers per fit (default 32)")
    p.add_argument("--steps", type=int, help="emcee steps per fit (default 2000)")
    p.add_argument("--attitude", action="store_true", default=None,
                   help="fit the disc's measured roll and pitch too (video: the track's; direct: "
                        "the truth with --attitude-sigma-deg noise), e.g. for free moment "
                        "coefficients CM0,CMa,CRr,CRp")
    p.add_argument("--attitude-sigma-deg", type=float, metavar="DEG",
                   help="direct mode with --attitude: noise of each measured angle, deg (default 0.3)")
    p.add_argument("--target", nargs="+", metavar="P=V",
                   help="relative-sigma targets, e.g. CL0=0.05 (default 0.05 for every free parameter)")
    p.add_argument("--seed", type=int, help="master seed (default 0); each run derives its own")
    p.add_argument("--config", metavar="FILE", help="sweep file (.toml or .json)")
    p.add_argument("--quick", action="store_true", help="a small meaningful grid (about a minute)")
    p.add_argument("--out", default="camera_sweep", metavar="DIR",
                   help="sweep folder (resumed when it holds the same sweep; default ./camera_sweep)")
    p.add_argument("--workers", type=int, default=None,
                   help="local processes (default: the number of cores)")
    p.add_argument("--dask-scheduler", metavar="ADDR",
                   help="submit the runs to a Dask distributed scheduler, e.g. tcp://host:8786")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    return p


def settings_from_args(args: argparse.Namespace) -> dict[str, Any]:
    """Merge defaults, ``--quick``, ``--config`` and the flags into sweep-file-style settings."""
    settings: dict[str, Any] = {}
    file_settings = load_sweep_file(args.config) if args.config else {}
    mode = args.mode or file_settings.get("mode", "direct")
    if args.quick:
        settings.update(QUICK_SETTINGS.get(str(mode), {}))
    settings.update(file_settings)
    flags = {"mode": args.mode, "fps": args.fps, "sigma_cm": args.sigma_cm, "rig": args.rig,
             "resolution": args.resolution, "exposure": args.exposure,
             "sensor_noise": args.sensor_noise, "replicas": args.replicas, "free": args.free,
             "coefficients": args.coefficients, "duration": args.duration, "walkers": args.walkers,
             "steps": args.steps, "seed": args.seed, "target": args.target,
             "attitude": args.attitude, "attitude_sigma_deg": args.attitude_sigma_deg}
    settings.update({k: v for k, v in flags.items() if v is not None})
    if args.throw:
        settings["throw"] = load_initial_state(args.throw).as_dict()
    return settings


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``camera-sweep``; returns the exit status (2 on bad input, 130 if interrupted)."""

    def body() -> int:
        args = build_parser().parse_args(argv)
        cfg, targets = build_config(settings_from_args(args))
        workers = args.workers if args.workers is not None else (os.cpu_count() or 1)
        if workers < 1:
            raise ValueError(f"--workers must be >= 1, got {workers}")
        try:
            result = run_sweep(cfg, args.out, targets=targets, workers=workers,
                               scheduler=args.dask_scheduler, progress=not args.no_progress)
        except KeyboardInterrupt:
            print(f"finished runs are in {Path(args.out) / RUNS_CSV}; rerun the same command to resume",
                  file=sys.stderr)
            raise
        print(format_table(result.summary))
        print(f"{result.n_computed} of {result.n_runs} runs computed now "
              f"({result.n_runs - result.n_computed} already finished)")
        print(f"wrote {result.out / RUNS_CSV}, {result.out / SUMMARY_JSON}, PNG figures, "
              f"{result.out / SWEEP_RRD}")
        return 0

    return run_main(body)


if __name__ == "__main__":
    raise SystemExit(main())
