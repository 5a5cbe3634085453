"""``fit-throw``: sample the posterior of disc coefficients from a track CSV."""

from __future__ import annotations

import argparse
import sys
import warnings
from pathlib import Path
from typing import Any

from dynamics import LITERATURE, InitialState, Trajectory
from dynamics.cliutil import Parser, run_main
from dynamics.statefile import load_initial_state
from dynamics.userwarnings import print_warnings

from .data import TrackData
from .fitting import ERROR_MODES
from .parameters import DEFAULT_FREE
from .priors import PRIOR_SETS, load_priors, normalize_name, parse_prior
from .run import run_fit


def read_initial_state(path: str | Path) -> tuple[InitialState, float | None]:
    """An initial state from a JSON object of the 12 named fields, or a dynamics CSV (first row).

    Returns ``(state, t0)``: the state via :func:`dynamics.statefile.load_initial_state`, and
    ``t0`` the CSV first row's time (``None`` for JSON: the state is at the first data time).
    """
    state = load_initial_state(path)
    t0 = float(Trajectory.from_csv(path).t[0]) if Path(path).suffix.lower() == ".csv" else None
    return state, t0


def build_parser() -> Parser:
    p = Parser(
        prog="fit-throw",
        description="Sample the posterior of flying-disc coefficients from a 3D track "
                    "(emcee; writes posterior.json, chain.npz, corner.png, predictive.png, fit.rrd).")
    p.add_argument("track", metavar="TRACK.csv", help="track CSV: t,x,y,z,sigma_x,sigma_y,sigma_z")
    p.add_argument("--measurements", metavar="M.csv",
                   help="raw per-camera measurements CSV (enables --likelihood raw)")
    p.add_argument("--initial-state", metavar="FILE",
                   help="known throw: JSON with the 12 state fields or a dynamics CSV (first row); "
                        "omit for footage mode (initial state fitted as nuisance parameters)")
    p.add_argument("--free", default=",".join(DEFAULT_FREE),
                   help="comma-separated free coefficients (default %(default)s)")
    p.add_argument("--coefficients", default="seed", choices=sorted(LITERATURE),
                   help="set for the fixed coefficients (default %(default)s)")
    p.add_argument("--start", default=None, choices=sorted(LITERATURE),
                   help="least-squares start (default: mean of the literature sets)")
    p.add_argument("--priors", metavar="FILE", help="JSON {name: prior} (flat / gaussian)")
    p.add_argument("--prior", action="append", default=[], metavar="SET|NAME=SPEC",
                   help="a prior set for the coefficients without their own prior: default "
                        "(covers every shipped set, drag positive; docs/priors.md) or thesis "
                        "(the seed thesis's box, |CDa| < 1); or one prior, e.g. CL0=flat:-1:1 or "
                        "CLa=gaussian:1.9:0.5 (repeatable)"),
    p.add_argument("--walkers", type=int, default=32, help="emcee walkers (default %(default)s)")
    p.add_argument("--steps", type=int, default=None,
                   help="fixed chain length (default: run to convergence, > 50 tau)")
    p.add_argument("--max-steps", type=int, default=50_000,
                   help="cap of the convergence run (default %(default)s)")
    p.add_argument("--likelihood", choices=("raw", "smoothed"), default=None,
                   help="fit the raw measurements (default when given) or the smoothed track")
    p.add_argument("--errors", choices=ERROR_MODES, default=ERROR_MODES[0],
                   help="refit: re-estimate the measurement errors' covariance and correlation "
                        "from the fit's residuals (default); track: use the track's as given")
    p.add_argument("--attitude", action="store_true",
                   help="fit the disc's measured roll and pitch (phi, theta in the track) as well "
                        "as the positions (on rendered footage the moments' coverage is in its band "
                        "but CM0, CMa lean one way: docs/attitude.md)")
    p.add_argument("--seed", type=int, default=0, help="random seed (default %(default)s)")
    p.add_argument("--out", default="fit", metavar="DIR", help="output folder (default %(default)s)")
    p.add_argument("--overwrite", action="store_true", help="replace an existing output folder")
    p.add_argument("--threads", type=int, default=None,
                   help="numba threads for the batch integrator (default: numba's setting)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    return p


def prior_options(args: argparse.Namespace) -> tuple[dict[str, Any] | None, str]:
    """``(per-parameter priors or None, prior set name)`` from ``--priors`` and ``--prior``."""
    out: dict[str, Any] = {}
    sets = []
    if args.priors:
        out.update(load_priors(args.priors))
    for item in args.prior:
        if "=" not in item:
            if item not in PRIOR_SETS:
                raise ValueError(f"--prior {item!r}: use a prior set ({', '.join(PRIOR_SETS)}), "
                                 "NAME=flat:LOW:HIGH or NAME=gaussian:MEAN:SIGMA")
            sets.append(item)
            continue
        name, spec = item.split("=", 1)
        out[normalize_name(name)] = parse_prior(spec, name=name)
    if len(set(sets)) > 1:
        raise ValueError(f"--prior: give one prior set, got {', '.join(sets)}")
    return out or None, sets[0] if sets else "default"


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``fit-throw``; returns the exit code (2 on bad input, one ``error:`` line)."""
    return run_main(lambda: _main(argv))


def _main(argv: list[str] | None) -> int:
    args = build_parser().parse_args(argv)
    if args.walkers < 1:
        raise ValueError(f"--walkers must be positive, got {args.walkers}")
    if args.threads is not None and args.threads < 1:
        raise ValueError(f"--threads must be positive, got {args.threads}")
    if args.steps is not None and args.steps < 1:
        raise ValueError(f"--steps must be positive, got {args.steps}")
    data = TrackData.from_csv(args.track, args.measurements)
    state, t0 = (None, None)
    if args.initial_state:
        state, t0 = read_initial_state(args.initial_state)
    priors, prior_set = prior_options(args)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", RuntimeWarning)
        post = run_fit(data, out_dir=args.out, initial_state=state, t0=t0, free=args.free,
                       coefficients=args.coefficients, walkers=args.walkers, steps=args.steps,
                       max_steps=args.max_steps, likelihood=args.likelihood, seed=args.seed,
                       priors=priors, prior_set=prior_set, start=args.start, threads=args.threads,
                       errors=args.errors, attitude=args.attitude,
                       progress=not args.quiet, overwrite=args.overwrite)
    width = max(len(n) for n in post.names)
    for i, n in enumerate(post.names):
        print(f"{n:>{width}} = {post.mean[i]: .5g} +/- {post.std[i]:.3g}  "
              f"(tau {post.tau[i]:.1f}, n_eff {post.n_eff[i]:.0f})")
    em = post.settings.get("error_model")
    if post.settings.get("errors") == "refit" and em:
        tau = f", tau up to {1e3 * em['tau_s']:.1f} ms" if em["tau_s"] else ""
        print("error model refitted from the residuals: sigma x "
              + "/".join(f"{v:.2f}" for v in em["scales"])
              + f" of the track's, correlated fraction up to {em['fraction']:.2f}{tau}")
    att = post.settings.get("attitude")
    if att:
        print(f"attitude fitted: {att['samples']} samples, median sigma phi "
              f"{att['median_sigma_deg']['phi']:.2f} deg, theta {att['median_sigma_deg']['theta']:.2f} deg")
    print(f"acceptance {post.acceptance:.2f}, {post.chain.steps} steps, "
          f"converged: {str(post.converged).lower()}; wrote {args.out}")
    print_warnings(post.warnings, caught)
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())


__all__ = ["build_parser", "main", "prior_options", "read_initial_state"]
