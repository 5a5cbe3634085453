"""Known-throw calibration on tracks from rendered video: render -> track -> fit, many seeds.

For each render seed the reference throw (``seed`` coefficients) is filmed with the stereo rig
(:func:`synthetic_video.stereo_rig`, sensor noise, blur, scene texture seeded), tracked with
:func:`tracking.track` and fitted in **known-throw** mode (the initial state is the truth at
t = 0 s, so sampler convergence is not at stake) with the ``raw`` likelihood, free CL0 CLa CD0
CDa. Printed:

* per coefficient: mean and std of ``z = (posterior mean - truth) / posterior std`` over the
  seeds, the fraction with ``|z| < 1`` and ``|z| < 2``, and the mean posterior std;
* the raw 3D residuals against the truth (:func:`dynamics.simulate` at the raw times),
  normalised per axis by the raw sigma: mean, std and lag-1..5 autocorrelation (pooled);
* timestamps: the largest difference between the raw times and the render's frame times
  (``truth.csv``), and the time offset ``dt`` that best explains the residuals
  (``r ~ -v dt``, weighted least squares), in ms and in units of its own standard error.

With ``--compare before.json`` (a previous ``--out``) the ratio of the mean posterior std to the
earlier run is printed too. Deterministic for given arguments. Slow (a render, a track and a
fit per seed). Usage:
``python scripts/calibration_footage_known.py [--seeds 12] [--steps 1500] [--resolution 960x540]
[--keep DIR] [--out summary.json] [--compare before.json]``
"""

from __future__ import annotations

import argparse
import csv
import json
import shutil
import sys
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np

from dynamics import LITERATURE, REFERENCE_THROW, simulate
from inference import TrackData, fit

NAMES = ("CL0", "CLa", "CD0", "CDa")
TRUTH = np.array([LITERATURE["seed"].as_dict()[n] for n in NAMES])
LAGS = (1, 2, 3, 4, 5)


def autocorr(x: np.ndarray, lag: int) -> float:
    """Lag-``lag`` sample autocorrelation of a series (its own mean removed)."""
    x = x - x.mean()
    return float(np.sum(x[lag:] * x[:-lag]) / np.sum(x * x))


def frame_times(truth_csv: Path) -> np.ndarray:
    """Sorted unique frame times (s) of ``truth.csv``."""
    with truth_csv.open(newline="") as fh:
        return np.unique([float(r["t"]) for r in csv.DictReader(fh)])


def render_and_track(seed: int, root: Path, *, fps: float, size: tuple[int, int], duration: float):
    from synthetic_video import render_throw, stereo_rig
    from tracking import track

    rig = stereo_rig(fps=fps, resolution=size)
    rdir = root / f"render_{seed}"
    if not (rdir / "truth.csv").is_file():
        render_throw(REFERENCE_THROW, rig, rdir, duration=duration, seed=seed, overwrite=True,
                     write_rrd=False)
    tr = track(rig=rdir / "rig.json", out=root / f"track_{seed}", overwrite=True, recording=False)
    return tr, rdir


