"""Accuracy of ``calibrate`` on rendered footage with known truth: intrinsics, pose, time offset.

* **intrinsics**: per resolution and seed, a phone-like lens (focal length, principal point a
  few pixels off centre, ``k1 k2 p1 p2`` drawn per seed, ``k3 = 0``) films a board clip
  (:func:`synthetic_video.board.render_board`: 2 DN noise, 0.8 px defocus, motion blur over a
  1/100 s exposure while the board moves); :func:`tracking.calibrate.calibrate_intrinsics`
  against the truth: focal length error (%), principal point error (px), and the error of the
  lens' undistortion field (px) -- its maximum over the whole image and over the image area the
  board's corners covered -- next to the calibration's stated standard deviations.
* **pose**: the standard stereo rig with that lens films the survey markers
  (``render_throw(markers=True)``); clicks are the true pixels plus 1.5 px of Gaussian error,
  refined (:func:`tracking.calibrate.refine_points`) and solved with the true intrinsics and
  with the calibrated ones: rotation (deg) and camera-centre (m) errors.
* **time offset**: the reference throw, 2.5 s at 120 fps, camera 1 started a random offset
  later; the offset from the disc's tracks with the true rig, and with the poses solved from
  the markers (true or calibrated intrinsics; their covariances in the stated uncertainty),
  against the truth (ms).

Slow (renders at 1280x720 and 1920x1080). Usage:
``python scripts/calibrate_accuracy.py [--seeds 5] [--resolutions 1280x720 1920x1080]
[--parts intrinsics pose offset] [--keep DIR] [--out result.json]``.
"""

from __future__ import annotations

import argparse
import json
import math
import shutil
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from dynamics import REFERENCE_THROW
from synthetic_video import render_throw, stereo_rig
from synthetic_video.board import render_board
from tracking import Camera, Rig
from tracking.calibrate import (
    PointSet,
    calibrate_intrinsics,
    estimate_time_offsets,
    field_std,
    image_grid,
    read_points,
    refine_points,
    rotation_error_deg,
    solve_pose,
    undistortion_field,
)
from tracking.pipeline import detect_all
from tracking.video import iter_frames


def lens(size: tuple[int, int], seed: int) -> Camera:
    """A phone-like camera of ``size``: ~70 deg wide, principal point off centre, k1 k2 p1 p2 drawn."""
    rng = np.random.default_rng([seed, 7])
    w, h = size
    f = 0.5 * w / math.tan(math.radians(rng.uniform(32, 38)))
    K = [[f, 0, (w - 1) / 2 + rng.normal(0, 0.01 * w)], [0, f, (h - 1) / 2 + rng.normal(0, 0.01 * h)],
         [0, 0, 1]]
    dist = [rng.uniform(-0.2, 0.1), rng.uniform(-0.1, 0.15), rng.normal(0, 8e-4), rng.normal(0, 8e-4), 0.0]
    return Camera("cam0", size, K=K, dist=dist, fps=10.0, exposure=0.01)


def covered_mask(views, grid: np.ndarray) -> np.ndarray:
    """Grid points inside the convex hull of every used corner."""
    import cv2

    pts = np.concatenate([v.uv for v in views]).astype(np.float32)
    hull = cv2.convexHull(pts)
    return np.array([cv2.pointPolygonTest(hull, (float(u), float(v)), False) >= 0 for u, v in grid])


