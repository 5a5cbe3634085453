"""A whole sweep: expand the grid, skip finished runs, execute the rest, write the answer.

Outputs in the sweep folder: ``sweep.json`` (settings), ``runs.csv`` (one row per run,
appended as runs finish), and -- each written beside and renamed into place when complete --
``summary.json``, the PNG figures and ``sweep.rrd``.
"""

from __future__ import annotations

import json
import os
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from tqdm import tqdm

from .executors import run_tasks
from .grid import RunSpec, SweepConfig, expand, parse_targets
from .plots import write_plots
from .rrd import write_rrd
from .runner import execute_run, row_columns
from .store import RunStore, latest_rows, write_atomic
from .summary import summarize

SUMMARY_JSON = "summary.json"
SWEEP_RRD = "sweep.rrd"


@dataclass(frozen=True)
class SweepResult:
    """What :func:`run_sweep` did.

    Attributes
    ----------
    out : Path
    summary : dict
        The ``summary.json`` content.
    n_runs : int
        Runs in the grid.
    n_computed : int
        Runs executed by this call (the rest were already finished).
    """

    out: Path
    summary: dict[str, Any]
    n_runs: int
    n_computed: int


def run_sweep(config: SweepConfig, out: str | os.PathLike, *,
              targets: Mapping[str, float] | None = None, workers: int = 1,
              scheduler: str | None = None, progress: bool = True,
              task: Callable[[RunSpec], dict[str, Any]] = execute_run) -> SweepResult:
    """Run (or resume) a camera sweep into ``out``.

    Parameters
    ----------
    config : SweepConfig
    out : path
        Sweep folder. If it holds this sweep, finished runs are skipped; if it holds another
        sweep, :class:`~synthetic_video.sweep.store.SweepMismatchError` is raised.
    targets : mapping, optional
        Relative-sigma target per free parameter (default 0.05 each). Summary only: changing
        targets never recomputes runs.
    workers : int
        Local processes (1 = serial).
    scheduler : str, optional
        Dask scheduler address (``tcp://HOST:PORT``); the runs go there instead.
    progress : bool
        Overall tqdm bar on stderr.
    task : callable
        ``RunSpec -> row`` (default :func:`~synthetic_video.sweep.runner.execute_run`).
    """
    targets = parse_targets(dict(targets) if targets else None, config.free)
    if int(workers) != workers or workers < 1:
        raise ValueError(f"workers must be an integer >= 1, got {workers}")
    store = RunStore(out, config, row_columns(config))
    specs = expand(config)
    done = store.finished()
    todo = [s for s in specs if s.run_id not in done]
    bar = tqdm(total=len(specs), initial=len(specs) - len(todo), desc="camera-sweep", unit="run",
               disable=not progress, dynamic_ncols=True)

    def on_result(row: dict[str, Any]) -> None:
        store.append(row)
        bar.update(1)
        bar.set_postfix_str(f"{row['point_id']} {row['status']}", refresh=False)

    try:
        run_tasks(task, todo, workers=workers, scheduler=scheduler, on_result=on_result)
    finally:
        bar.close()
    summary = finalize(store, targets)
    return SweepResult(out=store.out, summary=summary, n_runs=len(specs), n_computed=len(todo))


def finalize(store: RunStore, targets: Mapping[str, float]) -> dict[str, Any]:
    """Write ``summary.json``, the figures and ``sweep.rrd`` from the rows in ``store``."""
    wanted = {s.run_id for s in expand(store.config)}
    rows = [r for k, r in latest_rows(store.rows()).items() if k in wanted]
    summary = summarize(rows, store.config, targets)
    summary["settings"] = store.config.to_json()
    summary["runs"] = {"total": len(wanted), "in_runs_csv": len(rows),
                       "by_status": {s: sum(r["status"] == s for r in rows)
                                     for s in sorted({r["status"] for r in rows})}}
    write_atomic(store.out / SUMMARY_JSON, json.dumps(summary, indent=2) + "\n")
    write_plots(summary, store.out)
    write_rrd(summary, store.out / SWEEP_RRD)
    return summary


def load_summary(out: str | os.PathLike) -> dict[str, Any]:
    """Read a sweep folder's ``summary.json``."""
    return json.loads((Path(out) / SUMMARY_JSON).read_text())
