"""The field-scene table of ``docs/detection.md``: detection rate, wrong detections, free flight,
3D error and honesty of ``track`` on the realistic ``field`` scene, and where frames are lost.

Renders each clip as ``tests/test_tracking_field.py`` does (0.5 s of flight after a 0.3 s
hold, cameras 1.2 m high, the default ``FieldScene``), tracks it, and compares with the
renderer's ``truth.csv``:

* rate: share of the frames with the whole disc in view, in flight and not hidden (occluded
  < 5 %) where it is detected (by a detection that is not wrong);
* wrong: detections off the truth (shake removed) by more than max(3 px, half the disc's
  length; its whole length within 0.05 s of the release, where it touches the hand);
* held: detections of the disc while in the hand (should be 0);
* free flight from: ``track.json``'s first free-flight frame per camera (the release frame);
* 3D RMSE of the smoothed track against the truth and the std of its normalised errors.

With ``--lost`` it also lists, per camera, the runs of in-view frames without a detection
(frames, time after the release, and the largest occlusion within 3 frames before the run).

Usage: ``python scripts/field_detection.py [--work DIR] [--clips NAME ...] [--lost]`` (renders
are kept in DIR, default a temporary folder, and reused when present).
"""

from __future__ import annotations

import argparse
import csv
import json
import tempfile
from pathlib import Path

import numpy as np

from dynamics import DEFAULT_DISC, REFERENCE_THROW
from synthetic_video import FieldScene, render_throw, single_rig, stereo_rig
from tracking import load_rig, track
from tracking.detect_video import detect_video

HOLD = 0.3  # s in the thrower's hand
CLIPS = {  # name: (rig maker, resolution, seed)
    "stereo720-3": (stereo_rig, (1280, 720), 3),
    "stereo720-7": (stereo_rig, (1280, 720), 7),
    "stereo1080-8": (stereo_rig, (1920, 1080), 8),
    "stereo1080-5": (stereo_rig, (1920, 1080), 5),
    "mono1080-5": (single_rig, (1920, 1080), 5),
    "mono720-3": (single_rig, (1280, 720), 3),
    "mono720-7": (single_rig, (1280, 720), 7),
    "mono1080-8": (single_rig, (1920, 1080), 8),
}


def in_view(r: dict, size: tuple[int, int]) -> bool:
    """The whole disc inside the image, in flight, not hidden (as tests/test_tracking_field)."""
    w, h = size
    u, v, a = float(r["u"]), float(r["v"]), float(r["major"]) / 2
    return (r["held"] == "0" and r["visible"] == "1" and float(r["occluded"]) < 0.05
            and a < u < w - 1 - a and a < v < h - 1 - a)


def runs(frames: list[int]) -> list[tuple[int, int]]:
    """Consecutive runs ``(first, last)`` of sorted frame indices."""
    out: list[tuple[int, int]] = []
    for f in frames:
        if out and f == out[-1][1] + 1:
            out[-1] = (out[-1][0], f)
        else:
            out.append((f, f))
    return out


def per_camera(clip: Path) -> list[dict]:
    """Each camera's flight detections by :func:`tracking.detect_video` alone (for a clip that
    ``track`` cannot recover in 3D), as rows of ``measurements.csv``'s ``camera, frame, u, v``."""
    rig = load_rig(clip / "rig.json")
    rows = []
    for cam in rig.cameras:
        ct, _ = detect_video(clip / cam.video, name=cam.name, camera=cam,
                             diameter=DEFAULT_DISC.diameter, time_offset=cam.time_offset)
        rows += [{"camera": cam.name, "frame": d.frame, "u": d.blob.u, "v": d.blob.v}
                 for d in ct.detections]
    return rows


