"""End to end: render -> calibrate -> track -> fit, against the same footage tracked with the true rig.

For each seed two identical cameras (the lens of ``scripts/calibrate_accuracy.py``'s ``lens``,
``k1 k2 p1 p2`` drawn per seed) stand where the standard stereo rig's cameras do. They film the
reference throw (``seed`` coefficients, 2.5 s at 120 fps, survey markers on the field, libx264
``preset="slow"``) and one of them a board clip (10 s at 10 fps). The ``calibrate`` command then
builds the rig -- intrinsics from the board clip, each pose from marker clicks (the true pixels
plus 1.5 px of Gaussian error, refined in the throw video) -- and ``track`` + ``fit`` (footage
mode, to emcee convergence as ``fit-throw`` does) run twice: on the calibrated rig and on the
true one.

Two variants:

* synchronised cameras (default): frames taken together, the raw likelihood (the calibrated one).
* ``--unsynchronised``: the second camera started a random 4-200 ms after the first and
  ``calibrate time-offset`` finds it. The tracker makes raw 3D points only from simultaneous
  frames, so neither rig gives any and both fits use the smoothed likelihood (overconfident on
  its own: the comparison between the rigs is what this variant measures).

Printed: the coverage of the 68 % / 95 % intervals of CL0 CLa CD0 CDa and the RMS of the
z-scores for each rig, and the per-seed calibration errors against their stated uncertainties.

Slow (~10 minutes per seed on the 2-core machine). Usage:
``python scripts/calibrate_end_to_end.py [--seeds 10] [--first-seed 0] [--resolution 1280x720]
[--keep DIR] [--out result.json]``; ``--merge a.json b.json`` pools earlier runs.
"""

from __future__ import annotations

import argparse
import csv
import json
import shutil
import sys
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from calibrate_accuracy import field_rig, lens  # noqa: E402

from dynamics import LITERATURE, REFERENCE_THROW  # noqa: E402
from inference import TrackData, fit  # noqa: E402
from inference.calibration import coverage_summary, covers  # noqa: E402
from synthetic_video import render_throw  # noqa: E402
from synthetic_video.board import render_board  # noqa: E402
from tracking import load_rig, track  # noqa: E402
from tracking.calibrate import rotation_error_deg  # noqa: E402
from tracking.calibrate.cli import main as calibrate  # noqa: E402

NAMES = ("CL0", "CLa", "CD0", "CDa")
TRUTH = np.array([LITERATURE["seed"].as_dict()[n] for n in NAMES])


def calibrated_rig(folder: Path, throw: Path, board: Path, seed: int, *, offset: bool
                   ) -> tuple[Path, float]:
    """Run ``calibrate`` intrinsics, pose (both cameras) and, with ``offset``, time-offset; returns
    the rig and the time taken."""
    t0 = time.perf_counter()
    cam = folder / "phone.json"
    assert calibrate(["intrinsics", str(board), "--board", "checkerboard:9x6:0.04", "--out", str(cam),
                      "--quiet", "--no-rrd"]) == 0
    rng = np.random.default_rng([seed, 13])
    points = folder / "points.csv"
    with (throw / "markers.csv").open() as src, points.open("w", newline="") as dst:
        w = csv.writer(dst)
        w.writerow(["camera", "u", "v", "X", "Y", "Z"])
        for r in csv.DictReader(src):
            w.writerow([r["camera"], float(r["u"]) + rng.normal(0, 1.5), float(r["v"]) + rng.normal(0, 1.5),
                        r["X"], r["Y"], r["Z"]])
    rig = folder / "rig.json"
    for name in ("cam0", "cam1"):
        assert calibrate(["pose", "--intrinsics", str(cam), "--camera", name, "--points", str(points),
                          "--video", str(throw / f"{name}.mp4"), "--out", str(rig), "--quiet",
                          "--no-rrd"]) == 0
    if offset:
        assert calibrate(["time-offset", "--rig", str(rig), "--quiet", "--no-rrd"]) == 0
    return rig, time.perf_counter() - t0


def fit_record(rig_path: Path, out: Path, seed: int, max_steps: int, likelihood: str) -> dict:
    tr = track(rig=rig_path, out=out, overwrite=True, recording=False)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        post = fit(TrackData.from_track(tr), likelihood=likelihood, seed=seed, max_steps=max_steps,
                   progress=False)
    return {"hits": {lvl: v.tolist() for lvl, v in
                     zip(("68", "95"), covers(post.samples[:, :4], TRUTH), strict=True)},
            "z": ((post.mean[:4] - TRUTH) / post.std[:4]).tolist(), "std": post.std[:4].tolist(),
            "converged": bool(post.converged), "median_sigma_mm": 1000 * float(np.median(tr.sigma))}


