"""``calibrate.rrd``: a calibration as a rerun recording (names from :mod:`dynamics.recording`).

Intrinsics (:func:`write_intrinsics_recording`): the camera at the origin (frustum), the board
clip (AssetVideo), every detected corner over its frame and the calibrated model's reprojection
over the used views, the board in 3D in front of the camera at each used view, and plots of each
view's sharpness (edge width, px) and RMS residual (px) over the clip's time.

Rig (:func:`write_rig_recording`): every camera's frustum in the field frame, the surveyed
points in 3D, each posed camera's video with the points as given and as reprojected, and for
each time-offset estimate its scan (cost over the ``offset`` timeline) and the epipolar
distances over flight time.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from dynamics.recording import (
    BOARD_CORNERS,
    BOARD_REPROJECTED,
    CALIBRATION_PLOTS,
    FIELD_POINTS,
    FRAME,
    OFFSET,
    POINTS_OBSERVED,
    POINTS_REPROJECTED,
    TIME,
    WORLD,
    calibration_board_path,
    calibration_plot_path,
    camera_overlay_path,
    camera_video_path,
    close_recording,
    open_recording,
)

from ..rig import Rig
from ..rrlog import log_camera, log_rig, log_video, to_rerun_pixels


def blueprint(names: list[str]) -> rrb.Blueprint:
    """3D scene | each camera's image with overlays | calibration plots."""
    views: list[Any] = [rrb.Spatial3DView(origin=WORLD, name="3D")]
    cams = [rrb.Spatial2DView(origin=camera_video_path(n), name=n) for n in names]
    if cams:
        views.append(rrb.Vertical(*cams))
    views.append(rrb.TimeSeriesView(origin=CALIBRATION_PLOTS, name="plots"))
    return rrb.Blueprint(rrb.Horizontal(*views), collapse_panels=True)


def _try_video(rec: rr.RecordingStream, camera, path: Path | None) -> None:
    if path is None or not Path(path).is_file():
        return
    try:
        log_video(rec, camera, path)
    except Exception:  # noqa: BLE001 - a codec rerun cannot embed: the overlays are still logged
        pass


def _points_over_time(rec: rr.RecordingStream, entity: str, times: list[float], frames: list[int],
                      points: list[np.ndarray], rgb: tuple[int, int, int], radius: float) -> None:
    """Per-frame 2D point sets as one column send (time and frame indexes)."""
    if not times:
        return
    lengths = [len(p) for p in points]
    pos = to_rerun_pixels(np.concatenate(points)) if sum(lengths) else np.zeros((0, 2))
    rec.send_columns(entity, indexes=[rr.TimeColumn(TIME, duration=times),
                                      rr.TimeColumn(FRAME, sequence=frames)],
                     columns=rr.Points2D.columns(positions=pos, radii=np.full(len(pos), radius),
                                                 colors=np.tile(np.asarray(rgb, dtype=np.uint8),
                                                                (len(pos), 1))).partition(lengths))


def _scalars(rec: rr.RecordingStream, entity: str, times: np.ndarray, values: np.ndarray) -> None:
    ok = np.isfinite(values)
    if ok.any():
        rec.send_columns(entity, indexes=[rr.TimeColumn(TIME, duration=np.asarray(times)[ok])],
                         columns=rr.Scalars.columns(scalars=np.asarray(values)[ok]))


