"""Fits of rendered footage with and without the measured attitude: coverage and sigma.

For each render seed the reference throw (``seed`` coefficients) is filmed by the stereo rig
raised to ``--height`` m (:func:`synthetic_video.stereo_rig`; at the default 7 m cam0 sees the
disc 30-38 deg open, cam1 7-13 deg), with sensor noise, motion blur and libx264 preset ``slow``
(as calibration footage must be, see CONTRIBUTING.md), tracked with :func:`tracking.track` and
fitted in **known-throw** mode (the true initial state at t = 0 s) with the raw likelihood and
the refitted error model, free ``CM0 CMa CRr CRp`` (the others at the seed set), once with the
measured attitude and once without it (``attitude=False``, the fit's default; the CLI's
``--attitude`` turns it on).
With ``--footage`` the fits are in footage mode instead (initial state unknown, the nine
nuisance values of :mod:`inference.initial`) with the lift and drag coefficients free
(``CL0 CLa CD0 CDa``): there the attitude pins the initial orientation.

Printed (and written with ``--out``): per parameter and mode, the fraction of seeds whose
central 68 % and 95 % posterior intervals hold the truth, the mean and std of ``z = (mean -
truth) / std``, the mean posterior std and its ratio without / with the attitude; and the
tracked attitude's own errors against the render's truth (RMS, normalised-error std and RMS,
raw and smoothed). Deterministic for given arguments. Slow (a render, a track and two fits per
seed: ~4-8 min per seed on the shared 2-core machine), so not part of CI. Usage::

    python scripts/attitude_calibration.py --seeds 20 --height 3 --keep /tmp/att_calib --out att.json
    python scripts/attitude_calibration.py --seeds 6 --height 3 --keep /tmp/att_calib --footage
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np

from dynamics import LITERATURE, REFERENCE_THROW
from inference import covers, fit

MOMENTS = ("CM0", "CMa", "CRr", "CRp")
LIFT_DRAG = ("CL0", "CLa", "CD0", "CDa")
MODES = ("attitude", "positions")


def truth(free: tuple[str, ...]) -> np.ndarray:
    """The seed set's values of ``free``."""
    return np.array([LITERATURE["seed"].as_dict()[n] for n in free])


def render_and_track(seed: int, root: Path, *, height: float, size: tuple[int, int],
                     duration: float, fps: float):
    """Render (or reuse) and track one seed; returns the track and the render folder."""
    from synthetic_video import render_throw, stereo_rig
    from tracking import track

    rdir = root / f"render_{seed}"
    if not (rdir / "truth.csv").is_file():
        rig = stereo_rig(fps=fps, resolution=size, height=height)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            render_throw(REFERENCE_THROW, rig, rdir, duration=duration, seed=seed, overwrite=True,
                         write_rrd=False, preset="slow")
    return track(rig=rdir / "rig.json", recording=False), rdir


def attitude_errors(tr, rdir: Path) -> dict:
    """The track's attitude against the render's truth (rad): raw and smoothed errors, sigmas."""
    with (rdir / "truth.csv").open(newline="") as fh:
        truth = {round(float(r["t"]), 6): (float(r["phi"]), float(r["theta"])) for r in csv.DictReader(fh)}
    out = {}
    for kind, t, a, s in (("raw", tr.raw_attitude_t, tr.raw_attitude, tr.raw_attitude_sigma),
                          ("smoothed", tr.t, tr.attitude, tr.attitude_sigma)):
        e = a - np.array([truth[round(float(x), 6)] for x in t])
        out[kind] = {"e": e.tolist(), "s": s.tolist()}
    return out


def summarise(rows: list[dict], free: tuple[str, ...]) -> dict:
    """Coverage, z and sigma statistics per mode and parameter, and the attitude's errors."""
    out: dict = {"seeds": [r["seed"] for r in rows], "free": list(free), "modes": {}}
    for mode in MODES:
        z = np.array([r[mode]["z"] for r in rows])
        hits = np.array([r[mode]["covers"] for r in rows], dtype=bool)     # (n, 2, p)
        sd = np.array([r[mode]["std"] for r in rows])
        cover = {f"in{lv}": dict(zip(free, hits[:, i].mean(0).tolist(), strict=True))
                 | {"all": float(hits[:, i].mean())} for i, lv in enumerate((68, 95))}
        out["modes"][mode] = {
            **cover, "z_mean": z.mean(0).tolist(),
            "z_std": z.std(0, ddof=1).tolist() if len(z) > 1 else None,
            "mean_sigma": sd.mean(0).tolist(),
            "converged": float(np.mean([r[mode]["converged"] for r in rows])),
            "tau_max": float(np.max([r[mode]["tau_max"] for r in rows]))}
    m = out["modes"]
    out["sigma_ratio_positions_over_attitude"] = (
        np.array(m["positions"]["mean_sigma"]) / np.array(m["attitude"]["mean_sigma"])).tolist()
    for kind in ("raw", "smoothed"):
        e = np.concatenate([np.array(r["track"][kind]["e"]) for r in rows])
        s = np.concatenate([np.array(r["track"][kind]["s"]) for r in rows])
        z = e / s
        out[f"attitude_{kind}"] = {"rms_deg": np.degrees(np.sqrt(np.mean(e**2, 0))).tolist(),
                                   "z_std": z.std(0).tolist(), "z_rms": np.sqrt(np.mean(z**2, 0)).tolist()}
    return out


