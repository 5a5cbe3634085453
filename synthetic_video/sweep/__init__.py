"""Camera-sweep experiments: which frame rate, tracking accuracy and camera setup recover the
disc's aerodynamic coefficients (``camera-sweep``).

Layers: :mod:`.grid` (settings, sweep file, seeded runs) -> :mod:`.observe` (a run's data:
direct or rendered + tracked) -> :mod:`.fitting` (the one adapter to :func:`inference.fit`) ->
:mod:`.runner` (one run -> one row) -> :mod:`.store` (``runs.csv`` / ``sweep.json``, resume) ->
:mod:`.executors` (serial, process pool, Dask) -> :mod:`.summary`, :mod:`.plots`, :mod:`.rrd`
-> :mod:`.experiment` (:func:`run_sweep`) -> :mod:`.cli`.
"""

from .executors import run_tasks
from .experiment import SweepResult, finalize, load_summary, run_sweep
from .fitting import PERCENTILES, PosteriorSummary, fit_observation, min_frames
from .grid import (
    DEFAULT_FREE,
    DEFAULT_TARGET,
    QUICK_SETTINGS,
    SWEEP_FILE_KEYS,
    THESIS_FPS,
    CameraSetup,
    RunSpec,
    SweepConfig,
    build_config,
    expand,
    load_sweep_file,
    parse_targets,
    run_seed,
)
from .observe import Observation, camera_times, direct_observation, video_observation
from .runner import TIMING_COLUMNS, execute_run, row_columns
from .store import RunStore, SweepMismatchError, read_rows
from .summary import NOT_REACHED, format_table, required_fps, summarize

__all__ = [
    "CameraSetup",
    "DEFAULT_FREE",
    "DEFAULT_TARGET",
    "NOT_REACHED",
    "Observation",
    "PERCENTILES",
    "PosteriorSummary",
    "QUICK_SETTINGS",
    "RunSpec",
    "RunStore",
    "SWEEP_FILE_KEYS",
    "SweepConfig",
    "SweepMismatchError",
    "SweepResult",
    "THESIS_FPS",
    "TIMING_COLUMNS",
    "build_config",
    "camera_times",
    "direct_observation",
    "execute_run",
    "expand",
    "finalize",
    "fit_observation",
    "format_table",
    "load_summary",
    "load_sweep_file",
    "min_frames",
    "parse_targets",
    "read_rows",
    "required_fps",
    "row_columns",
    "run_seed",
    "run_sweep",
    "run_tasks",
    "summarize",
    "video_observation",
]
