"""Load (or, on a fresh install, compile) the back end while the front end reads video.

The first call of each numba kernel in a process loads it from numba's on-disk cache (about
0.3 s for the smoother's kernels, much of it llvmlite linking). :func:`start_warmup` runs the
back end once on a small synthetic track seen by the rig's own cameras, in a daemon thread, so
those loads overlap the decoding and detection of the videos; :func:`tracking.track` joins it
before smoothing. Its result is discarded and any failure is ignored: a kernel it did not reach
loads on its first real use, as it would without the warm-up. It runs once per process.

When the kernels are not cached yet (the first run of a fresh install: ~40 s of compiling,
which holds the interpreter's lock and so would not overlap the detection in a thread), the
thread first has two worker processes compile them, the smoother's and the attitude's kernels
side by side (``python -m tracking.warmup RIG.json smoother|attitude``), each writing numba's
cache; it then loads them as above. On two cores the compile and the detection run in parallel.
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import threading
from pathlib import Path

import numpy as np

from .back_end import Measurement, disc_diameter, smooth_measurements
from .rig import Rig, load_rig, save_rig

N_SAMPLES = 16
DT = 0.01  # s
PARTS = ("smoother", "attitude")  # kernel groups compiled by the worker processes
WORKER_TIMEOUT = 600.0  # s: a worker still compiling then is abandoned (the thread compiles)
_started = False


def _path_frame(rig: Rig) -> tuple[np.ndarray, np.ndarray]:
    """Centre (m) and unit direction of the synthetic path: the point closest to every camera's
    central ray (least squares; one camera: 8 m along its ray), moving sideways to the rays."""
    A, b = np.zeros((3, 3)), np.zeros(3)
    rays = []
    for cam in rig:
        d = cam.rays([[0.5 * (cam.width - 1), 0.5 * (cam.height - 1)]])[0]
        rays.append(d)
        P = np.eye(3) - np.outer(d, d)
        A += P
        b += P @ cam.center
    centre = rig[0].center + 8.0 * rays[0]
    if len(rig) >= 2 and np.linalg.cond(A) < 1e8:
        centre = np.linalg.solve(A, b)
    side = np.cross(rays[0], [0.0, 0.0, 1.0])
    side /= max(np.linalg.norm(side), 1e-12)
    return centre, side


def _path_point(rig: Rig, k: int, *, centre: np.ndarray | None = None,
                side: np.ndarray | None = None) -> np.ndarray:
    """Sample ``k`` of the synthetic path: 0.1 m steps across the cameras' common view (m)."""
    if centre is None or side is None:
        centre, side = _path_frame(rig)
    return centre + (k - N_SAMPLES / 2) * 0.1 * side


def _synthetic_measurements(rig: Rig) -> list[Measurement]:
    """Noisy 2D measurements of a short straight path in front of the cameras (all in view)."""
    centre, side = _path_frame(rig)
    rng = np.random.default_rng(0)
    diameter = disc_diameter()
    meas = []
    for k in range(N_SAMPLES):
        X = _path_point(rig, k, centre=centre, side=side)
        for cam in rig:
            uv = cam.project(X)[0] + rng.normal(0.0, 0.3, 2)
            depth = float(cam.to_camera(X)[0, 2])
            major = cam.K[0, 0] * diameter / depth + rng.normal(0.0, 0.3)
            meas.append(Measurement(t=k * DT + cam.time_offset, camera=cam.name, frame=k,
                                    u=float(uv[0]), v=float(uv[1]), major=major,
                                    minor=0.5 * major, angle=0.0, size=major))
    return meas