def intrinsics_run(size, seed, root: Path, board: str) -> dict:
    truth = lens(size, seed)
    folder = root / f"board_{size[0]}_{seed}_{board.split(':')[0]}"
    t0 = time.perf_counter()
    render_board(truth, folder, board=board, duration=10.0, seed=seed, overwrite=True)
    t1 = time.perf_counter()
    res = calibrate_intrinsics(folder / "board.mp4", board)
    cam = res.camera
    grid = image_grid(size, n=33)
    err = np.linalg.norm(undistortion_field(cam, grid) - undistortion_field(truth, grid), axis=1)
    std = field_std(cam, res.covariance, grid)
    inside = covered_mask(res.views, grid)
    f_err = 100 * (cam.K[0, 0] - truth.K[0, 0]) / truth.K[0, 0]
    return {"resolution": f"{size[0]}x{size[1]}", "seed": seed, "board": board,
            "focal_err_pct": [f_err, 100 * (cam.K[1, 1] - truth.K[1, 1]) / truth.K[1, 1]],
            "pp_err_px": [cam.K[0, 2] - truth.K[0, 2], cam.K[1, 2] - truth.K[1, 2]],
            "std": res.std, "field_err_max_px": float(err.max()),
            "field_err_covered_max_px": float(err[inside].max()),
            "field_std_max_px": float(std.max()), "rms_px": res.rms_px,
            "views": len(res.views), "rejected_blurred": res.report["rejected_blurred"],
            "coverage": res.report["coverage"], "render_s": t1 - t0,
            "calibrate_s": time.perf_counter() - t1, "camera": cam.to_dict(), "truth": truth.to_dict()}


def field_rig(size, seed: int, offset: float) -> Rig:
    truth = lens(size, seed)
    base = stereo_rig(resolution=size)
    cams = [c.with_(K=truth.K, dist=truth.dist) for c in base]
    return Rig((cams[0], cams[1].with_(time_offset=offset)))


def pose_offset_run(size, seed, root: Path, calibrated: dict | None, parts) -> dict:
    rng = np.random.default_rng([seed, 11])
    offset = float(rng.uniform(0.004, 0.2))
    rig = field_rig(size, seed, offset)
    duration = 2.5 if "offset" in parts else 1 / 60
    folder = root / f"throw_{size[0]}_{seed}"
    render_throw(REFERENCE_THROW, rig, folder, duration=duration, markers=True, seed=seed,
                 overwrite=True, write_rrd=False, preset="slow")
    truth = Rig(tuple(c.with_(video=f"{c.name}.mp4") for c in rig), base_dir=folder)
    pts = read_points(folder / "markers.csv")
    out = {"resolution": f"{size[0]}x{size[1]}", "seed": seed, "true_offset_s": offset}
    posed, covs = {}, {}
    for which in ("true", "calibrated") if calibrated else ("true",):
        for cam in truth:
            p = pts[cam.name]
            gray = next(iter(iter_frames(truth.video_path(cam)))).image
            uv, ok = refine_points(gray, p.uv + rng.normal(0, 1.5, p.uv.shape))
            intr = cam if which == "true" else Camera.from_dict({**calibrated, "name": cam.name})
            res = solve_pose(intr.with_(R=np.eye(3), t=np.zeros(3)), PointSet(cam.name, uv[ok], p.xyz[ok]))
            out[f"pose_{which}_{cam.name}"] = {
                "points": int(ok.sum()), "of": len(ok),
                "rot_err_deg": rotation_error_deg(res.camera.R, cam.R),
                "centre_err_m": float(np.linalg.norm(res.camera.center - cam.center)),
                "std_rot_deg": res.std_rotation_deg, "std_centre_m": res.std_centre_m.tolist()}
            posed[(which, cam.name)] = res.camera.with_(time_offset=0.0, video=cam.video)
            covs[(which, cam.name)] = res.covariance
    if "offset" in parts:
        zero = Rig(tuple(c.with_(time_offset=0.0) for c in truth), base_dir=folder)
        meas, _ = detect_all([truth.video_path(c) for c in zero], zero)
        _, (est,) = estimate_time_offsets(zero, meas)
        out["offset_true_rig"] = {"err_ms": 1e3 * (est.time_offset - offset), "std_ms": 1e3 * est.std}
        for which in ("true", "calibrated") if calibrated else ("true",):
            posed_rig = Rig(tuple(posed[(which, n)] for n in truth.names), base_dir=folder)
            _, (est,) = estimate_time_offsets(posed_rig, meas,
                                              pose_cov={n: covs[(which, n)] for n in truth.names})
            out[f"offset_{which}_intrinsics_posed"] = {
                "err_ms": 1e3 * (est.time_offset - offset), "std_ms": 1e3 * est.std,
                "std_data_ms": 1e3 * est.std_data, "std_poses_ms": 1e3 * est.std_poses}
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument("--first-seed", type=int, default=0)
    ap.add_argument("--resolutions", nargs="+", default=["1280x720", "1920x1080"])
    ap.add_argument("--parts", nargs="+", default=["intrinsics", "pose", "offset"],
                    choices=["intrinsics", "pose", "offset"])
    ap.add_argument("--board", default="checkerboard:9x6:0.04")
    ap.add_argument("--keep", default=None)
    ap.add_argument("--out", default=None)
    args = ap.parse_args(argv)
    root = Path(args.keep) if args.keep else Path(tempfile.mkdtemp(prefix="calib_acc_"))
    records: list[dict] = []
    try:
        for text in args.resolutions:
            size = tuple(int(v) for v in text.split("x"))
            for seed in range(args.first_seed, args.first_seed + args.seeds):
                intr = None
                if "intrinsics" in args.parts:
                    rec = intrinsics_run(size, seed, root, args.board)
                    records.append({"part": "intrinsics", **rec})
                    intr = rec["camera"]
                    print(f"{text} seed {seed}: focal {rec['focal_err_pct'][0]:+.3f} %, pp "
                          f"{np.round(rec['pp_err_px'], 2)} px, field max {rec['field_err_max_px']:.3f} "
                          f"(covered {rec['field_err_covered_max_px']:.3f}, stated "
                          f"{rec['field_std_max_px']:.3f}) px, {rec['views']} views, "
                          f"render {rec['render_s']:.0f} s", file=sys.stderr, flush=True)
                if "pose" in args.parts or "offset" in args.parts:
                    rec = pose_offset_run(size, seed, root, intr, args.parts)
                    records.append({"part": "field", **rec})
                    print(f"{text} seed {seed}: " + json.dumps({k: v for k, v in rec.items()
                                                                 if k.startswith(("pose", "offset"))}),
                          file=sys.stderr, flush=True)
                if args.out:
                    Path(args.out).write_text(json.dumps({"records": records}, indent=1))
    finally:
        if not args.keep:
            shutil.rmtree(root, ignore_errors=True)
    summarise(records)
    return 0


