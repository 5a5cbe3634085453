"""Camera-sweep speed (prints; no asserts).

1. Direct mode, the thesis sweep: 11 frame rates x 4 free parameters x 1 replica, 5 cm, known
   throw, the default chain (32 walkers x 2000 steps), on ``--workers`` local processes.
   Target: <= 5 minutes on this 2-core machine. Baseline measured in the same run: one
   serial run at 100 fps (same chain); the ratio sweep / (runs x baseline) shows what the pool
   gains over running the runs one by one.
2. Video mode: seconds per grid point split into render / track / fit (default stereo rig).

Usage: ``python benchmarks/bench_sweep.py [--workers 2] [--skip-video] [--video-fps 60 30]``
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

from synthetic_video.sweep import (
    THESIS_FPS,
    CameraSetup,
    SweepConfig,
    execute_run,
    expand,
    format_table,
    read_rows,
    run_sweep,
)


def bench_direct(workers: int, out: Path) -> None:
    cfg = SweepConfig(fps=THESIS_FPS, sigma_cm=(5.0,))
    base_spec = next(s for s in expand(cfg) if s.fps == 100.0)
    execute_run(base_spec)  # warm the compiled integrator's cache in this process
    t0 = time.perf_counter()
    execute_run(base_spec)
    baseline = time.perf_counter() - t0
    t0 = time.perf_counter()
    res = run_sweep(cfg, out / "direct", workers=workers, progress=True)
    wall = time.perf_counter() - t0
    rows = read_rows(out / "direct" / "runs.csv")
    fit_total = sum(float(r["t_fit_s"]) for r in rows)
    print(f"\n[direct] thesis sweep: {len(rows)} runs ({len(THESIS_FPS)} fps x 4 free x 1 replica, "
          f"{cfg.walkers} walkers x {cfg.steps} steps), workers={workers}")
    print(f"[direct] wall time {wall:.1f} s (target <= 300 s: {wall / 300:.2f} of the budget); "
          f"sum of per-run fit times {fit_total:.1f} s")
    print(f"[direct] baseline: one serial run at 100 fps {baseline:.2f} s; "
          f"sweep / (runs x baseline) = {wall / (len(rows) * baseline):.2f}")
    print(format_table(res.summary))


def bench_video(fps: list[float], out: Path) -> None:
    cfg = SweepConfig(mode="video", fps=tuple(fps), sigma_cm=(), setups=(CameraSetup(rig="stereo"),),
                      free=("CL0", "CLa", "CD0", "CDa"), walkers=48, steps=1000)
    t0 = time.perf_counter()
    res = run_sweep(cfg, out / "video", workers=1, progress=True)
    wall = time.perf_counter() - t0
    print(f"\n[video] stereo rig, {len(fps)} grid points, wall {wall:.1f} s")
    print("[video] fps   status            frames  render_s  track_s  fit_s  rmse_mm  sigma_mm")
    for r in sorted(read_rows(out / "video" / "runs.csv"), key=lambda r: -float(r["fps"])):
        rm = float(r["track_rmse_m"]) * 1e3 if r["track_rmse_m"] not in ("", "nan") else float("nan")
        sg = float(r["track_sigma_m"]) * 1e3 if r["track_sigma_m"] not in ("", "nan") else float("nan")
        print(f"[video] {float(r['fps']):5g}  {r['status']:16s}  {r['n_frames']:>6s}  "
              f"{float(r['t_render_s']):8.1f}  {float(r['t_track_s']):7.1f}  {float(r['t_fit_s']):5.1f}  "
              f"{rm:7.1f}  {sg:8.1f}")
    print(format_table(res.summary))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--skip-direct", action="store_true")
    ap.add_argument("--skip-video", action="store_true")
    ap.add_argument("--video-fps", type=float, nargs="+", default=[60.0, 30.0])
    args = ap.parse_args()
    with tempfile.TemporaryDirectory(prefix="bench-sweep-") as tmp:
        if not args.skip_direct:
            bench_direct(args.workers, Path(tmp))
        if not args.skip_video:
            bench_video(args.video_fps, Path(tmp))


if __name__ == "__main__":
    main()
