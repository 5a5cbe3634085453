"""``track --fit``: the fit of the new track lands in the same folder and the same recording."""

from __future__ import annotations

import json
import warnings

import numpy as np
from rrdcheck import assert_rrd_verifies

from dynamics.recording import posterior_trace_path
from inference import run_fit
from synthetic_video import example_dir
from synthetic_video.rrd import rrd_contents
from tracking import load_rig, track


def test_fit_goes_into_the_track_folder_and_its_recording(tmp_path):
    rig = load_rig(example_dir() / "rig.json")
    out = tmp_path / "run"

    def extra(tr, folder, rec):  # exactly what `track --fit` passes, with a short chain
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)  # a 60-step chain is not converged
            run_fit(tr, out_dir=folder / "fit", recording=rec, steps=60, walkers=34,
                    seed=3, progress=False)

    tr = track(rig=rig, out=out, extra=extra)
    assert len(tr) > 100
    posterior = json.loads((out / "fit" / "posterior.json").read_text())
    for name in ("CL0", "CLa", "CD0", "CDa"):
        assert np.isfinite(posterior["parameters"][name]["mean"])
    assert not (out / "fit" / "fit.rrd").exists()          # one recording: track.rrd
    assert not list(tmp_path.glob(".*"))                   # no temporary folder left behind
    assert_rrd_verifies(out / "track.rrd")
    got = rrd_contents(out / "track.rrd")
    assert posterior_trace_path("CL0").lstrip("/") in got
    assert any(k.startswith("world/track/smoothed") for k in got)
