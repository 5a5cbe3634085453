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

from dynamics.userwarnings import warning

from ..camera import Camera
from .covariance import field_std, image_grid
from .pose import HEIGHT_M, projection_std_px, seen_volume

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


def stated_error(pose, intrinsics: dict[str, Any] | None) -> dict[str, Any]:
    """The calibration's stated 1-sigma error of a posed camera's projection, px per image
    coordinate: the camera's ``rig_error_px`` and its parts (the report's ``rig_error_px``).

    ``pose_px``: the pose covariance propagated to the image of points over the volume above
    the surveyed points (their x-y span, heights 0 to :data:`HEIGHT_M`;
    :func:`projection_std_px`). ``intrinsics_px``: the intrinsics' ``mapping_std_px`` RMS (a
    length over the image, so / sqrt 2 per coordinate), where the intrinsics came from
    ``calibrate intrinsics`` (``intrinsics``: their report entry; 0 otherwise). ``total_px`` is
    the two in quadrature.
    """
    vol = seen_volume(pose.points.xyz)
    pose_px = projection_std_px(pose.camera, pose.covariance, vol)
    mapping = (intrinsics or {}).get("mapping_std_px", {}).get("rms")
    intr_px = float(mapping) / math.sqrt(2.0) if mapping is not None else 0.0
    return {"total_px": math.hypot(pose_px, intr_px), "pose_px": pose_px, "intrinsics_px": intr_px,
            "intrinsics_from": "mapping_std_px" if mapping is not None else None,
            "volume_m": {"x": [vol[:, 0].min(), vol[:, 0].max()], "y": [vol[:, 1].min(), vol[:, 1].max()],
                         "z": [0.0, HEIGHT_M]}}


def image_speed_px_s(meas, camera: str) -> float:
    """The disc's typical image speed in ``camera``, px/s: the median over consecutive
    detections (at most 2.5 frame intervals apart) of ``|d(u, v)| / dt`` (0 with fewer than
    two). The median keeps a stray detection's jump out."""
    pts = sorted((m.t, m.u, m.v) for m in meas if m.camera == camera)
    if len(pts) < 2:
        return 0.0
    a = np.asarray(pts, dtype=np.float64)
    dt = np.diff(a[:, 0])
    ok = dt > 0
    if not ok.any():
        return 0.0
    ok &= dt <= 2.5 * np.median(dt[ok])
    return float(np.median(np.hypot(*np.diff(a[:, 1:], axis=0)[ok].T) / dt[ok]))


def time_error_px(meas, camera: str, std_s: float) -> float:
    """The image error, px per coordinate, of a clock known to ``std_s`` (s): the disc's image
    speed in ``camera`` (:func:`image_speed_px_s`) times ``std_s``, / sqrt 2 (the motion's
    error shared by the two image coordinates)."""
    return image_speed_px_s(meas, camera) * float(std_s) / math.sqrt(2.0)


def offset_error(meas, result, camera: Camera, report: dict[str, Any]) -> dict[str, Any]:
    """A camera's ``rig_error_px`` with its time offset's std added (the report's
    ``time_offset.cameras.<camera>.rig_error_px``).

    ``time_px``: the offset's std as an image error (:func:`time_error_px`); ``before_px``: the pose step's
    ``total_px`` from the report (the camera's own ``rig_error_px`` where the report has no pose
    of it); ``total_px``: the two in quadrature (``before_px`` alone where the offset's std is
    not finite; ``time_px`` is then null).
    """
    speed = image_speed_px_s(meas, result.camera)
    time_px = time_error_px(meas, result.camera, result.std)
    pose = report.get("pose", {}).get(result.camera, {}).get("rig_error_px")
    before = float(pose["total_px"]) if pose is not None else camera.rig_error_px
    total = math.hypot(before, time_px) if math.isfinite(time_px) else before
    return {"total_px": total, "before_px": before, "time_px": time_px,
            "image_speed_px_s": speed, "before_from": "pose" if pose is not None else "rig"}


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
