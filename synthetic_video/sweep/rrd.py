"""``sweep.rrd``: the sweep's curves as rerun scalar series.

Every grid point is logged at ``frame_interval = 1 / fps`` (a duration timeline, seconds; see
:mod:`dynamics.recording`, which names all entity paths), per condition and parameter:
``mean``, ``mean_plus_sigma``, ``mean_minus_sigma``, ``truth`` (Fig. 6), ``mu_over_var``
(Fig. 7), ``rel_sigma`` and ``target`` (the heat map's rows). A blueprint opens one time-series
view per parameter and figure.
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import rerun as rr
import rerun.blueprint as rrb

from dynamics import recording as names

SERIES_FIG6 = ("mean", "mean_plus_sigma", "mean_minus_sigma", "truth")


def _blueprint(params: list[str], conditions: list[str]) -> rrb.Blueprint:
    def view(p: str, whats: tuple[str, ...], title: str) -> rrb.TimeSeriesView:
        paths = [names.sweep_plot_path(c, p, w) for c in conditions for w in whats]
        return rrb.TimeSeriesView(name=f"{p}: {title}", origin=names.SWEEP_PLOTS, contents=paths)

    fig6 = [view(p, SERIES_FIG6, "mean ± σ (Fig. 6)") for p in params]
    fig7 = [view(p, ("mu_over_var",), "μ/σ² (Fig. 7)") for p in params]
    rel = [view(p, ("rel_sigma", "target"), "relative σ vs target") for p in params]
    return rrb.Blueprint(rrb.Tabs(rrb.Grid(*fig6, name="mean ± σ"), rrb.Grid(*fig7, name="μ/σ²"),
                                  rrb.Grid(*rel, name="relative σ")), collapse_panels=True)


def write_rrd(summary: Mapping[str, Any], path: str | os.PathLike) -> Path:
    """Write the curves of ``summary`` (see :func:`~synthetic_video.sweep.summary.summarize`)
    to ``path``; the file appears only when complete."""
    path = Path(path)
    params = list(summary["targets"])
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    os.close(fd)
    conditions = list(dict.fromkeys(q["condition"] for q in summary["points"]))
    rec = names.open_recording("camera_sweep", tmp, blueprint=_blueprint(params, conditions))
    try:
        styled: set[str] = set()
        for q in sorted(summary["points"], key=lambda q: -q["fps"]):
            names.set_frame_interval(rec, q["fps"])
            for p in params:
                e = q["parameters"][p]
                values = {"truth": e.get("truth"), "target": summary["targets"][p],
                          "rel_sigma": e.get("rel_sigma"), "mu_over_var": e.get("mu_over_var")}
                if e.get("sigma") is not None:
                    values.update(mean=e["mean"], mean_plus_sigma=e["mean"] + e["sigma"],
                                  mean_minus_sigma=e["mean"] - e["sigma"])
                for what, v in values.items():
                    if v is None:
                        continue
                    entity = names.sweep_plot_path(q["condition"], p, what)
                    if entity not in styled:
                        rec.log(entity, rr.SeriesLines(names=f"{q['condition']} {what}"), static=True)
                        styled.add(entity)
                    rec.log(entity, rr.Scalars(float(v)))
    finally:
        names.close_recording(rec)
    os.replace(tmp, path)
    return path
