"""The files a calibration writes, and the summaries that go into them.

For an output rig file ``NAME.json`` (``cam.json`` from ``calibrate intrinsics``, ``rig.json``
from ``calibrate pose`` / ``time-offset``) the report is ``NAME.calibrate.json`` and the
recording ``NAME.calibrate.rrd`` beside it. The report accumulates: ``{"intrinsics": {camera:
...}, "pose": {camera: ...}, "time_offset": {...}, "warnings": [...]}``; a later step on the same
rig replaces only its own camera's (or step's) entry, and ``calibrate pose`` copies the camera's
intrinsics entry from the intrinsics file's report.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from ..camera import Camera
from ..report import warning
from .covariance import field_std, image_grid

#: Coverage of the image below which a board clip is flagged.
MIN_COVERAGE = 0.6
#: Largest board tilt below which a board clip is flagged, degrees.
MIN_TILT_DEG = 25.0
#: Time-offset standard deviation above which an estimate is flagged, s.
MAX_OFFSET_STD = 0.002


def report_path(out: str | Path) -> Path:
    """``NAME.calibrate.json`` beside the rig file ``NAME.json``."""
    out = Path(out)
    return out.with_name(f"{out.stem}.calibrate.json")


def recording_path(out: str | Path) -> Path:
    """``NAME.calibrate.rrd`` beside the rig file ``NAME.json``."""
    out = Path(out)
    return out.with_name(f"{out.stem}.calibrate.rrd")


def jsonable(x: Any) -> Any:
    """Numbers, arrays and containers as JSON values (non-finite floats -> null)."""
    if isinstance(x, dict):
        return {str(k): jsonable(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return jsonable(x.tolist())
    if isinstance(x, np.integer | np.bool_):
        return x.item()
    if isinstance(x, float | np.floating):
        return float(x) if math.isfinite(float(x)) else None
    return x


def load_report(path: str | Path) -> dict[str, Any]:
    """The report beside a rig file (``{}`` if there is none or it is unreadable)."""
    p = report_path(path)
    if not p.is_file():
        return {}
    try:
        data = json.loads(p.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError):
        return {}
    return data if isinstance(data, dict) else {}


def write_json(path: Path, data: dict[str, Any]) -> None:
    path.write_text(json.dumps(jsonable(data), indent=2) + "\n")


def collect_warnings(report: dict[str, Any]) -> list[dict[str, Any]]:
    """Every entry's ``warnings`` of a report, in step order (intrinsics, pose, time offset)."""
    out = []
    for step in ("intrinsics", "pose"):
        for entry in report.get(step, {}).values():
            out.extend(entry.get("warnings", []))
    out.extend(report.get("time_offset", {}).get("warnings", []))
    return out


def intrinsics_summary(result) -> dict[str, Any]:
    """The report entry of an :class:`IntrinsicsResult` (with its ``warnings``)."""
    cam: Camera = result.camera
    grid = image_grid(cam.image_size)
    mstd = field_std(cam, result.covariance, grid)
    from .intrinsics import tilt_deg

    entry = {
        **result.report,
        "K": cam.K, "dist": cam.dist, "rms_px": result.rms_px, "std": result.std,
        "covariance": {"parameters": ["fx", "fy", "cx", "cy", "k1", "k2", "p1", "p2", "k3"],
                       "matrix": result.covariance},
        # first-order std of the lens' undistortion over a grid covering the whole image
        "mapping_std_px": {"max": float(mstd.max()), "rms": float(np.sqrt(np.mean(mstd**2)))},
        "views": [{"frame": v.frame, "t": v.t, "corners": len(v.ids), "rms_px": v.rms_px,
                   "edge_width_px": v.edge_width, "tilt_deg": tilt_deg(v)} for v in result.views],
    }
    warns = []
    if entry["coverage"] < MIN_COVERAGE:
        warns.append(warning(
            "calibrate_coverage", f"the board's corners reached only {100 * entry['coverage']:.0f} % "
            "of the image; film it again moving it into the corners and edges of the frame",
            camera=cam.name, coverage=entry["coverage"]))
    if entry["tilt_deg"]["max"] < MIN_TILT_DEG:
        warns.append(warning(
            "calibrate_tilt", f"the board was tilted at most {entry['tilt_deg']['max']:.0f} deg; "
            "tilt it 30-45 deg towards and away from the camera for a reliable focal length",
            camera=cam.name, tilt_deg=entry["tilt_deg"]["max"]))
    if result.rms_px > 1.0:
        warns.append(warning(
            "calibrate_residuals", f"RMS reprojection error {result.rms_px:.2f} px is high; check the "
            "board spec and that the board is flat", camera=cam.name, rms_px=result.rms_px))
    entry["warnings"] = warns
    return entry


