"""Serial, process-pool and Dask executors produce identical runs.csv rows."""

import pytest

from synthetic_video.sweep import TIMING_COLUMNS, SweepConfig, read_rows, run_sweep

# 2 fitted runs (30 fps) and 2 not identifiable ones (2 fps: 5 frames in flight < 3 x 2 free)
CFG = SweepConfig(fps=(30.0, 2.0), sigma_cm=(5.0, 10.0), free=("CL0", "CD0"), walkers=8, steps=50,
                  seed=3)


def _rows(out):
    rows = read_rows(out / "runs.csv")
    return sorted(({k: v for k, v in r.items() if k not in TIMING_COLUMNS} for r in rows),
                  key=lambda r: r["run_id"])


@pytest.fixture(scope="module")
def serial_rows(tmp_path_factory):
    out = tmp_path_factory.mktemp("serial") / "s"
    run_sweep(CFG, out, workers=1, progress=False)
    return _rows(out)


def test_process_pool_equals_serial(serial_rows, tmp_path):
    run_sweep(CFG, tmp_path / "p", workers=2, progress=False)
    pool = _rows(tmp_path / "p")
    assert [r["status"] for r in pool] == ["not_identifiable"] * 2 + ["ok"] * 2
    diff = [(a["run_id"], k, a[k], b[k]) for a, b in zip(pool, serial_rows, strict=True) for k in a
            if a[k] != b[k]]
    assert diff == []  # every column but wall time, as exact strings


def test_dask_local_cluster_equals_serial(serial_rows, tmp_path):
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=False,
                                  dashboard_address=None) as cluster:
        run_sweep(CFG, tmp_path / "d", scheduler=cluster.scheduler_address, progress=False)
    dask_rows = _rows(tmp_path / "d")
    diff = [(a["run_id"], k, a[k], b[k]) for a, b in zip(dask_rows, serial_rows, strict=True) for k in a
            if a[k] != b[k]]
    assert len(dask_rows) == len(serial_rows) and diff == []

