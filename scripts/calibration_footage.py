"""Footage-mode calibration on tracks from rendered video: render -> track -> fit, many seeds.

For each seed the reference throw (``seed`` coefficients) is filmed with the standard stereo rig
(:func:`synthetic_video.render_throw`, sensor noise and scene texture seeded), tracked with
:func:`tracking.track`, and fitted in footage mode (initial state unknown) with the ``raw`` and/or
``smoothed`` likelihood. Prints the fraction of runs whose central 68 % / 95 % intervals of
CL0 CLa CD0 CDa contain the truth (calibrated: about 0.68 / 0.95).

Slow (a render and a track per seed). Usage:
``python scripts/calibration_footage.py [--seeds 30] [--first-seed 0] [--steps N | --max-steps N]
[--fps 120] [--resolution 1280x720] [--likelihood raw smoothed] [--keep DIR] [--out summary.json]
[--check]``. CI (``.ci/run``) runs 12 seeds (0-5, 15-20) of ``--scene example`` in two processes and
checks the merged result with ``--check`` (bands scaled to the number of seeds:
:func:`inference.calibration.calibration_bands`);
the full 30-seed study (the defaults) is run before a release and its result kept in
``docs/validation.md``.

By default every fit runs to emcee convergence (the package default: > 50 tau, tau stable to
1 %), as ``fit-throw`` and ``track --fit`` do; ``--steps N`` fixes the chain length instead.
Split a long run over processes with ``--first-seed`` and merge the JSON summaries with
``--merge a.json b.json ...``.
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np

from dynamics import LITERATURE, REFERENCE_THROW
from inference import TrackData, fit
from inference.calibration import calibration_bands, coverage_summary, covers

NAMES = ("CL0", "CLa", "CD0", "CDa")
TRUTH = np.array([LITERATURE["seed"].as_dict()[n] for n in NAMES])


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seeds", type=int, default=30)
    ap.add_argument("--first-seed", type=int, default=0)
    ap.add_argument("--steps", type=int, default=None, help="fixed chain length (default: converge)")
    ap.add_argument("--max-steps", type=int, default=50_000)
    ap.add_argument("--walkers", type=int, default=32)
    ap.add_argument("--duration", type=float, default=2.5)
    ap.add_argument("--fps", type=float, default=120.0)
    ap.add_argument("--resolution", default="1280x720")
    ap.add_argument("--likelihood", nargs="+", default=["raw"], choices=["raw", "smoothed"])
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--scene", choices=["plain", "example"], default="plain",
                    help="plain: render_throw's defaults (2 DN noise, 2 ms exposure with motion "
                         "blur, no distractors, libx264 preset ultrafast); example: as the built-in "
                         "example (plus two walking people, preset slow)")
    ap.add_argument("--keep", default=None, help="keep renders and tracks under this folder")
    ap.add_argument("--reuse", action="store_true",
                    help="with --keep: reuse renders already there (same settings assumed)")
    ap.add_argument("--errors", choices=("refit", "track"), default="refit",
                    help="fit's error model (default refit; see inference.error_model)")
    ap.add_argument("--attitude", action="store_true",
                    help="fit the measured attitude too (the fit's --attitude; default: positions only)")
    ap.add_argument("--out", default=None, help="write the summary JSON here")
    ap.add_argument("--merge", nargs="+", default=None, help="merge per-seed records of earlier runs")
    ap.add_argument("--check", action="store_true",
                    help="exit 1 unless every chain converged and the pooled 68 %% / 95 %% coverage "
                         "and z RMS are inside their bands "
                         "(inference.calibration.calibration_bands; what CI runs)")
    args = ap.parse_args(argv)
    if args.merge:
        records = [r for f in args.merge for r in json.loads(Path(f).read_text())["records"]]
        return report(records, args.likelihood, {"merged": args.merge}, args.out, check=args.check)
    try:
        from synthetic_video import render_throw, stereo_rig
        from tracking import track
    except ImportError as exc:       # the rendering / tracking layers are optional here
        print(f"error: footage calibration needs synthetic_video and tracking ({exc})", file=sys.stderr)
        return 2
    w, h = (int(v) for v in args.resolution.lower().split("x"))
    root = Path(args.keep) if args.keep else Path(tempfile.mkdtemp(prefix="calib_footage_"))
    records: list[dict] = []
    t0 = time.perf_counter()
    try:
        for k in range(args.seeds):
            seed = args.first_seed + k
            look = {} if args.scene == "plain" else {"distractors": 2, "preset": "slow"}
            rig = stereo_rig(fps=args.fps, resolution=(w, h))
            folder = root / f"render_{seed}"
            if args.reuse and (folder / "truth.csv").is_file():
                rig_path = folder / "rig.json"
            else:
                rig_path = render_throw(REFERENCE_THROW, rig, folder, duration=args.duration,
                                        seed=seed, overwrite=True, write_rrd=False, **look).rig
            tr = track(rig=rig_path, out=root / f"track_{seed}", overwrite=True, recording=False)
            data = TrackData.from_track(tr)
            for which in args.likelihood:
                t1 = time.perf_counter()
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore", RuntimeWarning)
                    post = fit(data, likelihood=which, steps=args.steps, max_steps=args.max_steps,
                               walkers=args.walkers, seed=seed, threads=args.threads,
                               errors=args.errors, progress=False,
                               attitude=args.attitude)
                rec = {"seed": seed, "likelihood": which,
                       "hits": {lvl: v.tolist() for lvl, v in
                                zip(("68", "95"), covers(post.samples[:, :4], TRUTH), strict=True)},
                       "z": ((post.mean[:4] - TRUTH) / post.std[:4]).tolist(),
                       "std": post.std[:4].tolist(), "converged": post.converged,
                       "error_model": post.settings.get("error_model"),
                       "warnings": [w["code"] for w in post.warnings],
                       "residual_tests": post.checks,
                       "steps": post.chain.steps, "tau_max": float(np.max(post.tau)),
                       "fit_seconds": time.perf_counter() - t1}
                records.append(rec)
                if args.out:     # keep what is done if a later seed fails
                    Path(args.out).write_text(json.dumps({"records": records}, indent=2))
                print(f"seed {seed} {which}: z = {np.array2string(np.array(rec['z']), precision=2)} "
                      f"steps {rec['steps']} converged {rec['converged']} "
                      f"({rec['fit_seconds']:.0f} s)", file=sys.stderr, flush=True)
    finally:
        if not args.keep:
            shutil.rmtree(root, ignore_errors=True)
    return report(records, args.likelihood,
                  {"settings": vars(args), "seconds": time.perf_counter() - t0}, args.out,
                  check=args.check)


def report(records: list[dict], likelihoods: list[str], head: dict, out: str | None, *,
           check: bool = False) -> int:
    """Print and (optionally) write the coverage of the per-seed records; with ``check``,
    return 1 when a chain did not converge, or a pooled coverage or the pooled z RMS is outside
    :func:`inference.calibration.calibration_bands`."""
    failures: list[str] = []
    summary: dict[str, object] = dict(head)
    summary["records"] = records
    for which in likelihoods:
        rows = [r for r in records if r["likelihood"] == which]
        if not rows:
            continue
        hits = np.array([[r["hits"]["68"], r["hits"]["95"]] for r in rows], dtype=bool)
        cov = coverage_summary(hits, NAMES)
        z = np.array([r["z"] for r in rows])
        summary[which] = {"coverage": cov, "n": len(rows),
                          "converged": int(sum(r["converged"] for r in rows)),
                          "z_mean": dict(zip(NAMES, z.mean(0).tolist(), strict=True)),
                          "z_rms": dict(zip(NAMES, np.sqrt(np.mean(z**2, 0)).tolist(), strict=True))}
        print(f"[{which}] footage mode, {len(rows)} rendered seeds, "
              f"{summary[which]['converged']} converged")
        for lvl, row in cov.items():
            print(f"  {lvl} interval coverage: all {row['all']:.3f}  "
                  + "  ".join(f"{n} {row[n]:.2f}" for n in NAMES))
        print("  z rms: " + "  ".join(f"{n} {v:.2f}" for n, v in summary[which]["z_rms"].items()))
        if summary[which]["converged"] < len(rows):
            failures.append(f"[{which}] {len(rows) - summary[which]['converged']} chain(s) did "
                            "not converge")
        bands = calibration_bands(z.size)
        z_rms = float(np.sqrt(np.mean(z**2)))
        summary[which]["z_rms_pooled"] = z_rms
        summary[which]["bands"] = bands
        print(f"  pooled z rms {z_rms:.3f} (accepted {bands['z_rms'][0]:.2f}-{bands['z_rms'][1]:.2f})")
        for lvl in cov:
            lo, hi = bands[lvl]
            got = cov[lvl]["all"]
            if not lo <= got <= hi:
                failures.append(f"[{which}] pooled {lvl} coverage {got:.3f} outside {lo:.2f}-{hi:.2f}")
        lo, hi = bands["z_rms"]
        if not lo <= z_rms <= hi:
            failures.append(f"[{which}] pooled z rms {z_rms:.3f} outside {lo:.2f}-{hi:.2f}")
    if out:
        Path(out).write_text(json.dumps(summary, indent=2))
    if check and failures:
        print("calibration check failed: " + "; ".join(failures), file=sys.stderr)
        return 1
    if check:
        print("calibration check passed")
    return 0


if __name__ == "__main__":
    sys.exit(main())