def print_summary(s: dict, args: argparse.Namespace) -> None:
    n, free = len(s["seeds"]), tuple(s["free"])
    mode = "footage-mode" if args.footage else "known-throw"
    print(f"{mode} fits, free {' '.join(free)}: {n} seeds, stereo rig at {args.height:g} m, "
          f"{args.resolution} @ {args.fps:g} fps, {args.duration:g} s, {args.walkers} walkers x "
          f"{args.steps} steps, raw likelihood, errors refit")
    print(f"{'param':6s} {'mode':10s} {'in68':>5s} {'in95':>5s} {'mean z':>7s} {'std z':>6s} "
          f"{'mean sigma':>11s}")
    for j, p in enumerate(free):
        for mode in MODES:
            m = s["modes"][mode]
            zs = m["z_std"][j] if m["z_std"] else float("nan")
            print(f"{p:6s} {mode:10s} {m['in68'][p]:5.2f} {m['in95'][p]:5.2f} {m['z_mean'][j]:7.2f} "
                  f"{zs:6.2f} {m['mean_sigma'][j]:11.4g}")
    for mode in MODES:
        m = s["modes"][mode]
        print(f"all    {mode:10s} {m['in68']['all']:5.2f} {m['in95']['all']:5.2f}   converged "
              f"{m['converged']:.2f}, largest tau {m['tau_max']:.0f} steps")
    print("sigma without / with attitude: " + "  ".join(
        f"{p} {r:.2f}" for p, r in zip(free, s["sigma_ratio_positions_over_attitude"], strict=True)))
    for kind in ("raw", "smoothed"):
        a = s[f"attitude_{kind}"]
        print(f"tracked attitude ({kind}) vs truth: RMS phi {a['rms_deg'][0]:.3f} theta "
              f"{a['rms_deg'][1]:.3f} deg; normalised-error std {a['z_std'][0]:.2f} / "
              f"{a['z_std'][1]:.2f}, RMS {a['z_rms'][0]:.2f} / {a['z_rms'][1]:.2f}")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--first-seed", type=int, default=0)
    ap.add_argument("--height", type=float, default=7.0, help="camera height, m (default 7)")
    ap.add_argument("--resolution", default="1280x720")
    ap.add_argument("--fps", type=float, default=120.0)
    ap.add_argument("--duration", type=float, default=1.0, help="clip length, s (default 1)")
    ap.add_argument("--steps", type=int, default=None,
                    help="chain length (default 3000; footage mode 8000)")
    ap.add_argument("--walkers", type=int, default=None, help="walkers (default 16; footage mode 32)")
    ap.add_argument("--footage", action="store_true",
                    help="footage mode (initial state fitted), free CL0 CLa CD0 CDa")
    ap.add_argument("--keep", default=None, help="keep (and reuse) renders under this folder")
    ap.add_argument("--out", default=None, help="write the per-seed rows and the summary (JSON)")
    args = ap.parse_args(argv)
    args.steps = args.steps or (8000 if args.footage else 3000)
    args.walkers = args.walkers or (32 if args.footage else 16)
    free = LIFT_DRAG if args.footage else MOMENTS
    true = truth(free)
    w, h = (int(v) for v in args.resolution.lower().split("x"))
    root = Path(args.keep) if args.keep else Path(tempfile.mkdtemp(prefix="att_calib_"))
    root.mkdir(parents=True, exist_ok=True)
    rows = []
    t_start = time.perf_counter()
    for k in range(args.seeds):
        seed = args.first_seed + k
        tr, rdir = render_and_track(seed, root, height=args.height, size=(w, h),
                                    duration=args.duration, fps=args.fps)
        row: dict = {"seed": seed, "track": attitude_errors(tr, rdir)}
        for mode in MODES:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", RuntimeWarning)
                post = fit(tr, initial_state=None if args.footage else REFERENCE_THROW,
                           t0=None if args.footage else 0.0, free=free, likelihood="raw",
                           steps=args.steps, walkers=args.walkers, seed=seed, threads=1,
                           progress=False, attitude=mode == "attitude")
            k = len(free)
            mean, std = post.mean[:k], post.std[:k]
            row[mode] = {"mean": mean.tolist(), "std": std.tolist(),
                         "z": ((mean - true) / std).tolist(),
                         "covers": covers(post.samples[:, :k], true).tolist(),
                         "converged": bool(post.converged), "tau_max": float(np.max(post.tau))}
        rows.append(row)
        print(f"seed {seed}: z with attitude {np.array2string(np.array(row['attitude']['z']), precision=2)}"
              f", without {np.array2string(np.array(row['positions']['z']), precision=2)} "
              f"({time.perf_counter() - t_start:.0f} s)", file=sys.stderr, flush=True)
        if args.out:
            Path(args.out).write_text(json.dumps({"settings": vars(args), "rows": rows}))
    s = summarise(rows, free)
    print_summary(s, args)
    if args.out:
        Path(args.out).write_text(json.dumps({"settings": vars(args), "rows": rows, "summary": s,
                                              "seconds": time.perf_counter() - t_start}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
