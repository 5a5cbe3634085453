"""One run of a sweep: a seeded task that turns a :class:`RunSpec` into one ``runs.csv`` row.

The task is a plain module-level function of a picklable argument, so the same call runs
serially, in a process pool or on a Dask worker, and gives the same row (except the
wall-time columns).

Row statuses: ``ok``; ``not_identifiable`` (fewer in-flight frames than
:func:`~synthetic_video.sweep.fitting.min_frames`: reported, not fitted); ``failed`` (an
exception, whose message is kept; retried on resume).
"""

from __future__ import annotations

import math
import time
import traceback
from typing import Any

import numpy as np

from dynamics import LITERATURE

from .fitting import PERCENTILES, fit_observation, min_frames
from .grid import RunSpec, SweepConfig
from .observe import Observation, direct_observation, video_observation

#: Columns that hold wall time or the clock, excluded when comparing executors.
TIMING_COLUMNS: tuple[str, ...] = ("t_render_s", "t_track_s", "t_fit_s", "t_total_s", "finished_at")

_PCT_LABELS = tuple(f"p{q:g}" for q in PERCENTILES)


def parameter_columns(name: str) -> list[str]:
    """The per-parameter columns: truth, mean, std, percentiles, truth-in-interval flags."""
    return [f"{name}_{c}" for c in ("true", "mean", "std", *_PCT_LABELS, "in68", "in95")]


def row_columns(cfg: SweepConfig) -> list[str]:
    """The ``runs.csv`` header of a sweep."""
    cols = ["run_id", "point_id", "mode", "condition", "fps", "sigma_cm", "setup", "replica",
            "seed", "status", "message", "n_frames", "landing_time"]
    for p in cfg.free:
        cols += parameter_columns(p)
    cols += ["converged", "tau_max", "acceptance", "fit_method", "track_rmse_m", "track_sigma_m",
             *TIMING_COLUMNS]
    return cols


def _observe(spec: RunSpec) -> Observation:
    cfg = spec.config
    ss = np.random.SeedSequence(spec.seed)
    noise_ss, render_ss, _ = ss.spawn(3)
    if cfg.mode == "direct":
        return direct_observation(cfg, fps=spec.fps, sigma_cm=float(spec.sigma_cm),
                                  rng=np.random.default_rng(noise_ss))
    render_seed = int(render_ss.generate_state(1, dtype=np.uint32)[0])
    return video_observation(cfg, fps=spec.fps, setup=spec.setup, seed=render_seed)


def fit_seed(spec: RunSpec) -> int:
    """The sampler seed of a run (the third child of the run's SeedSequence)."""
    child = np.random.SeedSequence(spec.seed).spawn(3)[2]
    return int(child.generate_state(1, dtype=np.uint32)[0])


def execute_run(spec: RunSpec) -> dict[str, Any]:
    """Produce the row of one run (never raises for a run's own failure).

    Parameters
    ----------
    spec : RunSpec

    Returns
    -------
    dict
        Column name -> value, with the keys of :func:`row_columns`.
    """
    cfg = spec.config
    start = time.perf_counter()
    row: dict[str, Any] = dict.fromkeys(row_columns(cfg), "")
    row.update(run_id=spec.run_id, point_id=spec.point_id, mode=cfg.mode, condition=spec.condition,
               fps=spec.fps, sigma_cm="" if spec.sigma_cm is None else spec.sigma_cm,
               setup="" if spec.setup is None else spec.setup.name, replica=spec.replica,
               seed=spec.seed, t_render_s=0.0, t_track_s=0.0, t_fit_s=0.0)
    truth = LITERATURE[cfg.coefficients]
    for p in cfg.free:
        row[f"{p}_true"] = getattr(truth, p)
    known = cfg.mode == "direct"
    try:
        obs = _observe(spec)
        row.update(n_frames=obs.n_frames, landing_time=obs.landing_time, t_render_s=obs.t_render,
                   t_track_s=obs.t_track)
        if not known:
            row.update(track_rmse_m=obs.rmse, track_sigma_m=obs.sigma_mean)
        need = min_frames(len(cfg.free), known_throw=known)
        if obs.n_frames < need:
            row.update(status="not_identifiable",
                       message=f"{obs.n_frames} frames in flight < {need} needed for "
                               f"{len(cfg.free)} free parameter(s)")
        else:
            t_fit = time.perf_counter()
            post = fit_observation(obs, free=cfg.free, coefficients=cfg.coefficients,
                                   initial_state=cfg.throw if known else None,
                                   walkers=cfg.walkers, steps=cfg.steps, seed=fit_seed(spec),
                                   attitude=cfg.attitude)
            row["t_fit_s"] = time.perf_counter() - t_fit
            for j, p in enumerate(cfg.free):
                tv = getattr(truth, p)
                lo95, lo68, med, hi68, hi95 = post.percentiles[:, j]
                row.update({f"{p}_mean": post.mean[j], f"{p}_std": post.std[j],
                            **{f"{p}_{lab}": post.percentiles[i, j] for i, lab in enumerate(_PCT_LABELS)},
                            f"{p}_in68": int(lo68 <= tv <= hi68), f"{p}_in95": int(lo95 <= tv <= hi95)})
            row.update(status="ok", converged=int(post.converged), tau_max=post.tau_max,
                       acceptance=post.acceptance, fit_method=post.method)
    except Exception as exc:  # one run's failure is recorded, never fatal to the sweep
        last = traceback.extract_tb(exc.__traceback__)[-1]
        row.update(status="failed", message=f"{type(exc).__name__}: {exc} "
                                            f"({last.filename.rsplit('/', 1)[-1]}:{last.lineno})")
    row["t_total_s"] = time.perf_counter() - start
    row["finished_at"] = time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())
    return {k: _plain(v) for k, v in row.items()}


def _plain(value: Any) -> Any:
    """Numpy scalars -> Python scalars (exact floats survive ``repr``)."""
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and math.isnan(value):
        return "nan"
    return value
