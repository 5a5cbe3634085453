"""``track`` on real recordings (tests/data/realdata, MIT; see its README).

Truth is independent of the tracker: the floorball's centres labelled by hand
(tests/data/floorball_labels.csv, from difference images checked by eye), and the frames of
the bowl clip in which something falls (read off the frames).
"""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import numpy as np
import pytest

from tracking.cli import main
from tracking.detect_video import detect_video

DATA = Path(__file__).parent / "data"
REAL = DATA / "realdata"
FLIGHT = range(158, 174)  # frames the ball is in view (cut by the image edge in 158, 171-173)


def _labels() -> dict[int, dict]:
    with (DATA / "floorball_labels.csv").open() as fh:
        return {int(r["frame"]): r for r in csv.DictReader(fh)}


@pytest.fixture(scope="module")
def floorball(tmp_path_factory):
    """The floorball clip through the ``track`` command (pixel track, no rig), with the ball's
    plausible size given (it is not a disc): 640x480, 273 frames, legs walking through."""
    out = tmp_path_factory.mktemp("floorball") / "out"
    rc = main([str(REAL / "floorball_color.avi"), "--out", str(out), "--no-rrd",
               "--disc-px", "20:120"])
    assert rc == 0
    with (out / "measurements.csv").open() as fh:
        meas = {int(r["frame"]): r for r in csv.DictReader(fh)}
    return meas, json.loads((out / "track.json").read_text())


def test_floorball_is_found_in_flight_and_nothing_else_is(floorball):
    """Today's detector finds the ball in 12 of its 12 fully visible flight frames
    (the old luma-only one: 3, with 61 detections on legs and noise), nothing else."""
    meas, summary = floorball
    labels = _labels()
    in_view = [k for k, r in labels.items() if r["touches_border"] == "0"]
    found = [k for k in in_view if k in meas]
    assert len(found) >= 0.8 * len(in_view), found
    elsewhere = [k for k in meas if k not in FLIGHT]
    assert len(elsewhere) <= 5, elsewhere
    # each detection is the ball: within 6 px (a tenth of the blurred ball's length) of the label
    for k in found:
        d = math.hypot(float(meas[k]["u"]) - float(labels[k]["u"]),
                       float(meas[k]["v"]) - float(labels[k]["v"]))
        assert d < 6.0, (k, d)
    # the track starts in flight: track.json names its first frame
    ff = summary["free_flight"]["cam0"]
    assert ff["frame"] == min(meas) and ff["held_detections"] == 0


def test_a_bowl_where_nothing_moves_gives_no_detection():
    """The bowl clip (frames 180-467 of the original): objects fall in three short events; in
    the long static stretches between them nothing may be detected."""
    ct, times = detect_video(REAL / "counting_180_467.avi", name="cam0", camera=None,
                             diameter=0.27)
    assert ct.frames_read == 288 and len(times) == 288
    events = [range(4, 18), range(92, 105), range(272, 288)]  # original 184-197, 272-284, 452-
    static = [d.frame for d in ct.detections if not any(d.frame in e for e in events)]
    assert static == []
    assert np.all(np.isfinite(ct.shifts)) and np.max(np.abs(ct.shifts)) < 2.0  # a fixed webcam


def test_bad_disc_px_fails_with_one_line(tmp_path, capsys):
    for value in ("20", "90:20", "a:b"):
        rc = main([str(REAL / "floorball_color.avi"), "--out", str(tmp_path / "o"),
                   "--disc-px", value])
        err = capsys.readouterr().err.strip().splitlines()
        assert rc == 2 and len(err) == 1 and err[0].startswith("error: ") and "disc" in err[0]
        assert not (tmp_path / "o").exists()
