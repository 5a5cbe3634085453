"""runs.csv durability and resume: an interrupted sweep continues without recomputing."""

import os
import signal
import subprocess
import sys
import time

import pytest

from synthetic_video.sweep import (
    RunStore,
    SweepConfig,
    SweepMismatchError,
    execute_run,
    expand,
    read_rows,
    row_columns,
    run_sweep,
)

# short real fits: 2 free parameters, 8 walkers x 50 steps
TINY = dict(sigma_cm=(5.0,), free=("CL0", "CD0"), walkers=8, steps=50)


class Interrupted(Exception):
    pass


def test_interrupted_sweep_resumes_without_recomputing(tmp_path):
    # two fitted runs and two not identifiable ones (2 and 1 fps: too few frames in flight)
    cfg = SweepConfig(fps=(60.0, 2.0, 30.0, 1.0), **TINY)
    out = tmp_path / "s"
    first: list[str] = []

    def dies_after_two(spec):
        if len(first) == 2:
            raise Interrupted("simulated crash")
        first.append(spec.run_id)
        return execute_run(spec)

    with pytest.raises(Interrupted):
        run_sweep(cfg, out, task=dies_after_two, progress=False)
    before = (out / "runs.csv").read_bytes()
    rows = read_rows(out / "runs.csv")
    assert [r["run_id"] for r in rows] == first  # each finished run already on disk
    assert not (out / "summary.json").exists()   # no summary from a half sweep

    second: list[str] = []

    def counting(spec):
        second.append(spec.run_id)
        return execute_run(spec)

    res = run_sweep(cfg, out, task=counting, progress=False)
    all_ids = [s.run_id for s in expand(cfg)]
    assert sorted(second) == sorted(set(all_ids) - set(first)) and res.n_computed == 2
    after = (out / "runs.csv").read_bytes()
    assert after.startswith(before)  # the finished rows are untouched (same bytes, same timestamps)
    assert sorted(r["run_id"] for r in read_rows(out / "runs.csv")) == sorted(all_ids)
    assert res.summary["runs"]["in_runs_csv"] == len(all_ids)

    third: list[str] = []
    res3 = run_sweep(cfg, out, task=lambda s: third.append(s) or execute_run(s), progress=False)
    assert third == [] and res3.n_computed == 0


def test_torn_last_line_is_cut_and_that_run_redone(tmp_path):
    # 2 and 1 fps: too few frames in flight, so the runs are real but need no fit
    cfg = SweepConfig(fps=(2.0, 1.0), **TINY)
    out = tmp_path / "s"
    run_sweep(cfg, out, progress=False)
    text = (out / "runs.csv").read_text().splitlines(keepends=True)
    # simulate a kill mid-write of the last row
    (out / "runs.csv").write_text("".join(text[:-1]) + text[-1][: len(text[-1]) // 2])
    redo: list[str] = []
    res = run_sweep(cfg, out, task=lambda s: redo.append(s.run_id) or execute_run(s), progress=False)
    assert len(redo) == 1 and res.n_computed == 1
    rows = read_rows(out / "runs.csv")
    assert len(rows) == 2 and all(r["status"] == "not_identifiable" for r in rows)


def test_out_dir_with_other_settings_is_refused(tmp_path):
    cfg = SweepConfig(fps=(30.0,), **TINY)
    RunStore(tmp_path, cfg, row_columns(cfg))
    other = SweepConfig(fps=(30.0,), **{**TINY, "steps": 60})
    with pytest.raises(SweepMismatchError, match=r"different settings \(steps\)"):
        RunStore(tmp_path, other, row_columns(other))


def test_killed_process_resumes(tmp_path):
    """A real `camera-sweep` process killed with SIGKILL mid-sweep; the rerun computes only the rest."""
    out = tmp_path / "k"
    argv = [sys.executable, "-m", "synthetic_video.sweep.cli", "--fps", "60", "30", "12", "6",
            "--free", "CL0,CD0", "--walkers", "8", "--steps", "150", "--workers", "1", "--no-progress",
            "--out", str(out)]
    proc = subprocess.Popen(argv, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline:
            if (out / "runs.csv").exists() and len(read_rows(out / "runs.csv")) >= 1:
                break
            assert proc.poll() is None, "the sweep ended before it could be killed"
            time.sleep(0.05)
        os.kill(proc.pid, signal.SIGKILL)
    finally:
        proc.wait(timeout=30)
    done = {r["run_id"] for r in read_rows(out / "runs.csv")}
    assert 1 <= len(done) < 4
    cfg = SweepConfig(fps=(60.0, 30.0, 12.0, 6.0), sigma_cm=(5.0,), free=("CL0", "CD0"),
                      walkers=8, steps=150)
    again: list[str] = []
    res = run_sweep(cfg, out, task=lambda s: again.append(s.run_id) or execute_run(s), progress=False)
    assert set(again) == {s.run_id for s in expand(cfg)} - done
    assert res.n_computed == 4 - len(done)
