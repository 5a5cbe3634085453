"""Accuracy and honesty of the tracked attitude (phi, theta) on rendered footage, against truth.

Each case renders the reference throw (0.6 s, 120 fps, sensor noise 2 and motion blur unless
``clean``) with the standard stereo or single rig at a camera height, tracks it with
:func:`tracking.track` and compares the smoothed and the raw attitudes with ``truth.csv``.
Printed per case and pooled per configuration (rig, height, resolution): the cameras' opening
angles (from the truth ellipses), each camera's median direction offset of its detected
ellipses against the truth's (:func:`attitude_direction_offset.direction_offsets`), the RMS
error (deg), the median sigma (deg) and the std and RMS of the normalised errors
``(estimate - truth) / sigma``. Usage::

    python scripts/attitude_accuracy.py --keep /tmp/att_acc stereo:3:720:1 stereo:12:1080:2 ...

Each case is ``rig:height_m:resolution(540|720|1080):seed[:clean]``; without cases, a default
set (stereo at 3, 7 and 12 m and single at 3 and 7 m, 720p and 1080p, three seeds each).
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
import tempfile
import warnings
from collections import defaultdict
from pathlib import Path

import numpy as np

from dynamics import REFERENCE_THROW

sys.path.insert(0, str(Path(__file__).resolve().parent))
from attitude_direction_offset import direction_offsets  # noqa: E402

SIZES = {"540": (960, 540), "720": (1280, 720), "1080": (1920, 1080)}
DEFAULT_CASES = [f"{rig}:{h}:{res}:{seed}" for rig, hs in (("stereo", (3, 7, 12)), ("single", (3, 7)))
                 for h in hs for res in ("720", "1080") for seed in (1, 2, 3)]


def run_case(case: str, root: Path) -> dict:
    """Render (or reuse), track and compare one case; returns its errors and sigmas (rad)."""
    from synthetic_video import render_throw, single_rig, stereo_rig
    from tracking import track

    rig_name, height, res, seed, *rest = case.split(":")
    clean = rest == ["clean"]
    out = root / case.replace(":", "_")
    if not (out / "truth.csv").is_file():
        rig = (stereo_rig if rig_name == "stereo" else single_rig)(resolution=SIZES[res],
                                                                   height=float(height))
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            render_throw(REFERENCE_THROW, rig, out, duration=0.6, noise=0.0 if clean else 2.0,
                         blur=not clean, seed=int(seed), write_rrd=False, overwrite=True)
    with tempfile.TemporaryDirectory(prefix="att_acc_track_") as tmp:
        tr = track(rig=out / "rig.json", out=Path(tmp) / "track", recording=False)
        with (Path(tmp) / "track" / "measurements.csv").open(newline="") as fh:
            meas = list(csv.DictReader(fh))
    with (out / "truth.csv").open(newline="") as fh:
        rows = list(csv.DictReader(fh))
    truth = {round(float(r["t"]), 6): (float(r["phi"]), float(r["theta"])) for r in rows}
    opening = defaultdict(list)
    for r in rows:
        if r["visible"] == "1":
            opening[r["camera"]].append(float(np.degrees(np.arcsin(float(r["minor"]) / float(r["major"])))))
    res_ = {"case": case, "config": f"{rig_name} {height} m {res}p",
            "opening_deg": {c: [min(v), max(v)] for c, v in opening.items()},
            # per camera: the detected ellipses' median direction less the truth's (deg)
            "direction_offset_deg": {c: med for c, (med, _, _) in direction_offsets(meas, rows).items()}}
    for kind, t, a, s in (("smoothed", tr.t, tr.attitude, tr.attitude_sigma),
                          ("raw", tr.raw_attitude_t, tr.raw_attitude, tr.raw_attitude_sigma)):
        e = a - np.array([truth[round(float(x), 6)] for x in t])
        res_[kind] = {"e": e.tolist(), "s": s.tolist()}
    return res_


def stats(e: np.ndarray, s: np.ndarray) -> str:
    z = e / s
    return (f"RMS {np.degrees(np.sqrt(np.mean(e**2, 0))).round(3)} deg, sigma "
            f"{np.degrees(np.median(s, 0)).round(3)} deg, z std {z.std(0).round(2)} RMS "
            f"{np.sqrt(np.mean(z**2, 0)).round(2)}")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("cases", nargs="*", help="rig:height:resolution:seed[:clean] (default: a set)")
    ap.add_argument("--keep", default=None, help="keep (and reuse) renders under this folder")
    ap.add_argument("--out", default=None, help="write every case's errors (JSON)")
    args = ap.parse_args(argv)
    root = Path(args.keep) if args.keep else Path(tempfile.mkdtemp(prefix="att_acc_"))
    root.mkdir(parents=True, exist_ok=True)
    results = []
    for case in args.cases or DEFAULT_CASES:
        r = run_case(case, root)
        results.append(r)
        op = ", ".join(f"{c} {lo:.0f}-{hi:.0f}" for c, (lo, hi) in r["opening_deg"].items())
        op += " deg | ellipse direction offset " + ", ".join(
            f"{c} {d:+.3f}" for c, d in r["direction_offset_deg"].items())
        print(f"{case:22s} open {op} deg | smoothed "
              + stats(np.array(r["smoothed"]["e"]), np.array(r["smoothed"]["s"]))
              + " | raw " + stats(np.array(r["raw"]["e"]), np.array(r["raw"]["s"])), flush=True)
    print("pooled (phi, theta):")
    groups: dict[str, list[dict]] = defaultdict(list)
    for r in results:
        groups[r["config"]].append(r)
    for cfg, rs in groups.items():
        for kind in ("smoothed", "raw"):
            e = np.concatenate([np.array(r[kind]["e"]) for r in rs])
            s = np.concatenate([np.array(r[kind]["s"]) for r in rs])
            print(f"{cfg:18s} {kind:8s} ({len(rs)} clips): {stats(e, s)}")
    if args.out:
        Path(args.out).write_text(json.dumps(results))
    return 0


if __name__ == "__main__":
    sys.exit(main())
