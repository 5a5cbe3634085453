"""Benchmark: render + encode speed of ``render_throw`` at 1920x1080 against bare libx264.

Run ``python benchmarks/bench_render.py [--frames N] [--repeat R]``. Prints a table (no
assertions); each figure is the best of ``R`` runs (the box is shared):

* ``render+encode, blur off``: frames/s of :func:`render_throw`'s per-frame loop (one camera,
  noise 2 DN, libx264 ultrafast CRF 18; ``RenderResult.timings["frames"]``). The one-off
  setup (simulation + background texture) is printed apart.
* ``render+encode, blur on``: the same with motion blur (2 ms exposure, adaptive sub-frames).
* ``field scene, blur off``: the same clip in ``scene="field"`` with the default
  :class:`~synthetic_video.FieldScene` (thrower, two people crossing, camera jitter, exposure
  drift, swaying trees; its 0.5 s hold adds frames), printed against the clean scene.
* ``bare libx264``: PyAV encoding of the same frames (48 decoded yuv420p frames held in
  memory, cycled) with the same preset/CRF -- the floor any renderer pays.

Target: blur off >= 100 frames/s at 1920x1080 (the clean scene).
"""

from __future__ import annotations

import argparse
import tempfile
import time
from fractions import Fraction
from pathlib import Path

import av

from dynamics import REFERENCE_THROW
from synthetic_video import render_throw, single_rig


def _render(out: Path, frames: int, *, blur: bool, fps: float = 120.0,
            scene: str = "clean") -> tuple[float, float, int]:
    rig = single_rig(fps=fps, resolution=(1920, 1080))
    res = render_throw(REFERENCE_THROW, rig, out, duration=frames / fps, blur=blur, noise=2.0,
                       overwrite=True, write_rrd=False, scene=scene)
    tm = res.timings
    return res.n_frames["cam0"] / tm["frames"], tm["simulate"] + tm["background"], res.blur_samples["cam0"]


def _bare_encode(video: Path, frames: int, *, crf: int = 18, preset: str = "ultrafast") -> float:
    with av.open(str(video)) as c:
        yuv = []  # at most 48 frames in RAM (cycled), to keep memory small
        for f in c.decode(video=0):
            yuv.append(f.to_ndarray(format="yuv420p"))
            if len(yuv) == 48:
                break
    h, w = yuv[0].shape[0] * 2 // 3, yuv[0].shape[1]
    with tempfile.TemporaryDirectory() as d:
        out = av.open(str(Path(d) / "bare.mp4"), "w")
        s = out.add_stream("libx264", rate=Fraction(120))
        s.width, s.height, s.pix_fmt = w, h, "yuv420p"
        s.options = {"crf": str(crf), "preset": preset}
        t0 = time.perf_counter()
        for k in range(frames):
            f = av.VideoFrame.from_ndarray(yuv[k % len(yuv)], format="yuv420p")
            f.pts = k
            for p in s.encode(f):
                out.mux(p)
        for p in s.encode():
            out.mux(p)
        out.close()
        return frames / (time.perf_counter() - t0)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--frames", type=int, default=240, help="frames per clip (default 240 = 2 s)")
    ap.add_argument("--repeat", type=int, default=2, help="runs per case, best kept (default 2)")
    args = ap.parse_args()
    n = args.frames
    rows = []
    with tempfile.TemporaryDirectory() as d:
        for blur in (False, True):
            runs = [_render(Path(d) / "clip", n, blur=blur) for _ in range(args.repeat)]
            fps = max(r[0] for r in runs)
            setup = min(r[1] for r in runs)
            rows.append((f"render+encode, blur {'on ' if blur else 'off'} (x{runs[0][2]} sub-frames)",
                         fps, setup))
        runs = [_render(Path(d) / "clip", n, blur=False, scene="field") for _ in range(args.repeat)]
        rows.append(("field scene, blur off", max(r[0] for r in runs), min(r[1] for r in runs)))
        bare = max(_bare_encode(Path(d) / "clip" / "cam0.mp4", n) for _ in range(args.repeat))
    print(f"1920x1080, 120 fps, libx264 ultrafast CRF 18, noise 2 DN, {n} frames, best of {args.repeat}")
    print(f"{'case':<44} {'frames/s':>9} {'setup s':>8} {'vs bare':>8}")
    for name, fps, setup in rows:
        print(f"{name:<44} {fps:9.1f} {setup:8.2f} {fps / bare:8.2f}")
    print(f"{'bare libx264 (same frames, yuv420p in RAM)':<44} {bare:9.1f} {'-':>8} {1.0:8.2f}")
    print(f"cost of blur: {rows[0][1] / rows[1][1]:.2f}x the time per frame of blur off")
    print(f"field scene: {rows[2][1] / rows[0][1]:.2f}x the clean scene's frames/s (blur off)")


if __name__ == "__main__":
    main()