def _run(rig: Rig, part: str = "all") -> None:
    """Run the back end on the synthetic track: ``smoother`` (3D recovery, noise fit, RTS
    smoother), ``attitude`` (the attitude's filter on the synthetic path) or ``all``."""
    try:
        meas = _synthetic_measurements(rig)
        if not all(np.isfinite([m.u, m.v, m.major]).all() for m in meas):
            return
        if part == "attitude":
            from .attitude import estimate_attitude

            names = rig.names
            t = np.array(sorted({m.t - rig[m.camera].time_offset for m in meas}))
            X = np.array([_path_point(rig, k) for k in range(N_SAMPLES)])
            V = np.gradient(X, DT, axis=0)
            estimate_attitude(list(rig.cameras), t, X, V, np.array([m.frame for m in meas]),
                              np.array([names.index(m.camera) for m in meas]),
                              np.array([[m.u, m.v] for m in meas]), np.array([m.major for m in meas]),
                              np.array([m.minor for m in meas]), np.array([m.angle for m in meas]),
                              radius=0.5 * disc_diameter())
        else:
            smooth_measurements(meas, rig, attitude=part == "all")
    except Exception:  # noqa: BLE001 - a warm-up only; the real call reports real errors
        pass


def _compile_in_workers(rig: Rig) -> None:
    """Compile the kernel groups :data:`PARTS` in parallel worker processes (numba caches them
    beside the source, where this process then loads them). Failures are ignored."""
    root = str(Path(__file__).resolve().parents[1])
    path = [root, *filter(None, os.environ.get("PYTHONPATH", "").split(os.pathsep))]
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(path)}
    with tempfile.TemporaryDirectory(prefix="disctrack-warmup-") as tmp:
        rig_file = Path(tmp) / "rig.json"
        save_rig(rig, rig_file)
        try:
            procs = [subprocess.Popen([sys.executable, "-m", "tracking.warmup", str(rig_file), part],
                                      env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
                     for part in PARTS]
        except OSError:
            return
        for p in procs:
            try:
                p.wait(timeout=WORKER_TIMEOUT)
            except subprocess.TimeoutExpired:
                p.kill()


def backend_kernels() -> tuple:
    """The compiled (numba) kernels the smoother and the attitude's filter run: the warm-up
    loads or compiles them."""
    from . import attitude_fast, fast_batch, fast_filter, fast_points

    return (fast_filter.forward, fast_batch.forward_many, fast_points.raw_points,
            attitude_fast.forward, attitude_fast.forward_many)


def frontend_kernels() -> tuple:
    """The compiled (numba) kernels the detection runs (:mod:`tracking.background_fast`): they
    compile in the main thread at the first frame (~5 s of CPU on a fresh install). The blob
    measurement's kernels (:mod:`tracking.detect_fast`, ~6 s more) are not listed: their fixed
    signatures compile them when that module is imported, which checking them here would do;
    they are uncached exactly when these are (a fresh install)."""
    from . import background_fast

    return (background_fast.box_constants, background_fast.box_masks, background_fast.lk_sums,
            background_fast.coarse_outside)


def announce_first_compile() -> bool:
    """Print one line on stderr if the tracker's kernels (:func:`backend_kernels`,
    :func:`frontend_kernels`) are not in numba's cache yet (the first run of a fresh install
    compiles them); returns whether it did."""
    from dynamics.jitcache import announce_compile

    return announce_compile((*frontend_kernels(), *backend_kernels()),
                            "the tracker's detection and filter kernels", seconds="40 s")


def start_warmup(rig: Rig) -> threading.Thread | None:
    """Start loading the back end's compiled kernels for ``rig`` in a daemon thread.

    Returns the thread (join it before smoothing), or None when a warm-up already ran in this
    process (the kernels stay loaded).
    """
    global _started
    if _started:
        return None
    _started = True
    from dynamics.jitcache import is_cached

    def work() -> None:
        if not is_cached(backend_kernels()):
            _compile_in_workers(rig)
        _run(rig)

    th = threading.Thread(target=work, name="disctrack-warmup", daemon=True)
    th.start()
    return th


if __name__ == "__main__":  # a worker of _compile_in_workers: RIG.json PART
    if len(sys.argv) != 3 or sys.argv[2] not in PARTS:
        sys.exit(f"usage: python -m tracking.warmup RIG.json {{{'|'.join(PARTS)}}}")
    _run(load_rig(sys.argv[1]), sys.argv[2])
