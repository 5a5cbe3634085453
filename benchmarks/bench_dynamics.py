"""Speed of the compiled integrator (issue 2 targets), printed as a table; no assertions.

    python benchmarks/bench_dynamics.py [--quick]

Workload: the seed reference throw (``dynamics.REFERENCE_THROW``, ``seed`` coefficients),
3 s sampled at 300 Hz (901 samples), ground lowered to -100 m so the whole 3 s are
integrated. Accuracy is the max position difference against the scipy DOP853 reference
(rtol = atol = 1e-12) over all samples. Targets: <= 100 us per flight on one core at
<= 1e-6 m, >= 100x FrisPy 2.0.2 ``Disc().compute_trajectory()`` at its defaults, and
>= 20,000 flights/s in batch on 2 cores. Timings are the best of several repeats (the box
is shared), measured in this run.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numba  # noqa: E402
from scipy.integrate import solve_ivp  # noqa: E402

import dynamics as dy  # noqa: E402
from dynamics.integrator import DEFAULT_MAX_STEPS, integrate_batch, integrate_one  # noqa: E402
from dynamics.model import rhs_into  # noqa: E402
from dynamics.reference import integrate_reference  # noqa: E402

TIMES = np.arange(901) / 300.0
GROUND = -100.0
FRISPY_VENV = Path("/tmp/disctrack-bench-frispy-2.0.2")
FRISPY_SCRIPT = textwrap.dedent("""
    import time
    from frispy.disc import Disc
    d = Disc()
    d.compute_trajectory()
    wall = cpu = float("inf")
    for _ in range({repeats}):
        t0, c0 = time.perf_counter(), time.process_time()
        for _ in range({calls}):
            d.compute_trajectory()
        wall = min(wall, (time.perf_counter() - t0) / {calls})
        cpu = min(cpu, (time.process_time() - c0) / {calls})
    print(wall, cpu)
