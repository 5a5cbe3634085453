"""Video mode end to end on a tiny grid: render (H.264) -> track (OpenCV) -> fit (footage mode)."""

import math

import numpy as np
import pytest

import tracking
from synthetic_video.sweep import CameraSetup, SweepConfig, read_rows, run_sweep

pytestmark = pytest.mark.skipif(not hasattr(tracking, "track"), reason="tracking.track not available")


def test_video_sweep_records_tracking_rmse_sigma_and_coverage(tmp_path):
    setup = CameraSetup(rig="stereo", resolution=(640, 360))
    cfg = SweepConfig(mode="video", fps=(24.0,), sigma_cm=(), setups=(setup,), free=("CL0", "CD0"),
                      duration=2.2, walkers=28, steps=60, seed=1)
    res = run_sweep(cfg, tmp_path / "v", workers=1, progress=False)
    (row,) = read_rows(tmp_path / "v" / "runs.csv")
    assert row["status"] == "ok", row["message"]
    assert row["mode"] == "video" and row["setup"] == "stereo_640x360"
    rmse, sigma = float(row["track_rmse_m"]), float(row["track_sigma_m"])
    # the tracker's error against the render's ground truth, next to its own sigma: mm-level
    # on a 640 px stereo rig, and its reported sigma of the same order as the measured error
    assert 0 < rmse < 0.02 and 0 < sigma < 0.02
    assert 1 / 3 < rmse / sigma < 3
    assert float(row["t_render_s"]) > 0 and float(row["t_track_s"]) > 0 and float(row["t_fit_s"]) > 0
    for p in cfg.free:
        assert row[f"{p}_in68"] in ("0", "1") and row[f"{p}_in95"] in ("0", "1")
        lo, hi = float(row[f"{p}_p2.5"]), float(row[f"{p}_p97.5"])
        assert lo < float(row[f"{p}_p50"]) < hi
        # footage mode (initial state unknown) still lands near the truth
        assert abs(float(row[f"{p}_mean"]) - float(row[f"{p}_true"])) < 0.1 * float(row[f"{p}_true"])
    point = res.summary["points"][0]
    assert point["track_rmse_m"] == pytest.approx(rmse)
    assert math.isfinite(point["parameters"]["CL0"]["coverage95"])
    assert np.isfinite(float(row["landing_time"]))
