"""Benchmark: ``track`` on 1080p H.264 footage vs. plain OpenCV decoding of the same file.

Prints (no assertions):

* frames/s of ``cv2.VideoCapture`` decode-only (the physical limit), of the tracking front end
  (PyAV threaded decode + background model + ROI detection + association, i.e. everything that
  touches frames), and of the whole ``tracking.track`` call (plus noise estimation, RTS
  smoothing and the outputs): as the first call of a fresh process (after the imports; it
  includes numba's one-off start-up, ~0.3 s, partly overlapped with the video reading by
  :mod:`tracking.warmup`) for the clip and one twice as long, and warm (best of 3 later calls
  in one process); the ratios against decode-only (target >= 0.6);
* the back end's stages on the clip's detections (smoother set-up, noise estimation with its
  count of compiled filter passes, smoothing with the raw points), wall time in this process
  (best of 3, after the calls above: without numba's start-up);
* peak memory (RSS, and tracemalloc peak of Python/numpy allocations) of the front end for a
  clip and one twice as long, each in a fresh process (it should not grow with clip length);
* the realistic ``field`` scene at 1080p (a thrower and two people moving in view, swaying
  trees, shake): the front end's frames/s against decode-only of the same file (target
  >= 0.5), its slowest stretch of 10 frames (target: never below 5 frames/s), and the most
  sub-pixel measurements made in one frame (bounded by the association's cap).

The machine running it is usually shared: the ratios are measured within one run, the
absolute frames/s are not comparable across runs.

Run: ``python benchmarks/bench_track.py [--seconds 1.0] [--keep DIR]``.
"""

from __future__ import annotations

import argparse
import json
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

CHILD = r"""
import json, resource, sys, tracemalloc
from tracking.detect_video import detect_video
from tracking.rig import load_rig
from dynamics import Disc
tracemalloc.start()
rig = load_rig(sys.argv[1])
ct, _ = detect_video(rig.video_path(rig[0]), name=rig[0].name, camera=rig[0],
                     diameter=Disc().diameter)
peak = tracemalloc.get_traced_memory()[1]
print(json.dumps({"frames": ct.frames_read, "detections": len(ct.detections),
                  "rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
                  "tracemalloc_mb": peak / 2**20}))
"""


FIRST = r"""
import json, sys, time
from tracking import track
t0 = time.perf_counter()
tr = track([], rig=sys.argv[1], out=sys.argv[2], overwrite=True, recording=False)
print(json.dumps({"frames": sum(tr.summary["frames_read"].values()),
                  "seconds": time.perf_counter() - t0}))
"""


def render(out: Path, seconds: float) -> Path:
    from dynamics import REFERENCE_THROW
    from synthetic_video import render_throw, single_rig

    if not (out / "rig.json").is_file():
        render_throw(REFERENCE_THROW, single_rig(), out, duration=seconds, noise=2.0, blur=True,
                     seed=0, write_rrd=False, overwrite=True)
    return out


def render_field(out: Path, seconds: float) -> Path:
    from dynamics import REFERENCE_THROW
    from synthetic_video import FieldScene, render_throw, stereo_rig

    if not (out / "rig.json").is_file():
        render_throw(REFERENCE_THROW, stereo_rig(resolution=(1920, 1080), height=1.2), out,
                     duration=seconds, scene="field", seed=8, write_rrd=False, overwrite=True,
                     field=FieldScene(hold=0.3, people=2))
    return out


def cpu_seconds() -> float:
    """CPU time of this process, all threads (user + system), s."""
    r = resource.getrusage(resource.RUSAGE_SELF)
    return r.ru_utime + r.ru_stime