def summarise(records: list[dict]) -> None:
    """Print the worst case of each figure per resolution."""
    for res in sorted({r["resolution"] for r in records}):
        intr = [r for r in records if r["part"] == "intrinsics" and r["resolution"] == res]
        if intr:
            print(f"{res} intrinsics ({len(intr)} clips): max |focal err| "
                  f"{max(abs(x) for r in intr for x in r['focal_err_pct']):.3f} %, max |pp err| "
                  f"{max(abs(x) for r in intr for x in r['pp_err_px']):.2f} px, max field err "
                  f"{max(r['field_err_max_px'] for r in intr):.3f} px (covered area "
                  f"{max(r['field_err_covered_max_px'] for r in intr):.3f} px)")
        field = [r for r in records if r["part"] == "field" and r["resolution"] == res]
        for which in ("true", "calibrated"):
            poses = [v for r in field for k, v in r.items() if k.startswith(f"pose_{which}_")]
            if poses:
                print(f"{res} pose ({which} intrinsics, {len(poses)} cameras): max rotation err "
                      f"{max(p['rot_err_deg'] for p in poses):.3f} deg, max centre err "
                      f"{100 * max(p['centre_err_m'] for p in poses):.2f} cm")
        for key in ("offset_true_rig", "offset_true_intrinsics_posed", "offset_calibrated_intrinsics_posed"):
            offs = [r[key] for r in field if key in r]
            if offs:
                print(f"{res} {key}: max |err| {max(abs(o['err_ms']) for o in offs):.3f} ms, "
                      f"errors {[round(o['err_ms'], 3) for o in offs]} ms, stated "
                      f"{[round(o['std_ms'], 3) for o in offs]} ms")


if __name__ == "__main__":
    sys.exit(main())
