"""Is a rendered clip's clip-common attitude error the ellipses' per-camera direction offset?

Per clip (a render folder of ``scripts/attitude_accuracy.py``): track it, compare each camera's
measured ellipse directions (``measurements.csv``) with the truth's (``truth.csv``), and track
the same detections again with each camera's median direction offset taken off. Printed: the
smoothed attitude's clip-mean error (deg, and over its median sigma), the normalised errors'
std and RMS, with and without the offset. A truth-informed diagnosis, not a correction
``track`` can make. Usage::

    python scripts/attitude_direction_offset.py /tmp/att_acc/stereo_7_720_1 ...
"""

from __future__ import annotations

import csv
import sys
import tempfile
from pathlib import Path

import numpy as np


def _rows(path: Path) -> list[dict]:
    with path.open(newline="") as fh:
        return list(csv.DictReader(fh))


def _summary(tr, truth: dict) -> str:
    """Clip-mean error and normalised-error std / RMS of the smoothed (phi, theta)."""
    e = tr.attitude - np.array([truth[round(float(x), 6)] for x in tr.t])
    z = e / tr.attitude_sigma
    mean = e.mean(axis=0)
    return (f"clip mean {np.degrees(mean).round(3)} deg = "
            f"{(mean / np.median(tr.attitude_sigma, axis=0)).round(2)} sigma, RMS "
            f"{np.degrees(np.sqrt(np.mean(e**2, 0))).round(3)} deg, z std {z.std(0).round(2)} "
            f"RMS {np.sqrt(np.mean(z**2, 0)).round(2)}")


def direction_offsets(meas: list[dict], truth: list[dict]) -> dict[str, tuple[float, float, int]]:
    """Per camera, the measured ellipses' direction less the truth's (deg, wrapped to +-90):
    ``{camera: (median, std, detections)}``, from ``measurements.csv`` and ``truth.csv`` rows."""
    angle = {(r["camera"], int(r["frame"])): float(r["angle"]) for r in truth if r["visible"] == "1"}
    out = {}
    for cam in sorted({m["camera"] for m in meas}):
        d = np.array([(float(m["angle"]) - angle[(cam, int(m["frame"]))] + 90.0) % 180.0 - 90.0
                      for m in meas if m["camera"] == cam and m["angle"] not in ("", "nan")
                      and (cam, int(m["frame"])) in angle])
        out[cam] = (float(np.median(d)), float(d.std()), len(d))
    return out


def main(argv: list[str] | None = None) -> int:
    from tracking import track

    folders = [Path(a) for a in (sys.argv[1:] if argv is None else argv)]
    work = Path(tempfile.mkdtemp(prefix="att_dir_"))
    for f in folders:
        tru = _rows(f / "truth.csv")
        truth = {round(float(r["t"]), 6): (float(r["phi"]), float(r["theta"])) for r in tru}
        out = work / f.name
        tr = track(rig=f / "rig.json", out=out, recording=False)
        print(f"{f.name}: smoothed (phi, theta) {_summary(tr, truth)}")
        meas = _rows(out / "measurements.csv")
        offsets = direction_offsets(meas, tru)
        offset = {cam: med for cam, (med, _, _) in offsets.items()}
        for cam, (med, sd, n) in offsets.items():
            print(f"  {cam}: ellipse direction - truth: median {med:+.3f} deg, std "
                  f"{sd:.3f} deg ({n} detections)")
        fixed = work / f"{f.name}_fixed.csv"
        with fixed.open("w", newline="") as fh:
            w = csv.DictWriter(fh, fieldnames=list(meas[0]))
            w.writeheader()
            for m in meas:
                if m["angle"] not in ("", "nan"):
                    m = {**m, "angle": repr(float(m["angle"]) - offset[m["camera"]])}
                w.writerow(m)
        again = track(detections=fixed, rig=f / "rig.json", recording=False)
        print(f"  offsets taken off: smoothed {_summary(again, truth)}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