def front_end_timed(rig_path: Path) -> dict[str, float]:
    """Front end of camera 0 with per-frame wall times: frames/s overall (wall and CPU) and
    over the slowest 10 consecutive frames, and the most measurements in a frame."""
    from dynamics import Disc
    from tracking.detect_video import detect_video
    from tracking.rig import load_rig

    rig = load_rig(rig_path)
    stamps: list[float] = []
    c0, t0 = cpu_seconds(), time.perf_counter()
    ct, _ = detect_video(rig.video_path(rig[0]), name=rig[0].name, camera=rig[0],
                         diameter=Disc().diameter, on_frame=lambda _k: stamps.append(time.perf_counter()))
    total, cpu = time.perf_counter() - t0, cpu_seconds() - c0
    dt = np.diff(np.concatenate([[t0], stamps]))
    worst = max(float(np.sum(dt[i:i + 10])) for i in range(max(1, len(dt) - 9)))
    return {"frames": ct.frames_read, "fps": ct.frames_read / total, "cpu_fps": ct.frames_read / cpu,
            "worst10_fps": 10.0 / worst, "max_measured": ct.max_measured,
            "detections": len(ct.detections)}


def decode_cpu(path: Path) -> float:
    """Frames per CPU second of OpenCV decode-only."""
    import cv2

    cap = cv2.VideoCapture(str(path))
    n, c0 = 0, cpu_seconds()
    while cap.read()[0]:
        n += 1
    cap.release()
    return n / (cpu_seconds() - c0)


def decode_only(path: Path) -> tuple[int, float]:
    import cv2

    cap = cv2.VideoCapture(str(path))
    n, t0 = 0, time.perf_counter()
    while True:
        ok, _ = cap.read()
        if not ok:
            break
        n += 1
    cap.release()
    return n, time.perf_counter() - t0


def front_end(rig_path: Path) -> tuple[int, float, int]:
    from dynamics import Disc
    from tracking.detect_video import detect_video
    from tracking.rig import load_rig

    rig = load_rig(rig_path)
    t0 = time.perf_counter()
    ct, _ = detect_video(rig.video_path(rig[0]), name=rig[0].name, camera=rig[0],
                         diameter=Disc().diameter)
    return ct.frames_read, time.perf_counter() - t0, len(ct.detections)


def whole(rig_path: Path, out: Path) -> tuple[int, float]:
    from tracking import track

    t0 = time.perf_counter()
    tr = track([], rig=rig_path, out=out, overwrite=True, recording=False)
    return sum(tr.summary["frames_read"].values()), time.perf_counter() - t0


def back_end(rig_path: Path) -> dict[str, float]:
    from tracking.back_end import make_smoother
    from tracking.pipeline import detect_all, resolve_inputs

    paths, rig = resolve_inputs([], rig_path)
    meas, _ = detect_all(paths, rig)
    best: dict[str, float] = {}
    for _ in range(3):
        t0 = time.perf_counter()
        sm, _ = make_smoother(meas, rig)
        t1 = time.perf_counter()
        noise, used = sm.estimate_noise()
        t2 = time.perf_counter()
        sm.smooth(noise, used)
        t3 = time.perf_counter()
        got = {"setup": t1 - t0, "noise": t2 - t1, "smooth": t3 - t2}
        best = {k: min(v, best.get(k, np.inf)) for k, v in got.items()}
        best["passes"] = sm.passes
    return best


def child(code: str, *args: Path) -> dict:
    """Run ``code`` in a fresh Python process; its last stdout line is a JSON object."""
    res = subprocess.run([sys.executable, "-c", code, *map(str, args)], capture_output=True,
                         text=True, check=True)
    return json.loads(res.stdout.strip().splitlines()[-1])


