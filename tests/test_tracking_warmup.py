"""The first run's warm-up: worker processes run the back end's two kernel groups separately.

On a fresh install ``track`` has one worker compile the smoother's kernels and another the
attitude's, side by side (numba's compile holds the interpreter's lock, so only processes use
both cores). The split is what makes that pay: a worker run as ``track`` runs it, in a fresh
process, must call the attitude's kernels and none of the smoother's.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

from synthetic_video import standard_rig
from tracking import save_rig

ROOT = Path(__file__).resolve().parents[1]
PROBE = """
import sys
from tracking import attitude_fast, fast_batch, fast_filter, fast_points, load_rig, warmup
warmup._run(load_rig(sys.argv[1]), sys.argv[2])
kernels = {"attitude": (attitude_fast.forward, attitude_fast.forward_many),
           "smoother": (fast_filter.forward, fast_batch.forward_many, fast_points.raw_points)}
print(" ".join(f"{g}={sum(len(k.signatures) > 0 for k in ks)}" for g, ks in kernels.items()))
"""


def test_the_attitude_part_runs_the_attitude_kernels_and_not_the_smoothers(tmp_path):
    rig = standard_rig("stereo", resolution=(640, 360))
    save_rig(rig, tmp_path / "rig.json")
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")])}
    done = subprocess.run([sys.executable, "-c", PROBE, str(tmp_path / "rig.json"), "attitude"],
                          env=env, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr
    assert done.stdout.split() == ["attitude=2", "smoother=0"], done.stdout