def residual_stats(tr, rdir: Path) -> dict:
    """Normalised raw residuals vs the truth and the timestamp checks of one track."""
    rt, rp, rs = tr.raw_t, tr.raw_positions, tr.raw_sigma
    traj = simulate(REFERENCE_THROW, rt, coefficients="seed", rtol=1e-10, atol=1e-10)
    truth = traj.positions
    vel = traj.states[:, 3:6]
    t_land = traj.landing_time if traj.landed else np.inf
    keep = np.all(np.isfinite(truth), axis=1) & (rt <= t_land)
    r = (rp - truth)[keep]
    s, v = rs[keep], vel[keep]
    # time offset: r = -v dt + noise, weighted least squares on the three axes
    a = (-v / s).ravel()
    b = (r / s).ravel()
    dt = float(a @ b / (a @ a))
    dt_se = float(1.0 / np.sqrt(a @ a))
    ft = frame_times(rdir / "truth.csv")
    nearest = np.abs(rt[:, None] - ft[None, :]).min(axis=1)
    return {"z": r / s, "dt": dt, "dt_se": dt_se, "t_mismatch": float(nearest.max())}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seeds", type=int, default=12)
    ap.add_argument("--first-seed", type=int, default=0)
    ap.add_argument("--steps", type=int, default=1500)
    ap.add_argument("--walkers", type=int, default=32)
    ap.add_argument("--duration", type=float, default=2.3)
    ap.add_argument("--fps", type=float, default=120.0)
    ap.add_argument("--resolution", default="960x540")
    ap.add_argument("--keep", default=None, help="keep (and reuse) renders and tracks under this folder")
    ap.add_argument("--out", default=None, help="write the summary JSON here")
    ap.add_argument("--compare", default=None, help="a previous --out JSON: print the sigma ratio")
    args = ap.parse_args(argv)
    w, h = (int(v) for v in args.resolution.lower().split("x"))
    root = Path(args.keep) if args.keep else Path(tempfile.mkdtemp(prefix="calib_known_"))
    root.mkdir(parents=True, exist_ok=True)
    z, sd, resid, offsets, noise = [], [], [], [], []
    t_start = time.perf_counter()
    try:
        for k in range(args.seeds):
            seed = args.first_seed + k
            tr, rdir = render_and_track(seed, root, fps=args.fps, size=(w, h), duration=args.duration)
            st = residual_stats(tr, rdir)
            resid.append(st["z"])
            offsets.append((st["dt"], st["dt_se"], st["t_mismatch"]))
            noise.append(tr.summary["noise"])
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", RuntimeWarning)
                post = fit(TrackData.from_track(tr), initial_state=REFERENCE_THROW, t0=0.0,
                           likelihood="raw", steps=args.steps, walkers=args.walkers, seed=seed,
                           threads=1, progress=False)
            z.append((post.mean[:4] - TRUTH) / post.std[:4])
            sd.append(post.std[:4])
            print(f"seed {seed}: z = {np.array2string(z[-1], precision=2)}  "
                  f"({time.perf_counter() - t_start:.0f} s)", file=sys.stderr)
    finally:
        if not args.keep:
            shutil.rmtree(root, ignore_errors=True)
    z, sd = np.array(z), np.array(sd)
    n = len(z)
    print(f"known-throw fits of rendered stereo footage: {n} seeds, {w}x{h} @ {args.fps:g} fps, "
          f"{args.walkers} walkers x {args.steps} steps, likelihood raw")
    print(f"{'param':6s} {'mean z':>8s} {'std z':>7s} {'|z|<1':>6s} {'|z|<2':>6s} {'mean sigma':>11s}")
    for j, name in enumerate(NAMES):
        print(f"{name:6s} {z[:, j].mean():8.2f} {z[:, j].std(ddof=1):7.2f} "
              f"{np.mean(np.abs(z[:, j]) < 1):6.2f} {np.mean(np.abs(z[:, j]) < 2):6.2f} "
              f"{sd[:, j].mean():11.4g}")
    print(f"{'all':6s} {z.mean():8.2f} {z.std(ddof=1):7.2f} {np.mean(np.abs(z) < 1):6.2f} "
          f"{np.mean(np.abs(z) < 2):6.2f}")
    ratio = None
    if args.compare:
        prev = json.loads(Path(args.compare).read_text())
        ratio = (sd.mean(0) / np.array(prev["mean_sigma"])).tolist()
        print("sigma ratio vs " + args.compare + ": "
              + "  ".join(f"{nm} {r:.2f}" for nm, r in zip(NAMES, ratio, strict=True)))
    allz = np.vstack(resid)
    print("raw 3D residuals vs truth, (raw - truth) / raw_sigma, pooled over seeds:")
    print(f"{'axis':5s} {'mean':>6s} {'std':>6s} " + " ".join(f"{'r' + str(g):>6s}" for g in LAGS))
    acf = {}
    for j, ax in enumerate("xyz"):
        rho = [float(np.mean([autocorr(e[:, j], g) for e in resid])) for g in LAGS]
        acf[ax] = rho
        print(f"{ax:5s} {allz[:, j].mean():6.2f} {allz[:, j].std():6.2f} "
              + " ".join(f"{x:6.2f}" for x in rho))
    off = np.array(offsets)
    print(f"timestamps: max |raw_t - frame time| = {off[:, 2].max():.2e} s; residual time offset "
          f"dt = {1e3 * off[:, 0].mean():+.3f} ms (mean over seeds; typical |dt|/se = "
          f"{np.median(np.abs(off[:, 0] / off[:, 1])):.1f})")
    nz = {k: float(np.mean([nn[k] for nn in noise])) for k in ("sigma_px", "sigma_bias_px", "tau_s")}
    print("tracker noise model (mean): " + "  ".join(f"{k} {v:.4g}" for k, v in nz.items()))
    if args.out:
        Path(args.out).write_text(json.dumps({
            "settings": vars(args), "seconds": time.perf_counter() - t_start, "z": z.tolist(),
            "mean_sigma": sd.mean(0).tolist(), "sigma_ratio": ratio, "residual_acf": acf,
            "residual_std": allz.std(0).tolist(), "time_offsets": off.tolist(), "noise": nz}, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