def first_call(rig_path: Path, out: Path) -> tuple[int, float]:
    """Whole ``track`` call as the first one of a fresh process (imports not timed)."""
    got = child(FIRST, rig_path, out)
    return got["frames"], got["seconds"]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=1.0, help="short clip length, s")
    ap.add_argument("--keep", help="folder to keep the rendered clips in (reused if present)")
    args = ap.parse_args()
    base = Path(args.keep) if args.keep else Path(tempfile.mkdtemp(prefix="bench_track_"))
    short = render(base / "short", args.seconds)
    long = render(base / "long", 2 * args.seconds)
    video = short / "cam0.mp4"

    decode_only(video)  # warm the page cache
    n_dec, t_dec = min((decode_only(video) for _ in range(3)), key=lambda r: r[1])
    n_fe, t_fe, n_det = min((front_end(short / "rig.json") for _ in range(3)), key=lambda r: r[1])
    # the first call in a process also pays numba's one-off initialisation (typing registries,
    # loading the compiled filter from its on-disk cache, ~0.3 s); later ones do not
    n_all, t_all = first_call(short / "rig.json", base / "track_out")
    n_long, t_long = first_call(long / "rig.json", base / "track_out")
    n_dec_long, t_dec_long = min((decode_only(long / "cam0.mp4") for _ in range(3)),
                                 key=lambda r: r[1])
    n_all2, t_all2 = min((whole(short / "rig.json", base / "track_out") for _ in range(3)),
                         key=lambda r: r[1])
    fps_dec, fps_fe, fps_all = n_dec / t_dec, n_fe / t_fe, n_all / t_all
    fps_long, fps_dec_long = n_long / t_long, n_dec_long / t_dec_long
    print(f"clip: {video} (1920x1080 H.264, {n_dec} frames)")
    print(f"OpenCV decode-only        : {fps_dec:8.1f} frames/s")
    print(f"track front end (detect)  : {fps_fe:8.1f} frames/s  ratio {fps_fe / fps_dec:.2f}"
          f"  ({n_det}/{n_fe} frames with the disc)")
    print(f"track, whole call, first  : {fps_all:8.1f} frames/s  ratio {fps_all / fps_dec:.2f}"
          "  (incl. noise estimation + RTS smoothing + outputs; fresh process, imports not timed)")
    print(f"  same, clip twice as long: {fps_long:8.1f} frames/s  ratio "
          f"{fps_long / fps_dec_long:.2f}  (its decode-only: {fps_dec_long:.1f} frames/s)")
    print(f"track, whole call, warm   : {n_all2 / t_all2:8.1f} frames/s  ratio "
          f"{n_all2 / t_all2 / fps_dec:.2f}  (best of 3 more calls in this process: without "
          "numba's one-off start-up)")
    print(f"one-off start-up of a fresh process (first - warm call, same clip): "
          f"{t_all - t_all2:.2f} s")
    be = back_end(short / "rig.json")
    print(f"back end stages (best of 3): set-up {1e3 * be['setup']:.1f} ms, noise estimation "
          f"{1e3 * be['noise']:.1f} ms ({be['passes']} filter passes), smoothing + raw points "
          f"{1e3 * be['smooth']:.1f} ms")
    m1, m2 = child(CHILD, short / "rig.json"), child(CHILD, long / "rig.json")
    print(f"peak memory, {m1['frames']:4d} frames : RSS {m1['rss_mb']:7.1f} MB, "
          f"tracemalloc {m1['tracemalloc_mb']:6.1f} MB")
    print(f"peak memory, {m2['frames']:4d} frames : RSS {m2['rss_mb']:7.1f} MB, "
          f"tracemalloc {m2['tracemalloc_mb']:6.1f} MB")
    print(f"memory ratio long/short   : RSS {m2['rss_mb'] / m1['rss_mb']:.2f}, "
          f"tracemalloc {m2['tracemalloc_mb'] / m1['tracemalloc_mb']:.2f}")
    field = render_field(base / "field", args.seconds)
    fvideo = field / "cam0.mp4"
    decode_only(fvideo)
    n_fd, t_fd = min((decode_only(fvideo) for _ in range(3)), key=lambda r: r[1])
    cpu_dec = max(decode_cpu(fvideo) for _ in range(3))
    fe = max((front_end_timed(field / "rig.json") for _ in range(3)), key=lambda r: r["fps"])
    print(f"field scene: {fvideo} (1920x1080, thrower + 2 people in view, {n_fd} frames)")
    print(f"OpenCV decode-only        : {n_fd / t_fd:8.1f} frames/s, {cpu_dec:.1f} per CPU second")
    print(f"track front end (detect)  : {fe['fps']:8.1f} frames/s  ratio {fe['fps'] / (n_fd / t_fd):.2f}"
          f"  (target >= 0.5; {fe['detections']} detections)")
    print(f"  per CPU second          : {fe['cpu_fps']:8.1f} frames    ratio {fe['cpu_fps'] / cpu_dec:.2f}"
          "  (the same ratio in CPU time: what a shared machine's wall time hides)")
    print(f"  slowest 10 frames       : {fe['worst10_fps']:8.1f} frames/s  (target >= 5)")
    print(f"  most measurements/frame : {fe['max_measured']}")


if __name__ == "__main__":
    main()