def pose_summary(pose, *, refined: bool, dropped: list[int], video: str | None, frame: int | None,
                 frame_time: float | None) -> dict[str, Any]:
    """The report entry of a :class:`PoseResult` (with its ``warnings``)."""
    pts = pose.points
    entry = {
        "points": len(pts.xyz), "rms_px": pose.rms_px, "std_rotation_deg": pose.std_rotation_deg,
        "std_centre_m": pose.std_centre_m, "centre_m": pose.camera.center, "R": pose.camera.R,
        "covariance": {"parameters": ["rx", "ry", "rz", "tx", "ty", "tz"], "matrix": pose.covariance},
        "t": pose.camera.t, "uv": pts.uv, "xyz": pts.xyz, "reprojected": pts.uv - pose.residuals,
        "residuals_px": np.linalg.norm(pose.residuals, axis=1), "refined": refined,
        "refine_failed_lines": dropped, "video": video, "frame": frame, "frame_time": frame_time,
    }
    warns = []
    if dropped:
        warns.append(warning(
            "calibrate_refine_failed", f"camera {pose.camera.name}: no corner found near the points "
            f"on line(s) {', '.join(map(str, dropped))} of the points file; they were left out "
            "(click closer to the target's centre, or use --no-refine)", camera=pose.camera.name))
    if pose.rms_px > 2.0:
        warns.append(warning(
            "calibrate_pose_residuals", f"camera {pose.camera.name}: the surveyed points reproject "
            f"{pose.rms_px:.1f} px RMS from where they were clicked; check the points' coordinates "
            "and that each row's pixel is that point", camera=pose.camera.name, rms_px=pose.rms_px))
    if video is None:
        warns.append(warning(
            "calibrate_no_video", f"camera {pose.camera.name}: no --video, so its fps "
            f"({pose.camera.fps:g}) comes from the intrinsics file (the board clip) and the rig names "
            "no video; give the throw video to set both", camera=pose.camera.name))
    entry["warnings"] = warns
    return entry


def pose_covariances(report: dict[str, Any]) -> dict[str, np.ndarray]:
    """The ``(rvec, t)`` covariance (6, 6) of every camera posed in a report."""
    out = {}
    for name, entry in report.get("pose", {}).items():
        m = entry.get("covariance", {}).get("matrix")
        if m is not None:
            out[name] = np.asarray(m, dtype=np.float64)
    return out


def offset_summary(results, *, reference: str) -> dict[str, Any]:
    """The report entry of time-offset estimates (:class:`PairOffset` list, with ``warnings``)."""
    cams = {}
    warns = []
    for r in results:
        cams[r.camera] = {"time_offset": r.time_offset, "std_s": r.std, "std_data_s": r.std_data,
                          "std_poses_s": r.std_poses, "shift_s": r.shift, "pairs": r.pairs,
                          "rms_px": r.rms_px, "scan": r.curve, "epipolar": r.epipolar}
        if r.std > MAX_OFFSET_STD:
            why = ("the camera poses" if r.std_poses > r.std_data else "the detections: the disc "
                   "moved mostly along the cameras' epipolar lines")
            warns.append(warning(
                "calibrate_offset_uncertain", f"camera {r.camera}: the time offset is uncertain "
                f"(std {1000 * r.std:.1f} ms), mostly from {why}; more surveyed points, or a throw "
                "across both views, pin it better", camera=r.camera, std_s=r.std))
    return {"reference": reference, "cameras": cams, "warnings": warns}
