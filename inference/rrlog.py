"""Logging a fit into a rerun recording: parameter traces, predictive 3D paths, the data.

Entity paths and timelines come from :mod:`dynamics.recording` only:

* ``posterior/traces/<name>``: ensemble-mean value of each parameter per emcee step, as
  scalars on the ``step`` (sequence) timeline (thinned to at most ``max_points`` steps);
  ``posterior/traces/log_prob`` the ensemble-mean log-posterior.
* ``world/posterior/predictive/paths``: posterior-predictive 3D paths (static line strips);
  ``world/posterior/predictive/mean``: the path of the posterior mean.
* ``world/track/raw`` / ``world/track/smoothed``: the fitted data points (only when this module
  creates the recording; a caller that passes its own stream has logged its track already).
* ``posterior/warnings``: the fit's warnings, the track's among them, as a markdown list
  (static; "No warnings." when there are none).
"""

from __future__ import annotations

import os

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from dynamics import recording as names
from dynamics import simulate_batch

from .result import Posterior


def fit_blueprint(post: Posterior, *, max_traces: int = 6) -> rrb.Blueprint:
    """3D scene (data + predictive paths) beside one time-series view per traced parameter."""
    traces = [rrb.TimeSeriesView(origin=names.posterior_trace_path(n), name=n)
              for n in post.names[:max_traces]]
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Vertical(
                rrb.Spatial3DView(origin=names.WORLD, name="track and posterior predictive"),
                rrb.TextDocumentView(origin=names.POSTERIOR_WARNINGS, name="warnings"),
                row_shares=[4, 1],
            ),
            rrb.Vertical(*traces, name="parameter traces"),
            column_shares=[3, 2],
        ),
        collapse_panels=True,
    )


def log_traces(rec: rr.RecordingStream, post: Posterior, *, max_points: int = 2000) -> None:
    """Ensemble-mean traces of every parameter and of ln P on the ``step`` timeline."""
    chain = post.chain.chain
    every = max(1, int(np.ceil(chain.shape[0] / max_points)))
    steps = np.arange(0, chain.shape[0], every)
    mean = chain[steps].mean(axis=1)
    index = [rr.TimeColumn(names.STEP, sequence=steps)]
    for i, n in enumerate(post.names):
        rec.send_columns(names.posterior_trace_path(n), indexes=index,
                         columns=rr.Scalars.columns(scalars=mean[:, i]))
    lp = post.chain.log_prob[steps]
    lp = np.where(np.isfinite(lp), lp, np.nan)
    rec.send_columns(names.posterior_trace_path("log_prob"), indexes=index,
                     columns=rr.Scalars.columns(scalars=np.nanmean(lp, axis=1)))


def log_predictive(rec: rr.RecordingStream, post: Posterior, *, n_paths: int = 30, seed: int = 0
                   ) -> None:
    """Posterior-predictive 3D paths and the posterior-mean path (static)."""
    _, paths = post.predictive(n_paths, seed=seed)
    if len(paths):
        rec.log(names.posterior_predictive_path("paths"),
                rr.LineStrips3D(list(paths), colors=[255, 140, 0, 60], radii=0.01), static=True)
    like = post.logpost.likelihood
    times = np.linspace(like.t0, like.t[-1], 301)
    states, coefs = post.logpost.space.unpack(post.mean[None, :])
    res = simulate_batch(states, times, coefficients=coefs, disc=like.disc, ground=like.ground)
    if res.ok[0]:
        path = res.states[0, : res.n_valid[0], 0:3]
        rec.log(names.posterior_predictive_path("mean"),
                rr.LineStrips3D([path], colors=[220, 40, 40], radii=0.015), static=True)


def log_data(rec: rr.RecordingStream, post: Posterior) -> None:
    """The fitted data points (raw or smoothed series) as static 3D points."""
    like = post.logpost.likelihood
    path = names.TRACK_RAW if post.settings.get("likelihood") == "raw" else names.TRACK_SMOOTHED
    rec.log(path, rr.Points3D(like.y, radii=0.02, colors=[30, 120, 255]), static=True)


def log_warnings(rec: rr.RecordingStream, post: Posterior) -> None:
    """The fit's warnings (the track's among them) as one static markdown document."""
    lines = [f"- **{w['code']}** ({w.get('source', 'fit')}): {w['message']}" for w in post.warnings]
    text = "\n".join(lines) if lines else "No warnings."
    rec.log(names.POSTERIOR_WARNINGS,
            rr.TextDocument(text, media_type=rr.MediaType.MARKDOWN), static=True)


def log_fit(rec: rr.RecordingStream, post: Posterior, *, data: bool = True, seed: int = 0) -> None:
    """Log traces, predictive paths, warnings and (optionally) the data of a fit into ``rec``."""
    log_traces(rec, post)
    log_predictive(rec, post, seed=seed)
    log_warnings(rec, post)
    if data:
        log_data(rec, post)


def write_rrd(post: Posterior, path: str | os.PathLike, *, seed: int = 0) -> None:
    """A stand-alone ``fit.rrd`` with the blueprint of :func:`fit_blueprint`."""
    rec = names.open_recording("fit", path, blueprint=fit_blueprint(post))
    try:
        log_fit(rec, post, data=True, seed=seed)
    finally:
        names.close_recording(rec)
