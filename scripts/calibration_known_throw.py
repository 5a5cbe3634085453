"""Calibration of the known-throw posterior over many noise seeds, raw vs smoothed likelihood.

For each seed: the thesis experiment (reference throw, ``seed`` coefficients, 3 s at 300 Hz,
5 cm iid Gaussian noise, thinned to 100 Hz), known initial state, free CL0 CLa CD0 CDa.

* ``raw``: the likelihood on the independent noisy samples with their true sigma.
* ``smoothed``: the same samples passed through a constant-acceleration Kalman filter + RTS
  smoother (white-jerk density chosen by maximum innovation likelihood, per axis), then the
  diagonal likelihood on the smoothed positions with the smoother's sigma - what a naive fit of
  ``track.csv`` does. The smoothed samples are correlated, so this overstates the information.

Prints the fraction of runs whose central 68 % / 95 % intervals contain the truth.

Usage: ``python scripts/calibration_known_throw.py [--seeds 30] [--steps 1500] [--walkers 16]
[--likelihood raw smoothed] [--out calibration.json]``
"""

from __future__ import annotations

import argparse
import json
import sys
import time
import warnings

import numpy as np
from scipy.optimize import minimize_scalar

from dynamics import REFERENCE_THROW
from inference import TrackData, fit
from inference.calibration import coverage_summary, covers
from inference.synthetic import synthetic_track

TRUTH = np.array([0.33, 1.9, 0.18, 0.69])
NAMES = ("CL0", "CLa", "CD0", "CDa")


def _ca_matrices(dt: float, q: float) -> tuple[np.ndarray, np.ndarray]:
    F = np.array([[1.0, dt, 0.5 * dt * dt], [0.0, 1.0, dt], [0.0, 0.0, 1.0]])
    Q = q * np.array([[dt**5 / 20, dt**4 / 8, dt**3 / 6],
                      [dt**4 / 8, dt**3 / 3, dt**2 / 2],
                      [dt**3 / 6, dt**2 / 2, dt]])
    return F, Q


def _kalman(t: np.ndarray, z: np.ndarray, r: float, q: float, smooth: bool):
    """1-D constant-acceleration Kalman filter (+ RTS); returns (-loglik, means, variances)."""
    n = t.shape[0]
    x = np.array([z[0], 0.0, 0.0])
    P = np.diag([r, 100.0, 1000.0])
    H = np.array([1.0, 0.0, 0.0])
    xs, Ps, xp, Pp, Fs = (np.empty((n, 3)), np.empty((n, 3, 3)), np.empty((n, 3)),
                          np.empty((n, 3, 3)), np.empty((n, 3, 3)))
    nll = 0.0
    for k in range(n):
        if k:
            F, Q = _ca_matrices(t[k] - t[k - 1], q)
            x, P = F @ x, F @ P @ F.T + Q
            Fs[k] = F
        xp[k], Pp[k] = x, P
        s = H @ P @ H + r
        y = z[k] - H @ x
        nll += 0.5 * (y * y / s + np.log(2 * np.pi * s))
        K = P @ H / s
        x = x + K * y
        P = P - np.outer(K, H @ P)
        xs[k], Ps[k] = x, P
    if not smooth:
        return nll, None, None
    for k in range(n - 2, -1, -1):
        C = Ps[k] @ Fs[k + 1].T @ np.linalg.inv(Pp[k + 1])
        xs[k] = xs[k] + C @ (xs[k + 1] - xp[k + 1])
        Ps[k] = Ps[k] + C @ (Ps[k + 1] - Pp[k + 1]) @ C.T
    return nll, xs[:, 0], Ps[:, 0, 0]


def smooth_track(d: TrackData) -> TrackData:
    """RTS-smoothed copy of an iid track (q per axis by maximum likelihood); raw kept attached."""
    pos, sig = np.empty_like(d.positions), np.empty_like(d.sigma)
    for ax in range(3):
        r = float(np.mean(d.sigma[:, ax] ** 2))
        res = minimize_scalar(lambda lq, ax=ax, r=r: _kalman(d.t, d.positions[:, ax], r, 10**lq, False)[0],
                              bounds=(-2.0, 7.0), method="bounded", options={"xatol": 0.05})
        _, m, v = _kalman(d.t, d.positions[:, ax], r, 10**res.x, True)
        pos[:, ax], sig[:, ax] = m, np.sqrt(v)
    return TrackData(t=d.t, positions=pos, sigma=sig, raw_t=d.t, raw_positions=d.positions,
                     raw_sigma=d.sigma)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seeds", type=int, default=30)
    ap.add_argument("--first-seed", type=int, default=1000)
    ap.add_argument("--steps", type=int, default=1500)
    ap.add_argument("--walkers", type=int, default=16)
    ap.add_argument("--likelihood", nargs="+", default=["raw", "smoothed"], choices=["raw", "smoothed"])
    ap.add_argument("--threads", type=int, default=1, help="numba threads (1 is best on a busy box)")
    ap.add_argument("--out", default=None, help="write the summary JSON here")
    args = ap.parse_args(argv)
    summary: dict[str, object] = {"settings": vars(args)}
    for which in args.likelihood:
        hits, zs, ratios = [], [], []
        t0 = time.perf_counter()
        for k in range(args.seeds):
            seed = args.first_seed + k
            d = synthetic_track(seed=seed)
            if which == "smoothed":
                d = smooth_track(d)
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", RuntimeWarning)
                post = fit(d, initial_state=REFERENCE_THROW, likelihood=which, walkers=args.walkers,
                           steps=args.steps, seed=seed, threads=args.threads, progress=False)
            hits.append(covers(post.samples, TRUTH))
            zs.append((post.mean - TRUTH) / post.std)
            ratios.append(post.std)
            print(f"{which} seed {seed}: z = {np.array2string(zs[-1], precision=2)}", file=sys.stderr)
        cov = coverage_summary(np.array(hits), NAMES)
        z = np.array(zs)
        z_rms = np.sqrt(np.mean(z**2, 0)).tolist()
        summary[which] = {"coverage": cov, "z_rms": dict(zip(NAMES, z_rms, strict=True)),
                          "mean_std": dict(zip(NAMES, np.mean(ratios, 0).tolist(), strict=True)),
                          "seconds": time.perf_counter() - t0}
        print(f"[{which}] {args.seeds} seeds, {args.walkers} walkers x {args.steps} steps "
              f"({time.perf_counter() - t0:.0f} s)")
        for lvl, row in cov.items():
            print(f"  {lvl} interval coverage: all {row['all']:.3f}  "
                  + "  ".join(f"{n} {row[n]:.2f}" for n in NAMES))
        print("  rms z = (mean - truth) / std: "
              + "  ".join(f"{n} {v:.2f}" for n, v in summary[which]["z_rms"].items()))
    if args.out:
        with open(args.out, "w") as fh:
            json.dump(summary, fh, indent=2)
    return 0


if __name__ == "__main__":
    sys.exit(main())
