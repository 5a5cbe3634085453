"""The data of one run: what a camera of a given frame rate and accuracy would report.

``direct`` (the thesis's method, fast): the flight is simulated at the camera's own
timestamps ``t_k = k / fps`` (k = 0, 1, ... while ``t_k <= duration`` and the disc is in the
air) -- not by decimating a fixed-rate path -- and iid Gaussian noise of standard deviation
``sigma`` is added to each lab-frame coordinate.

``video`` (the real thing): footage is rendered at that frame rate with the camera setup,
tracked by :func:`tracking.track`, and the track is compared with the truth at its own
timestamps (tracking RMSE) next to the track's own reported sigma.
"""

from __future__ import annotations

import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from dynamics import InitialState, simulate

from .grid import CameraSetup, SweepConfig


@dataclass(frozen=True)
class Observation:
    """A track handed to the posterior.

    Attributes
    ----------
    t : ndarray, shape (n,)
        Sample times, s after release.
    positions : ndarray, shape (n, 3)
        Measured lab positions, m (z up).
    sigma : ndarray, shape (n, 3)
        Per-sample, per-axis standard deviations, m.
    truth : ndarray, shape (n, 3)
        True positions at ``t``, m.
    landing_time : float
        True landing time, s (``nan`` if the disc is still airborne at the window's end).
    track : object or None
        The tracker's own result (video mode), handed to the posterior as is.
    rmse : float
        Video mode: 3D RMS distance between track and truth, m (``nan`` in direct mode).
    sigma_mean : float
        Mean reported per-axis sigma, m.
    t_render, t_track : float
        Wall time, s, spent rendering and tracking (0 in direct mode).
    attitude : (n, 2) array, optional
        Direct mode with ``attitude``: measured ``(phi, theta)`` at ``t``, rad, each with
        standard deviation ``attitude_sigma`` (rad).
    """

    t: np.ndarray
    positions: np.ndarray
    sigma: np.ndarray
    truth: np.ndarray
    landing_time: float
    track: Any = None
    rmse: float = float("nan")
    sigma_mean: float = float("nan")
    t_render: float = 0.0
    t_track: float = 0.0
    attitude: np.ndarray | None = None
    attitude_sigma: float = float("nan")

    @property
    def n_frames(self) -> int:
        """Number of samples (frames with the disc in flight)."""
        return int(self.t.shape[0])


def camera_times(fps: float, duration: float) -> np.ndarray:
    """Frame timestamps ``k / fps`` for ``k = 0 .. floor(duration * fps)``, s."""
    n = int(np.floor(duration * fps + 1e-9)) + 1
    return np.arange(n, dtype=np.float64) / float(fps)


def direct_observation(cfg: SweepConfig, *, fps: float, sigma_cm: float,
                       rng: np.random.Generator) -> Observation:
    """Simulate the known throw at the camera's timestamps and add Gaussian noise (to the
    positions and, with ``cfg.attitude``, to the attitude ``phi, theta``).

    Parameters
    ----------
    cfg : SweepConfig
        Throw, coefficient set and observation window.
    fps : float
        Frame rate, frames/s.
    sigma_cm : float
        Noise standard deviation per lab axis, cm.
    rng : numpy.random.Generator
        The run's noise stream.
    """
    traj = simulate(InitialState.from_mapping(cfg.throw), camera_times(fps, cfg.duration),
                    coefficients=cfg.coefficients)
    sigma = sigma_cm / 100.0
    truth = traj.positions.copy()
    noisy = truth + rng.normal(0.0, sigma, size=truth.shape)
    att, att_sigma = None, float("nan")
    if cfg.attitude:   # drawn after the positions: the position noise is as without attitude
        att_sigma = float(np.radians(cfg.attitude_sigma_deg))
        att = traj.states[:, 6:8] + rng.normal(0.0, att_sigma, size=(len(traj), 2))
    return Observation(t=traj.t.copy(), positions=noisy, sigma=np.full(truth.shape, sigma),
                       truth=truth, landing_time=traj.landing_time, sigma_mean=sigma,
                       attitude=att, attitude_sigma=att_sigma)