def measure(name: str, work: Path, *, lost: bool = False) -> dict:
    make, size, seed = CLIPS[name]
    clip = work / name
    if not (clip / "truth.csv").exists():
        render_throw(REFERENCE_THROW, make(resolution=size, height=1.2), clip, duration=0.5,
                     scene="field", seed=seed, write_rrd=False, field=FieldScene(hold=HOLD))
    out = work / f"{name}-out"
    row: dict = {"clip": name}
    with (clip / "truth.csv").open() as fh:
        truth = list(csv.DictReader(fh))
    T = {(r["camera"], int(r["frame"])): r for r in truth}
    try:
        tr = track([], rig=clip / "rig.json", out=out, recording=False, overwrite=True)
        with (out / "measurements.csv").open() as fh:
            meas = list(csv.DictReader(fh))
    except Exception as exc:  # noqa: BLE001 (a clip that cannot be tracked is a table row)
        tr, meas = None, per_camera(clip)
        row["error"] = str(exc).splitlines()[0][:60]
    summary = json.loads((out / "track.json").read_text()) if (out / "track.json").exists() else {}
    cams = sorted({r["camera"] for r in truth})
    release = min(int(r["frame"]) for r in truth if r["held"] == "0")
    found = set()  # frames with a detection of the disc (a wrong one does not count)
    wrong, held = {c: 0 for c in cams}, 0
    for m in meas:
        r = T[(m["camera"], int(m["frame"]))]
        err = np.hypot(float(m["u"]) - (float(r["u"]) - float(r["jitter_u"])),
                       float(m["v"]) - (float(r["v"]) - float(r["jitter_v"])))
        share = 1.0 if float(r["t"]) < 0.05 else 0.5
        bad = bool(err >= max(3.0, share * float(r["major"])))
        wrong[m["camera"]] += bad
        if not bad:
            found.add((m["camera"], int(m["frame"])))
        held += r["held"] != "0"
    row.update(release=release, wrong=wrong, held=held, rate={}, lost={},
               free_flight={c: (summary.get("free_flight", {}).get(c) or {}).get("frame")
                            for c in cams})
    for cam in cams:
        rows = [r for r in truth if r["camera"] == cam and in_view(r, size)]
        row["rate"][cam] = sum((cam, int(r["frame"])) in found for r in rows) / max(1, len(rows))
        miss = sorted(int(r["frame"]) for r in rows if (cam, int(r["frame"])) not in found)
        row["lost"][cam] = [
            (a, b, round(float(T[(cam, a)]["t"]), 3),
             max(float(T[(cam, f)]["occluded"]) for f in range(max(0, a - 3), a + 1)))
            for a, b in runs(miss)]
    if tr is not None and len(cams) > 1:
        by_t = {round(float(r["t"]), 6): [float(r[k]) for k in "xyz"] for r in truth}
        e = np.array([by_t[round(float(t), 6)] for t in tr.t]) - tr.positions
        row["rmse_mm"] = 1e3 * float(np.sqrt(np.mean(np.sum(e**2, axis=1))))
        row["z_std"] = float(np.std(e / tr.sigma))
    elif tr is not None:  # single camera: the depth comes from the apparent size
        by_t = {round(float(r["t"]), 6): [float(r[k]) for k in "xyz"] for r in truth}
        e = np.array([by_t[round(float(t), 6)] for t in tr.t]) - tr.positions
        row["rmse_mm"] = 1e3 * float(np.sqrt(np.mean(np.sum(e**2, axis=1))))
        row["z_std"] = float(np.std(e / tr.sigma))
    if lost:
        for cam in cams:
            print(f"{name} {cam} release {release}: lost", row["lost"][cam])
    return row


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--work", type=Path, help="folder for the renders (kept, reused)")
    ap.add_argument("--clips", nargs="*", default=list(CLIPS), choices=list(CLIPS))
    ap.add_argument("--lost", action="store_true", help="list the runs of missed frames")
    args = ap.parse_args()
    work = args.work or Path(tempfile.mkdtemp(prefix="field_detection_"))
    work.mkdir(parents=True, exist_ok=True)
    print("| clip | rate per camera | wrong | held | free flight from (release) | 3D RMSE | "
          "norm. error std |")
    print("| --- | --- | --- | --- | --- | --- | --- |")
    for name in args.clips:
        r = measure(name, work, lost=args.lost)
        rate = " / ".join(f"{v:.2f}" for v in r["rate"].values())
        ff = " / ".join(str(v) for v in r["free_flight"].values())
        rmse = f"{r['rmse_mm']:.1f} mm" if "rmse_mm" in r else r.get("error", "-")
        z = f"{r['z_std']:.2f}" if "z_std" in r else "-"
        wrong = " / ".join(str(v) for v in r["wrong"].values())
        print(f"| {name} | {rate} | {wrong} | {r['held']} | {ff} ({r['release']}) | {rmse} | {z} |",
              flush=True)


if __name__ == "__main__":
    main()