def errors(truth_rig, rig_path: Path) -> dict:
    """Calibration errors against the truth, with the stated uncertainties."""
    rig = load_rig(rig_path)
    report = json.loads(rig_path.with_name("rig.calibrate.json").read_text())
    intr = report["intrinsics"]["cam0"]
    out = {"focal_err_pct": 100 * (rig[0].K[0, 0] / truth_rig[0].K[0, 0] - 1),
           "focal_std_pct": 100 * intr["std"]["fx"] / truth_rig[0].K[0, 0],
           "pp_err_px": (rig[0].K[:2, 2] - truth_rig[0].K[:2, 2]).tolist(),
           "pp_std_px": [intr["std"]["cx"], intr["std"]["cy"]]}
    for cam in truth_rig:
        pose = report["pose"][cam.name]
        out[cam.name] = {"rot_err_deg": rotation_error_deg(rig[cam.name].R, cam.R),
                         "rot_std_deg": pose["std_rotation_deg"],
                         "centre_err_m": float(np.linalg.norm(rig[cam.name].center - cam.center)),
                         "centre_std_m": float(np.linalg.norm(pose["std_centre_m"]))}
    if "time_offset" in report:
        off = report["time_offset"]["cameras"]["cam1"]
        out["offset_err_ms"] = 1e3 * (rig["cam1"].time_offset - truth_rig["cam1"].time_offset)
        out["offset_std_ms"] = 1e3 * off["std_s"]
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--first-seed", type=int, default=0)
    ap.add_argument("--resolution", default="1280x720")
    ap.add_argument("--max-steps", type=int, default=50_000)
    ap.add_argument("--keep", default=None)
    ap.add_argument("--out", default=None)
    ap.add_argument("--merge", nargs="+", default=None)
    ap.add_argument("--unsynchronised", action="store_true",
                    help="random start offset, calibrate time-offset, smoothed likelihood")
    args = ap.parse_args(argv)
    if args.merge:
        records = [r for f in args.merge for r in json.loads(Path(f).read_text())["records"]]
        return summarise(records, args.out)
    size = tuple(int(v) for v in args.resolution.lower().split("x"))
    root = Path(args.keep) if args.keep else Path(tempfile.mkdtemp(prefix="calib_e2e_"))
    records: list[dict] = []
    try:
        for seed in range(args.first_seed, args.first_seed + args.seeds):
            t0 = time.perf_counter()
            offset = float(np.random.default_rng([seed, 17]).uniform(0.004, 0.2)) \
                if args.unsynchronised else 0.0
            likelihood = "smoothed" if args.unsynchronised else "raw"
            truth = field_rig(size, seed, offset)
            folder = root / f"seed_{seed}"
            throw = render_throw(REFERENCE_THROW, truth, folder / "throw", duration=2.5, markers=True,
                                 seed=seed, overwrite=True, write_rrd=False, preset="slow")
            board = render_board(lens(size, seed), folder / "board", duration=10.0, seed=seed,
                                 overwrite=True)
            rig, t_cal = calibrated_rig(folder, throw.out, board.video, seed, offset=args.unsynchronised)
            rec = {"seed": seed, "likelihood": likelihood, "calibration": errors(throw.rig, rig),
                   "calibrate_s": t_cal,
                   "calibrated": fit_record(rig, folder / "track_cal", seed, args.max_steps, likelihood),
                   "true": fit_record(throw.out / "rig.json", folder / "track_true", seed, args.max_steps,
                                      likelihood),
                   "seconds": time.perf_counter() - t0}
            records.append(rec)
            if args.out:
                Path(args.out).write_text(json.dumps({"records": records}, indent=1))
            print(f"seed {seed}: z calibrated {np.round(rec['calibrated']['z'], 2)} true "
                  f"{np.round(rec['true']['z'], 2)}; calibration {json.dumps(rec['calibration'])} "
                  f"({rec['seconds']:.0f} s)", file=sys.stderr, flush=True)
            if not args.keep:
                shutil.rmtree(folder, ignore_errors=True)
    finally:
        if not args.keep:
            shutil.rmtree(root, ignore_errors=True)
    return summarise(records, args.out)


def summarise(records: list[dict], out: str | None) -> int:
    summary: dict = {"records": records, "n": len(records)}
    for which in ("calibrated", "true"):
        hits = np.array([[r[which]["hits"]["68"], r[which]["hits"]["95"]] for r in records], dtype=bool)
        z = np.array([r[which]["z"] for r in records])
        cov = coverage_summary(hits, NAMES)
        summary[which] = {"coverage": cov, "z_rms": dict(zip(NAMES, np.sqrt(np.mean(z**2, 0)).tolist(),
                                                                 strict=True)),
                          "converged": int(sum(r[which]["converged"] for r in records))}
        print(f"[{which} rig] {len(records)} seeds, {summary[which]['converged']} converged")
        for lvl, row in cov.items():
            print(f"  {lvl} coverage: all {row['all']:.3f}  " + "  ".join(f"{n} {row[n]:.2f}" for n in NAMES))
        print("  z rms: " + "  ".join(f"{n} {v:.2f}" for n, v in summary[which]["z_rms"].items()))
    dz = np.array([np.abs(r["calibrated"]["z"]) - np.abs(r["true"]["z"]) for r in records])
    sem = dz.std(0, ddof=1) / np.sqrt(len(dz)) if len(dz) > 1 else np.full(4, np.nan)
    summary["paired_abs_z_difference"] = {"mean": dz.mean(0).tolist(), "sem": sem.tolist()}
    print("  paired |z| calibrated - true: " + "  ".join(
        f"{n} {m:+.2f} +- {s:.2f}" for n, m, s in zip(NAMES, dz.mean(0), sem, strict=True)))
    cal = [r["calibration"] for r in records]
    for key in [k for k in ("focal_err_pct", "offset_err_ms") if k in cal[0]]:
        zs = [c[key] / c[key.replace("err", "std")] for c in cal]
        print(f"  {key}: max |err| {max(abs(c[key]) for c in cal):.3f}, "
              f"z rms {np.sqrt(np.mean(np.square(zs))):.2f}")
    for name in ("cam0", "cam1"):
        print(f"  {name}: max rotation err {max(c[name]['rot_err_deg'] for c in cal):.3f} deg, "
              f"max centre err {100 * max(c[name]['centre_err_m'] for c in cal):.2f} cm")
    if out:
        Path(out).write_text(json.dumps(summary, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
