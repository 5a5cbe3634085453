"""Load the compiled back end in the background while the front end reads video.

The first call of each numba kernel in a process loads it from numba's on-disk cache (about
0.3 s for the smoother's kernels, much of it llvmlite linking). :func:`start_warmup` runs the
back end once on a small synthetic track seen by the rig's own cameras, in a daemon thread, so
those loads overlap the decoding and detection of the videos; :func:`tracking.track` joins it
before smoothing. Its result is discarded and any failure is ignored: a kernel it did not reach
loads on its first real use, as it would without the warm-up. It runs once per process.
"""

from __future__ import annotations

import threading

import numpy as np

from .rig import Rig

N_SAMPLES = 16
DT = 0.01  # s
_started = False


def _synthetic_measurements(rig: Rig) -> list:
    """Noisy 2D measurements of a short straight path in front of the cameras (all in view)."""
    from .pipeline import Measurement, _disc_diameter

    # the point closest to every camera's central ray (least squares), or 8 m along the ray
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
    rng = np.random.default_rng(0)
    diameter = _disc_diameter()
    meas = []
    for k in range(N_SAMPLES):
        X = centre + (k - N_SAMPLES / 2) * 0.1 * side
        for cam in rig:
            uv = cam.project(X)[0] + rng.normal(0.0, 0.3, 2)
            depth = float(cam.to_camera(X)[0, 2])
            major = cam.K[0, 0] * diameter / depth + rng.normal(0.0, 0.3)
            meas.append(Measurement(t=k * DT + cam.time_offset, camera=cam.name, frame=k,
                                    u=float(uv[0]), v=float(uv[1]), major=major,
                                    minor=0.5 * major, angle=0.0))
    return meas


def _run(rig: Rig) -> None:
    try:
        from .pipeline import smooth_measurements

        meas = _synthetic_measurements(rig)
        if all(np.isfinite([m.u, m.v, m.major]).all() for m in meas):
            smooth_measurements(meas, rig)
    except Exception:  # noqa: BLE001 - a warm-up only; the real call reports real errors
        pass


def backend_kernels() -> tuple:
    """The compiled (numba) kernels the smoother and the attitude's filter run: the warm-up
    loads or compiles them."""
    from . import attitude_fast, fast_batch, fast_filter, fast_points

    return (fast_filter.forward, fast_batch.forward_many, fast_points.raw_points,
            attitude_fast.forward, attitude_fast.forward_many)


def announce_first_compile() -> bool:
    """Print one line on stderr if the back end's kernels are not in numba's cache yet (the
    first run of a fresh install compiles them); returns whether it did."""
    from dynamics.jitcache import announce_compile

    return announce_compile(backend_kernels(), "the tracker's filter kernels", seconds="30 s")


def start_warmup(rig: Rig) -> threading.Thread | None:
    """Start loading the back end's compiled kernels for ``rig`` in a daemon thread.

    Returns the thread (join it before smoothing), or None when a warm-up already ran in this
    process (the kernels stay loaded).
    """
    global _started
    if _started:
        return None
    _started = True
    th = threading.Thread(target=_run, args=(rig,), name="disctrack-warmup", daemon=True)
    th.start()
    return th
