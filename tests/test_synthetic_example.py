"""The shipped example footage is present, small, consistent with its truth and easy to detect."""

from __future__ import annotations

import csv

import av
import numpy as np

from synthetic_video import example_dir
from tracking import load_rig


def test_example_footage_is_small_and_consistent():
    d = example_dir()
    names = {p.name for p in d.iterdir()}
    assert {"cam0.mp4", "cam1.mp4", "rig.json", "truth.csv"} <= names
    assert sum(p.stat().st_size for p in d.iterdir()) < 3e6
    rig = load_rig(d / "rig.json")
    assert rig.names == ["cam0", "cam1"]
    with open(d / "truth.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    for cam in rig:
        truth = [r for r in rows if r["camera"] == cam.name]
        with av.open(str(rig.video_path(cam))) as c:
            frames = [f for f in c.decode(video=0)]
        assert len(frames) == len(truth) == round(2.5 * cam.fps)
        assert (frames[0].width, frames[0].height) == cam.image_size
        assert all(r["visible"] == "1" for r in truth)  # the stereo rig sees the whole flight
        # the disc is the brightest thing in view: the brightest pixel is on it
        for k in (30, 150, 250):
            g = frames[k].to_ndarray(format="rgb24").astype(float) @ [0.299, 0.587, 0.114]
            v, u = np.unravel_index(np.argmax(g), g.shape)
            r = truth[k]
            assert np.hypot(u - float(r["u"]), v - float(r["v"])) < float(r["major"]) / 2 + 2
