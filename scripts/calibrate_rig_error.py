"""The calibration's stated error carried into the track (``rig_error_px``): figures of docs/calibrate.md.

For each render seed two identical 640x360 phones (the lens of ``tests/test_calibrate_chain.py``)
film the reference throw (1.5 s at 120 fps, survey markers, libx264 ``preset="slow"``, cam1
started 12.3 ms later) and one of them a board clip (7 s at 6 fps). ``calibrate intrinsics``
runs on the board clip; then, per click seed, each camera's pose comes from marker clicks (the
true pixels plus ``--click-px`` of Gaussian error, used as clicked: ``--no-refine``, so a pose
is off by about its stated std) with cam1's true clock, and the detections (of one track with
the true rig) are tracked with that rig, with and without its ``rig_error_px``. A last row per
render is the walkthrough's flow: clicks refined in the video, ``calibrate time-offset`` from
the videos, and the track of the videos with the calibrated clocks.

Printed (markdown): per case the stated ``rig_error_px`` of each camera and the actual RMS
image shift per coordinate of the calibrated camera against the true one over the same volume
(the surveyed points' span, heights 0-3 m), the smoothed track's RMSE and the RMS of its
normalised errors against the rendered flight (axes pooled), with and without the field.

Usage: ``python scripts/calibrate_rig_error.py [--renders 5 7] [--clicks 4] [--click-px 1.5]
[--work DIR]`` (~3 minutes per render on the shared 2-core machine).
"""

from __future__ import annotations

import argparse
import csv
import json
import tempfile
from pathlib import Path

import numpy as np

from dynamics import REFERENCE_THROW
from synthetic_video import render_throw, stereo_rig
from synthetic_video.board import render_board
from synthetic_video.markers import write_clicks
from tracking import Rig, load_rig, save_rig, track
from tracking.calibrate import seen_volume
from tracking.calibrate.cli import main as calibrate

SIZE = (640, 360)
OFFSET = 0.0123
LENS = dict(dist=[-0.12, 0.05, 0.0008, -0.0005, 0.0])


def render(folder: Path, seed: int) -> dict:
    base = stereo_rig(resolution=SIZE)
    K = base[0].K.copy()
    K[0, 2] += 4.0
    K[1, 2] -= 3.0
    rig = Rig((base[0].with_(K=K, **LENS), base[1].with_(K=K, time_offset=OFFSET, **LENS)))
    throw = render_throw(REFERENCE_THROW, rig, folder / "throw", duration=1.5, markers=True,
                         seed=seed, write_rrd=False, preset="slow")
    board = render_board(rig[0].with_(fps=6.0, exposure=0.01), folder / "board", duration=7.0,
                         seed=seed + 1)
    cam = folder / "phone.json"
    assert calibrate(["intrinsics", str(board.video), "--board", "checkerboard:9x6:0.04", "--out",
                      str(cam), "--quiet", "--no-rrd"]) == 0
    save_rig(throw.rig, throw.out / "true.json")  # videos are relative to the rig file
    track(rig=throw.out / "true.json", out=folder / "true_track", recording=False)
    with (throw.out / "truth.csv").open() as fh:
        rows = [r for r in csv.DictReader(fh) if r["camera"] == "cam0"]
    truth = (np.array([float(r["t"]) for r in rows]),
             np.array([[float(r[k]) for k in "xyz"] for r in rows]))
    return {"rig": throw.rig, "throw": throw, "cam": cam, "truth": truth,
            "detections": folder / "true_track" / "measurements.csv"}


def figures(tr, truth) -> tuple[float, float]:
    """RMSE (mm) and RMS normalised error of the smoothed flight against the truth."""
    t, xyz = truth
    flying = tr.t < 1.4
    ref = np.column_stack([np.interp(tr.t[flying], t, xyz[:, i]) for i in range(3)])
    d = ref - tr.positions[flying]
    return (1000 * float(np.sqrt(np.mean(np.sum(d**2, axis=1)))),
            float(np.sqrt(np.mean((d / tr.sigma[flying]) ** 2))))


def case(sc: dict, folder: Path, seed: int, click_px: float, *, flow: bool) -> dict:
    folder.mkdir(parents=True, exist_ok=True)
    points = folder / "clicks.csv"
    write_clicks(sc["throw"].out / "markers.csv", points, click_px=click_px, seed=seed)
    path = folder / "rig.json"
    if not flow:  # the true clocks: the pose's (and lens') stated error is the only rig error
        save_rig(Rig(tuple(c.with_(R=np.eye(3), t=np.zeros(3)) for c in sc["rig"])), path)
    for c in sc["rig"]:
        assert calibrate(["pose", "--intrinsics", str(sc["cam"]), "--camera", c.name, "--points",
                          str(points), "--video", str(sc["throw"].videos[c.name]), "--out", str(path),
                          "--quiet", "--no-rrd"] + ([] if flow else ["--no-refine"])) == 0
    if flow:
        assert calibrate(["time-offset", "--rig", str(path), "--quiet", "--no-rrd"]) == 0
    rig = load_rig(path)
    report = json.loads(path.with_name("rig.calibrate.json").read_text())["pose"]
    actual = []
    for true in sc["rig"]:
        vol = seen_volume(np.array(report[true.name]["xyz"]))
        d = rig[true.name].project(vol) - true.project(vol)
        actual.append(float(np.sqrt(np.nanmean(d**2))))
    plain = folder / "plain.json"
    save_rig(Rig(tuple(c.with_(rig_error_px=0.0) for c in rig), base_dir=rig.base_dir), plain)
    if flow:  # the calibrated clocks: detections timed by this rig
        with_ = track(rig=path, out=folder / "track", recording=False)
        det = folder / "track" / "measurements.csv"
    else:
        det = sc["detections"]
        with_ = track(detections=det, rig=path, recording=False)
    without = track(detections=det, rig=plain, recording=False)
    return {"stated": [c.rig_error_px for c in rig], "actual": actual,
            "sigma_rig": with_.summary["rig_error"]["sigma_px"],
            "with": figures(with_, sc["truth"]), "without": figures(without, sc["truth"]),
            "warned_without": [w["code"] for w in without.warnings]}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--renders", type=int, nargs="+", default=[5, 7])
    p.add_argument("--clicks", type=int, default=4, help="click seeds per render")
    p.add_argument("--click-px", type=float, default=1.5)
    p.add_argument("--work", default=None)
    args = p.parse_args()
    work = Path(args.work) if args.work else Path(tempfile.mkdtemp(prefix="rig_error_px_"))
    print("| render | clicks | stated cam0 / cam1, px | actual cam0 / cam1, px | sigma_rig, px | "
          "with: RMSE mm / z | without: RMSE mm / z |")
    print("| --- | --- | --- | --- | --- | --- | --- |")
    for r in args.renders:
        sc = render(work / f"render{r}", r)
        for k in range(args.clicks + 1):
            flow = k == args.clicks
            res = case(sc, work / f"render{r}" / f"case{k}", 100 * r + k, args.click_px, flow=flow)
            label = f"seed {100 * r + k}" + (" refined + time-offset" if flow else "")
            print(f"| {r} | {label} | {res['stated'][0]:.2f} / {res['stated'][1]:.2f} | "
                  f"{res['actual'][0]:.2f} / {res['actual'][1]:.2f} | {res['sigma_rig']:.2f} | "
                  f"{res['with'][0]:.0f} / {res['with'][1]:.2f} | {res['without'][0]:.0f} / "
                  f"{res['without'][1]:.2f} |", flush=True)


if __name__ == "__main__":
    main()