def truth_positions(cfg: SweepConfig, times: np.ndarray) -> tuple[np.ndarray, float]:
    """True lab positions at ``times`` (s after release), m, and the landing time, s.

    After landing the disc is taken to rest at its landing point (as the likelihood does).
    """
    times = np.asarray(times, dtype=np.float64)
    after0 = times[times > 0.0]
    grid = np.concatenate([[0.0], after0])
    traj = simulate(InitialState.from_mapping(cfg.throw), grid, coefficients=cfg.coefficients)
    pos = np.empty((grid.shape[0], 3))
    k = len(traj)
    pos[:k] = traj.positions
    pos[k:] = traj.landing_state[:3] if traj.landed else traj.positions[-1]
    at_zero = np.repeat(pos[:1], times.shape[0] - after0.shape[0], axis=0)
    return np.concatenate([at_zero, pos[1:]]), traj.landing_time


def _rmse(est: np.ndarray, truth: np.ndarray) -> float:
    """Per-axis RMS error, m (comparable with a per-axis sigma)."""
    return float(np.sqrt(np.mean((est - truth) ** 2))) if est.size else float("nan")


def video_observation(cfg: SweepConfig, *, fps: float, setup: CameraSetup, seed: int) -> Observation:
    """Render footage of the throw with ``setup`` at ``fps``, track it, compare with truth.

    The footage lives in a temporary folder that is removed afterwards. ``rmse`` and
    ``sigma_mean`` describe the samples the fit uses (the raw measurements when the track
    has them, ``inference``'s calibrated default; else the smoothed track).
    """
    import tracking
    from synthetic_video import render_throw, standard_rig

    rig_opts: dict[str, Any] = {"fps": fps, "exposure": setup.exposure}
    if setup.resolution is not None:
        rig_opts["resolution"] = tuple(setup.resolution)
    rig = standard_rig(setup.rig, **rig_opts)
    # libx264 preset "slow", as the built-in example: with "ultrafast" the detections carry a
    # slowly varying encoder error (~0.05-0.1 px) that biases footage-mode fits by 3-6 sigma.
    render_opts: dict[str, Any] = {"duration": cfg.duration, "coefficients": cfg.coefficients,
                                   "seed": seed, "overwrite": True, "write_rrd": False,
                                   "preset": "slow"}
    if setup.sensor_noise is not None:
        render_opts["noise"] = setup.sensor_noise
    with tempfile.TemporaryDirectory(prefix="disctrack-sweep-") as tmp:
        t0 = time.perf_counter()
        res = render_throw(InitialState.from_mapping(cfg.throw), rig, Path(tmp) / "footage",
                           **render_opts)
        t1 = time.perf_counter()
        trk = tracking.track([res.videos[c.name] for c in res.rig], rig=res.rig, recording=False)
        t2 = time.perf_counter()
    raw = getattr(trk, "raw_t", None) is not None and len(trk.raw_t) > 0
    t = np.asarray(trk.raw_t if raw else trk.t, dtype=np.float64)
    pos = np.asarray(trk.raw_positions if raw else trk.positions, dtype=np.float64)
    sig = np.asarray(trk.raw_sigma if raw else trk.sigma, dtype=np.float64)
    truth = truth_positions(cfg, t)[0] if t.size else np.empty((0, 3))
    landing = simulate(InitialState.from_mapping(cfg.throw), [0.0, cfg.duration],
                       coefficients=cfg.coefficients).landing_time
    return Observation(t=t, positions=pos, sigma=sig, truth=truth, landing_time=landing, track=trk,
                       rmse=_rmse(pos, truth), sigma_mean=float(np.mean(sig)) if sig.size else float("nan"),
                       t_render=t1 - t0, t_track=t2 - t1)