def write_intrinsics_recording(path: str | os.PathLike, result, video: Path) -> None:
    """Write the recording of an intrinsics calibration.

    Parameters
    ----------
    path : path-like
    result : IntrinsicsResult
        With every view the board was found in (``detected``: used or not, with sharpness).
    video : Path
        The board clip.
    """
    detected = result.detected
    cam = result.camera.with_(time_offset=0.0)
    name = cam.name
    rec = open_recording("calibrate", path, blueprint=blueprint([name]))
    try:
        log_camera(rec, cam)
        _try_video(rec, cam, video)
        _points_over_time(rec, camera_overlay_path(name, BOARD_CORNERS), [v.t for v in detected],
                          [v.frame for v in detected], [v.uv for v in detected], (255, 60, 60), 1.5)
        used = sorted(result.views, key=lambda v: v.t)
        reproj = [v.uv - v.residuals(result.board, cam) for v in used]
        _points_over_time(rec, camera_overlay_path(name, BOARD_REPROJECTED), [v.t for v in used],
                          [v.frame for v in used], reproj, (60, 220, 60), 1.0)
        _scalars(rec, calibration_plot_path(name, "edge_width_px"), np.array([v.t for v in detected]),
                 np.array([v.edge_width for v in detected]))
        _scalars(rec, calibration_plot_path(name, "view_rms_px"), np.array([v.t for v in used]),
                 np.array([v.rms_px for v in used]))
        x0, y0, x1, y1 = result.board.squares_extent
        outline = np.array([[x0, y0, 0], [x1, y0, 0], [x1, y1, 0], [x0, y1, 0], [x0, y0, 0]])
        strips, corners = [], []
        for v in used:
            R = cv2.Rodrigues(v.rvec)[0]
            strips.append(outline @ R.T + v.tvec)
            corners.append(result.board.corners[v.ids] @ R.T + v.tvec)
        if used:
            entity = calibration_board_path(name)
            idx = [rr.TimeColumn(TIME, duration=[v.t for v in used]),
                   rr.TimeColumn(FRAME, sequence=[v.frame for v in used])]
            rec.send_columns(f"{entity}/outline", indexes=idx,
                             columns=rr.LineStrips3D.columns(strips=strips))
            rec.send_columns(f"{entity}/corners", indexes=idx,
                             columns=rr.Points3D.columns(positions=np.concatenate(corners),
                                                         radii=np.full(sum(map(len, corners)), 0.002)
                                                         ).partition([len(c) for c in corners]))
    finally:
        close_recording(rec)


def write_rig_recording(path: str | os.PathLike, rig: Rig, report: dict[str, Any]) -> None:
    """Write the recording of a rig's pose and time-offset calibration from its report.

    ``report["pose"][name]`` holds ``uv``, ``xyz``, ``reprojected``, ``frame_time`` and ``video``
    (relative to the rig's folder); ``report["time_offset"]["cameras"][name]`` holds ``scan``
    (offset s, cost px^2 pairs) and ``epipolar`` (flight time s, distance px pairs).
    """
    rec = open_recording("calibrate", path, blueprint=blueprint(rig.names))
    try:
        log_rig(rec, rig)
        poses = report.get("pose", {})
        all_xyz = [np.asarray(p["xyz"], dtype=np.float64) for p in poses.values() if p.get("xyz")]
        if all_xyz:
            xyz = np.unique(np.round(np.concatenate(all_xyz), 6), axis=0)
            rec.log(FIELD_POINTS, rr.Points3D(xyz, radii=0.05, colors=[255, 200, 0]), static=True)
        for cam in rig:
            p = poses.get(cam.name)
            if p is None:
                continue
            video = rig.video_path(cam) if cam.video else None
            _try_video(rec, cam, video)
            t = float(p.get("frame_time", cam.time_offset))
            for what, key, rgb in ((POINTS_OBSERVED, "uv", (255, 60, 60)),
                                   (POINTS_REPROJECTED, "reprojected", (60, 220, 60))):
                pts = np.asarray(p.get(key, []), dtype=np.float64).reshape(-1, 2)
                if len(pts):
                    rec.set_time(TIME, duration=t)
                    rec.log(camera_overlay_path(cam.name, what),
                            rr.Points2D(to_rerun_pixels(pts), radii=2.5, colors=[rgb]))
        for name, est in report.get("time_offset", {}).get("cameras", {}).items():
            scan = np.asarray(est.get("scan", []), dtype=np.float64).reshape(-1, 2)
            ok = np.isfinite(scan[:, 1])
            if ok.any():
                rec.send_columns(calibration_plot_path(name, "offset_scan_px2"),
                                 indexes=[rr.TimeColumn(OFFSET, duration=scan[ok, 0])],
                                 columns=rr.Scalars.columns(scalars=scan[ok, 1]))
            epi = np.asarray(est.get("epipolar", []), dtype=np.float64).reshape(-1, 2)
            if len(epi):
                _scalars(rec, calibration_plot_path(name, "epipolar_px"), epi[:, 0], epi[:, 1])
    finally:
        close_recording(rec)
