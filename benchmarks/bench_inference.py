"""Speed of the posterior sampler: the thesis-sized run against the scipy reference integrator.

Thesis-sized run: the seed experiment (100 Hz track of 3 s, known throw), 4 free parameters,
32 walkers x 20,000 steps with the compiled batch integrator (target <= 60 s on 2 cores).
Baseline, measured in the same run: the same posterior with every flight integrated by the
scipy reference (DOP853, rtol = atol = 1e-12), a short run extrapolated to 20,000 steps.
Prints wall times, likelihood evaluations per second and the ratio; no assertions.

Also the temporal whitening of the correlated raw likelihood (footage fits: one call per batch of
walkers, ~300 samples x 3 coordinates): the compiled O(m) Kalman recursion of
:class:`inference.TemporalWhitener` against a dense Cholesky triangular solve of the same
correlation matrix (the baseline; both give the same innovations).

Usage: ``python benchmarks/bench_inference.py [--steps 20000] [--ref-steps 5] [--threads N]``
"""

from __future__ import annotations

import argparse
import sys
import time
import warnings

import numpy as np
from scipy.linalg import solve_triangular

from dynamics import REFERENCE_THROW, BatchResult, resolve_disc, validate_times
from dynamics.reference import integrate_reference
from dynamics.state import N_STATE
from inference import (
    ErrorCorrelation,
    TemporalWhitener,
    build_posterior,
    initial_ball,
    optimize,
    run_sampler,
    starting_points,
)
from inference.fitting import numba_threads
from inference.synthetic import synthetic_track


def reference_batch(initial_states, times, *, coefficients, disc=None, ground=0.0, **_):
    """``simulate_batch`` with every flight integrated by the scipy reference (the baseline)."""
    t = validate_times(times)
    s0 = np.atleast_2d(initial_states)
    c = np.atleast_2d(coefficients)
    n, T = s0.shape[0], t.shape[0]
    dvec = resolve_disc(disc).to_array()
    out = np.full((n, T, N_STATE), np.nan)
    n_valid = np.zeros(n, dtype=np.int64)
    landed = np.zeros(n, dtype=bool)
    t_land = np.full(n, np.nan)
    s_land = np.full((n, N_STATE), np.nan)
    ok = np.zeros(n, dtype=bool)
    for i in range(n):
        try:
            st, ld, tl, sl = integrate_reference(s0[i], t, c[i], dvec, ground=float(ground))
        except (ValueError, RuntimeError):
            continue
        k = st.shape[0]
        out[i, :k] = st
        n_valid[i], landed[i], t_land[i], s_land[i], ok[i] = k, ld, tl, sl, True
    return BatchResult(out, n_valid, landed, t_land, s_land, ok)


def timed_run(logpost, p0, steps: int, seed: int) -> tuple[float, int]:
    n0 = logpost.n_evaluations
    t0 = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        run_sampler(logpost, p0, seed=seed, steps=steps, progress=False)
    return time.perf_counter() - t0, logpost.n_evaluations - n0


def whitening_speed(*, samples: int = 300, batch: int = 16, repeats: int = 200) -> None:
    """Print the compiled whitening's time per call against a dense triangular solve."""
    rng = np.random.default_rng(0)
    t = np.cumsum(rng.uniform(0.7, 1.3, samples)) / 120.0
    corr = ErrorCorrelation(0.6, 0.022)
    w = TemporalWhitener(t, corr)
    chol = np.linalg.cholesky(corr.matrix(t))
    e = rng.standard_normal((batch, samples, 3))
    cols = np.ascontiguousarray(e.transpose(1, 0, 2).reshape(samples, -1))
    fast, dense = w.whiten(e), solve_triangular(chol, cols, lower=True)  # warm-up (JIT)
    err = np.max(np.abs(fast.transpose(1, 0, 2).reshape(samples, -1) - dense))
    t0 = time.perf_counter()
    for _ in range(repeats):
        w.whiten(e)
    t1 = time.perf_counter()
    for _ in range(repeats):
        solve_triangular(chol, cols, lower=True)
    t2 = time.perf_counter()
    fast_ms, dense_ms = (t1 - t0) / repeats * 1e3, (t2 - t1) / repeats * 1e3
    print(f"temporal whitening, {batch} walkers x {samples} samples x 3 (max difference {err:.1e}):")
    print(f"  compiled recursion  : {fast_ms:8.3f} ms per call")
    print(f"  dense Cholesky solve: {dense_ms:8.3f} ms per call (baseline)")
    print(f"  speed-up recursion / dense: {dense_ms / fast_ms:.1f}x")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--steps", type=int, default=20_000)
    ap.add_argument("--walkers", type=int, default=32)
    ap.add_argument("--ref-steps", type=int, default=5)
    ap.add_argument("--threads", type=int, default=None, help="numba threads (default: numba's)")
    args = ap.parse_args(argv)

    data = synthetic_track(seed=0)
    logpost, *_ = build_posterior(data, initial_state=REFERENCE_THROW)
    with numba_threads(args.threads):
        opt = optimize(logpost, starting_points(logpost, start=None, centre=None))
        p0 = initial_ball(logpost, opt.x, opt.cov, args.walkers, rng=np.random.default_rng(0))
        timed_run(logpost, p0, 5, 0)                                  # warm-up (JIT, caches)
        wall, n_eval = timed_run(logpost, p0, args.steps, 0)
    rate = n_eval / wall
    print(f"thesis-sized run: 4 free, {args.walkers} walkers x {args.steps} steps, "
          f"{len(data)} samples x 3 coordinates")
    print(f"  compiled integrator : {wall:8.1f} s   {n_eval} evaluations   {rate:10.0f} evaluations/s"
          f"   (target <= 60 s)")

    logpost.likelihood.simulator = reference_batch
    ref_wall, ref_eval = timed_run(logpost, p0, args.ref_steps, 0)
    ref_rate = ref_eval / ref_wall
    ref_full = ref_wall * args.steps / args.ref_steps
    print(f"  scipy reference     : {ref_wall:8.1f} s for {args.ref_steps} steps "
          f"({ref_eval} evaluations, {ref_rate:.0f} evaluations/s) -> {ref_full:.0f} s "
          f"extrapolated to {args.steps} steps")
    print(f"  speed-up compiled / reference: {rate / ref_rate:.0f}x")
    whitening_speed()
    return 0


if __name__ == "__main__":
    sys.exit(main())