""")


def best_time(fn, *, calls: int, repeats: int) -> tuple[float, float]:
    """Best (over repeats) mean (wall, process CPU) seconds per call.

    On a shared, oversubscribed box wall time includes waiting for a core; process CPU time
    (all threads) does not, so both are printed.
    """
    fn()
    wall = cpu = float("inf")
    for _ in range(repeats):
        t0, c0 = time.perf_counter(), time.process_time()
        for _ in range(calls):
            fn()
        wall = min(wall, (time.perf_counter() - t0) / calls)
        cpu = min(cpu, (time.process_time() - c0) / calls)
    return wall, cpu


def frispy_time(repeats: int, calls: int) -> tuple[tuple[float, float] | None, str]:
    """(wall, CPU) s per FrisPy 2.0.2 default trajectory, in a throwaway venv (or None, why)."""
    py = FRISPY_VENV / "bin" / "python"
    try:
        if not py.exists():
            subprocess.run([sys.executable, "-m", "venv", str(FRISPY_VENV)], check=True,
                           capture_output=True, timeout=300)
        if subprocess.run([str(py), "-c", "import frispy.disc"], capture_output=True,
                          timeout=120).returncode != 0:
            subprocess.run([str(py), "-m", "pip", "install", "-q", "frispy==2.0.2"], check=True,
                           capture_output=True, timeout=600)
        out = subprocess.run([str(py), "-c", FRISPY_SCRIPT.format(repeats=repeats, calls=calls)],
                             check=True, capture_output=True, text=True, timeout=600)
        wall, cpu = (float(v) for v in out.stdout.strip().splitlines()[-1].split())
        return (wall, cpu), ""
    except (OSError, subprocess.SubprocessError, ValueError) as exc:
        msg = getattr(exc, "stderr", b"") or str(exc)
        if isinstance(msg, bytes):
            msg = msg.decode(errors="replace")
        return None, " ".join(str(msg).split())[-200:]


def rhs_calls_for(method: str, s0, coef, disc, ref, target=1e-6) -> tuple[int, float, float]:
    """scipy: loosest rtol (atol = rtol / 10) reaching `target`; returns (nfev, rtol, error)."""
    buf = np.empty(12)

    def f(_t, y):
        rhs_into(y, coef, disc, buf)
        return buf.copy()

    for rtol in (1e-3, 3e-4, 1e-4, 3e-5, 1e-5, 3e-6, 1e-6, 3e-7, 1e-7):
        sol = solve_ivp(f, (0, TIMES[-1]), s0, method=method, rtol=rtol, atol=rtol / 10,
                        dense_output=True)
        err = np.abs(sol.sol(TIMES)[:3].T - ref[:, :3]).max()
        if err <= target:
            return sol.nfev, rtol, err
    return -1, float("nan"), float("nan")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer repeats")
    args = ap.parse_args()
    reps = 3 if args.quick else 5

    s0 = dy.REFERENCE_THROW.to_array()
    coef = dy.LITERATURE["seed"].to_array()
    disc = dy.DEFAULT_DISC.to_array()
    print(f"disctrack dynamics benchmark | numba {numba.__version__} | "
          f"{numba.config.NUMBA_NUM_THREADS} threads | {os.cpu_count()} cpus")
    print("workload: REFERENCE_THROW, seed set, 3 s at 300 Hz (901 samples), ground -100 m\n")

    t0 = time.perf_counter()
    integrate_one(s0, TIMES, coef, disc, GROUND, 1e-6, 1e-7, DEFAULT_MAX_STEPS)
    integrate_batch(s0[None], TIMES, coef[None], disc, GROUND, 1e-6, 1e-7, DEFAULT_MAX_STEPS)
    print(f"compile / cache load: {time.perf_counter() - t0:.2f} s")

    ref_states = integrate_reference(s0, TIMES, coef, disc, ground=GROUND)[0]
    t_ref = best_time(lambda: integrate_reference(s0, TIMES, coef, disc, ground=GROUND),
                      calls=1, repeats=2 if args.quick else 3)

    rows = []  # (rtol, atol, error m, wall us, cpu us)
    for rtol, atol in [(1e-3, 1e-4), (5e-4, 5e-5), (3e-4, 3e-5), (1e-4, 1e-5), (1e-5, 1e-6), (1e-6, 1e-6),
                       (dy.DEFAULT_RTOL, dy.DEFAULT_ATOL), (1e-8, 1e-9)]:
        def run(rtol=rtol, atol=atol):
            return integrate_one(s0, TIMES, coef, disc, GROUND, rtol, atol, DEFAULT_MAX_STEPS)
        states = run()[1]
        err = np.abs(states[:, :3] - ref_states[:, :3]).max()
        wall, cpu = best_time(run, calls=200, repeats=reps)
        rows.append((rtol, atol, err, wall * 1e6, cpu * 1e6))

    print("\nsingle flight, one thread (integrate_one kernel)")
    print(f"{'rtol':>8} {'atol':>8} {'max |dx| vs ref (m)':>20} {'wall us':>9} {'CPU us':>9}  note")
    for rtol, atol, err, wall, cpu in rows:
        note = "default" if (rtol, atol) == (dy.DEFAULT_RTOL, dy.DEFAULT_ATOL) else ""
        note += " (> 1e-6 m)" if err > 1e-6 else ""
        print(f"{rtol:8.0e} {atol:8.0e} {err:20.2e} {wall:9.1f} {cpu:9.1f}  {note}")
    best = min((r for r in rows if r[2] <= 1e-6), key=lambda r: r[4])
    default = next(r for r in rows if (r[0], r[1]) == (dy.DEFAULT_RTOL, dy.DEFAULT_ATOL))
    sim_wall, sim_cpu = best_time(lambda: dy.simulate(dy.REFERENCE_THROW, TIMES, ground=GROUND),
                                  calls=100, repeats=reps)

    # Batch throughput on all cores: steady state of a warm process (numba's thread pool
    # started and the kernels' pages hot: a few untimed calls first), best of the repeats of
    # three back-to-back calls, as a fitting loop calls it.
    n = 2000
    rng = np.random.default_rng(0)
    S = np.repeat(s0[None], n, axis=0)
    S[:, 3] += rng.uniform(-1.0, 1.0, n)
    S[:, 11] += rng.uniform(-5.0, 5.0, n)
    C = np.repeat(coef[None], n, axis=0) * rng.uniform(0.95, 1.05, (n, coef.size))
    threads = numba.get_num_threads()
    batch = {}
    for label, (rtol, atol) in [("fastest", best[:2]),
                                ("default", (dy.DEFAULT_RTOL, dy.DEFAULT_ATOL))]:
        def run_batch(rtol=rtol, atol=atol):
            return integrate_batch(S, TIMES, C, disc, GROUND, rtol, atol, DEFAULT_MAX_STEPS)
        for _ in range(3):
            run_batch()
        wall, cpu = best_time(run_batch, calls=3, repeats=reps)
        # CPU-based: flights per second if the threads had the cores to themselves.
        batch[label] = (rtol, atol, n / wall, n * threads / cpu)

    print(f"\nbatch (integrate_batch, prange over {n} flights x 901 samples, {threads} threads)")
    print(f"{'setting':>8} {'rtol':>8} {'atol':>8} {'flights/s wall':>15} {'flights/s CPU':>14}")
    for label, (rtol, atol, fw, fc) in batch.items():
        print(f"{label:>8} {rtol:8.0e} {atol:8.0e} {fw:15,.0f} {fc:14,.0f}")

    fr, why = frispy_time(repeats=reps, calls=20)

    # Method choice: RHS calls scipy needs to reach <= 1e-6 m on this flight.
    nf5 = rhs_calls_for("RK45", s0, coef, disc, ref_states)
    nf8 = rhs_calls_for("DOP853", s0, coef, disc, ref_states)

    w, c = t_ref[0] * 1e6, t_ref[1] * 1e6
    print("\nsummary (wall / CPU)")
    print(f"  scipy DOP853 reference (rtol=atol=1e-12): {w:10.0f} / {c:10.0f} us/flight")
    print(f"  compiled, fastest <= 1e-6 m (rtol {best[0]:.0e}, atol {best[1]:.0e}, error "
          f"{best[2]:.1e} m): {best[3]:7.1f} / {best[4]:7.1f} us/flight   target <= 100 us")
    print(f"  compiled, default tolerances (rtol {default[0]:.0e}, atol {default[1]:.0e}, error "
          f"{default[2]:.1e} m): {default[3]:7.1f} / {default[4]:7.1f} us/flight")
    print(f"  dynamics.simulate() incl. validation + Trajectory, default: "
          f"{sim_wall * 1e6:7.1f} / {sim_cpu * 1e6:7.1f} us/flight")
    print(f"  speed-up vs scipy reference: {w / best[3]:6.0f}x / {c / best[4]:6.0f}x (fastest), "
          f"{w / default[3]:6.0f}x / {c / default[4]:6.0f}x (default)")
    if fr is None:
        print(f"  FrisPy 2.0.2 Disc().compute_trajectory(): n/a ({why})")
        print("  speed-up vs FrisPy: n/a")
    else:
        fw, fc = fr[0] * 1e6, fr[1] * 1e6
        print(f"  FrisPy 2.0.2 Disc().compute_trajectory() at its defaults: "
              f"{fw:8.0f} / {fc:8.0f} us/flight")
        print(f"  speed-up vs FrisPy: {fw / best[3]:6.1f}x / {fc / best[4]:6.1f}x (fastest), "
              f"{fw / default[3]:6.1f}x / {fc / default[4]:6.1f}x (default)   target >= 100x")
    print(f"  batch throughput: {batch['fastest'][2]:,.0f} / {batch['fastest'][3]:,.0f} "
          f"flights/s (fastest), {batch['default'][2]:,.0f} / {batch['default'][3]:,.0f} "
          f"flights/s (default)   target >= 20,000")
    print(f"  method choice, scipy RHS calls to reach <= 1e-6 m here: RK45 {nf5[0]} "
          f"(rtol {nf5[1]:.0e}, err {nf5[2]:.1e}), DOP853 {nf8[0]} "
          f"(rtol {nf8[1]:.0e}, err {nf8[2]:.1e})")
    print(f"  load average during the run: {', '.join(f'{v:.1f}' for v in os.getloadavg())} "
          f"on {os.cpu_count()} cpus")


if __name__ == "__main__":
    main()
