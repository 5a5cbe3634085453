"""Footage-mode calibration on tracks from rendered video: render -> track -> fit, many seeds.

For each seed the reference throw (``seed`` coefficients) is filmed with the standard stereo rig
(:func:`synthetic_video.render_throw`, sensor noise and scene texture seeded), tracked with
:func:`tracking.track`, and fitted in footage mode (initial state unknown) with the ``raw`` and/or
``smoothed`` likelihood. Prints the fraction of runs whose central 68 % / 95 % intervals of
CL0 CLa CD0 CDa contain the truth (calibrated: about 0.68 / 0.95).

Slow (a render and a track per seed). Usage:
``python scripts/calibration_footage.py [--seeds 30] [--steps 4000] [--fps 120]
[--resolution 1280x720] [--likelihood raw smoothed] [--keep DIR] [--out summary.json]``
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
from inference.calibration import coverage_summary, covers

NAMES = ("CL0", "CLa", "CD0", "CDa")
TRUTH = np.array([LITERATURE["seed"].as_dict()[n] for n in NAMES])


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seeds", type=int, default=30)
    ap.add_argument("--first-seed", type=int, default=0)
    ap.add_argument("--steps", type=int, default=4000)
    ap.add_argument("--walkers", type=int, default=32)
    ap.add_argument("--duration", type=float, default=2.5)
    ap.add_argument("--fps", type=float, default=120.0)
    ap.add_argument("--resolution", default="1280x720")
    ap.add_argument("--likelihood", nargs="+", default=["raw", "smoothed"], choices=["raw", "smoothed"])
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--keep", default=None, help="keep renders and tracks under this folder")
    ap.add_argument("--out", default=None, help="write the summary JSON here")
    args = ap.parse_args(argv)
    try:
        from synthetic_video import render_throw, stereo_rig
        from tracking import track
    except ImportError as exc:       # the rendering / tracking layers are optional here
        print(f"error: footage calibration needs synthetic_video and tracking ({exc})", file=sys.stderr)
        return 2
    w, h = (int(v) for v in args.resolution.lower().split("x"))
    root = Path(args.keep) if args.keep else Path(tempfile.mkdtemp(prefix="calib_footage_"))
    hits: dict[str, list[np.ndarray]] = {k: [] for k in args.likelihood}
    zs: dict[str, list[np.ndarray]] = {k: [] for k in args.likelihood}
    t0 = time.perf_counter()
    try:
        for k in range(args.seeds):
            seed = args.first_seed + k
            rig = stereo_rig(fps=args.fps, resolution=(w, h))
            res = render_throw(REFERENCE_THROW, rig, root / f"render_{seed}", duration=args.duration,
                               seed=seed, overwrite=True, write_rrd=False)
            tr = track(rig=res.rig, out=root / f"track_{seed}", overwrite=True, recording=False)
            data = TrackData.from_track(tr)
            for which in args.likelihood:
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore", RuntimeWarning)
                    post = fit(data, likelihood=which, steps=args.steps, walkers=args.walkers,
                               seed=seed, threads=args.threads, progress=False)
                hits[which].append(covers(post.samples[:, :4], TRUTH))
                zs[which].append((post.mean[:4] - TRUTH) / post.std[:4])
                print(f"seed {seed} {which}: z = {np.array2string(zs[which][-1], precision=2)}",
                      file=sys.stderr)
    finally:
        if not args.keep:
            shutil.rmtree(root, ignore_errors=True)
    summary: dict[str, object] = {"settings": vars(args), "seconds": time.perf_counter() - t0}
    for which in args.likelihood:
        cov = coverage_summary(np.array(hits[which]), NAMES)
        z = np.array(zs[which])
        summary[which] = {"coverage": cov,
                          "z_rms": dict(zip(NAMES, np.sqrt(np.mean(z**2, 0)).tolist(), strict=True))}
        print(f"[{which}] footage mode, {len(z)} rendered seeds")
        for lvl, row in cov.items():
            print(f"  {lvl} interval coverage: all {row['all']:.3f}  "
                  + "  ".join(f"{n} {row[n]:.2f}" for n in NAMES))
    if args.out:
        Path(args.out).write_text(json.dumps(summary, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
