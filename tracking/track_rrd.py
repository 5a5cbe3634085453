"""``track.rrd``: the tracking result as a rerun recording (names from :mod:`dynamics.recording`).

* cameras (frusta) and their videos via :mod:`tracking.rrlog` (AssetVideo + frame references),
* 2D detections over each image: centre points and the fitted ellipse as a closed line strip,
* raw 3D points (radius = mean sigma) and the smoothed track as sigma ellipsoids, on ``time``,
* the measured attitude: the disc as a tilted circle with its normal, posed over ``time``,
* scalar plots: RMS reprojection error (px), smoothed sigma per axis (m), and the attitude
  ``phi``, ``theta`` with their sigma (deg) over time,
* a blueprint: the 3D scene, one 2D view per camera, and the plots.
"""

from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from dynamics.recording import (
    PLOTS,
    TIME,
    TRACK_RAW,
    TRACK_SMOOTHED,
    WORLD,
    camera_overlay_path,
    camera_video_path,
    close_recording,
    disc_normal_path,
    disc_path,
    disc_rim_path,
    open_recording,
    plot_path,
)

from .rig import Rig


def blueprint(names: list[str]) -> rrb.Blueprint:
    """3D scene | each camera's video with overlays | plots."""
    history = rrb.VisibleTimeRange(TIME, start=rrb.TimeRangeBoundary.infinite(),
                                   end=rrb.TimeRangeBoundary.cursor_relative())
    views = [rrb.Spatial3DView(origin=WORLD, name="3D", time_ranges=[history])]
    cams = [rrb.Spatial2DView(origin=camera_video_path(n), name=n) for n in names]
    if cams:
        views.append(rrb.Vertical(*cams))
    views.append(rrb.TimeSeriesView(origin=PLOTS, name="plots"))
    return rrb.Blueprint(rrb.Horizontal(*views), collapse_panels=True)


def _ellipse(u: float, v: float, major: float, minor: float, angle: float, n: int = 32) -> np.ndarray:
    """Closed polyline (n+1, 2) of an ellipse; ``angle`` = minor-axis direction (deg)."""
    if not all(math.isfinite(x) for x in (major, minor, angle)):
        return np.empty((0, 2))
    a = math.radians(angle - 90.0)
    s = np.linspace(0, 2 * math.pi, n + 1)
    ca, sa = math.cos(a), math.sin(a)
    x, y = 0.5 * major * np.cos(s), 0.5 * minor * np.sin(s)
    return np.column_stack([u + ca * x - sa * y, v + sa * x + ca * y])


def _colors(rgb: list[int], n: int) -> np.ndarray:
    """One RGB colour repeated for ``n`` rows, uint8 (n, 3)."""
    return np.tile(np.asarray(rgb, dtype=np.uint8), (n, 1))


def _log_attitude(rec: rr.RecordingStream, track) -> None:
    """The smoothed attitude: a rim circle and normal arrow (static, disc-plane frame) under a
    Transform3D over ``time`` (translation the position, rotation ``R^T``: plane -> lab), and the
    angles with their sigma as plots (deg)."""
    from scipy.spatial.transform import Rotation

    from dynamics import Disc
    from dynamics.rrlog import body_to_lab_rotations

    ok = np.all(np.isfinite(track.attitude), axis=1)
    if not ok.any():
        return
    radius = Disc().radius
    a = np.linspace(0.0, 2.0 * math.pi, 49)
    rec.log(disc_rim_path(TRACK_SMOOTHED), rr.LineStrips3D(
        [np.column_stack([radius * np.cos(a), radius * np.sin(a), np.zeros_like(a)])],
        colors=[[40, 200, 255]], radii=[0.004]), static=True)
    rec.log(disc_normal_path(TRACK_SMOOTHED), rr.Arrows3D(
        vectors=[[0.0, 0.0, 2.0 * radius]], colors=[[40, 200, 255]], radii=[0.004]), static=True)
    states = np.zeros((int(ok.sum()), 12))
    states[:, 6:8] = track.attitude[ok]              # phi, theta; no spin angle (gamma = 0)
    quats = Rotation.from_matrix(body_to_lab_rotations(states)).as_quat()
    at = [rr.TimeColumn(TIME, duration=track.t[ok])]
    rec.send_columns(disc_path(TRACK_SMOOTHED), indexes=at,
                     columns=rr.Transform3D.columns(translation=track.positions[ok], quaternion=quats))
    sig = np.degrees(track.attitude_sigma[ok])
    for i, name in enumerate(("phi", "theta")):
        rec.send_columns(plot_path("attitude", f"{name}_deg"), indexes=at,
                         columns=rr.Scalars.columns(scalars=np.degrees(track.attitude[ok, i])))
        rec.send_columns(plot_path("attitude", f"sigma_{name}_deg"), indexes=at,
                         columns=rr.Scalars.columns(scalars=sig[:, i]))


def write_recording(path: str | os.PathLike, track, meas: list, rig: Rig | None,
                    videos: list[Path], *, extra=None) -> None:
    """Write ``track.rrd`` for a :class:`Track` and its 2D measurements.

    ``extra(rec)``, if given, logs more into the open stream before it is closed.
    """
    from . import rrlog

    names = rig.names if rig is not None else sorted({m.camera for m in meas})
    rec = open_recording("track", path, blueprint=blueprint(names))
    try:
        if rig is not None:
            rrlog.log_rig(rec, rig)
            for cam, vid in zip(rig, videos, strict=False):
                try:
                    rrlog.log_video(rec, cam, vid)
                except Exception:  # noqa: BLE001 - a codec rerun cannot embed: overlays still logged
                    pass
        # Everything over time is sent as columns (one call per entity, not one per row: a
        # 2.5 s stereo clip has ~1,100 rows, and per-row logging cost more than the smoothing).
        for cam in names:
            rows = [m for m in meas if m.camera == cam]
            if not rows:
                continue
            t = np.array([m.t for m in rows], dtype=np.float64)
            uv = rrlog.to_rerun_pixels([[m.u, m.v] for m in rows])
            rec.send_columns(camera_overlay_path(cam, "detections"),
                             indexes=[rr.TimeColumn(TIME, duration=t)],
                             columns=rr.Points2D.columns(positions=uv, radii=np.full(len(rows), 2.0),
                                                         colors=_colors([255, 40, 40], len(rows))))
            ells = [(m.t, _ellipse(m.u, m.v, m.major, m.minor, m.angle)) for m in rows]
            ells = [(tk, e) for tk, e in ells if len(e)]
            if ells:
                rec.send_columns(camera_overlay_path(cam, "ellipse"),
                                 indexes=[rr.TimeColumn(TIME, duration=[tk for tk, _ in ells])],
                                 columns=rr.LineStrips2D.columns(
                                     strips=[rrlog.to_rerun_pixels(e) for _, e in ells],
                                     colors=_colors([255, 220, 0], len(ells))))
        if len(track):
            sig = track.sigma
            n = len(track)
            rec.send_columns(TRACK_SMOOTHED, indexes=[rr.TimeColumn(TIME, duration=track.t)],
                             columns=rr.Ellipsoids3D.columns(
                                 centers=track.positions, half_sizes=np.maximum(sig, 1e-4),
                                 colors=_colors([40, 200, 255], n),
                                 fill_mode=[rr.components.FillMode.Solid] * n))
            rs = track.raw_sigma
            if len(track.raw_t):
                rec.send_columns(TRACK_RAW, indexes=[rr.TimeColumn(TIME, duration=track.raw_t)],
                                 columns=rr.Points3D.columns(
                                     positions=track.raw_positions,
                                     radii=np.maximum(np.mean(rs, axis=1), 1e-3),
                                     colors=_colors([255, 120, 0], len(track.raw_t))))
            times = rr.TimeColumn(TIME, duration=track.t)
            for i, ax in enumerate("xyz"):
                rec.send_columns(plot_path("track", f"sigma_{ax}_m"), indexes=[times],
                                 columns=rr.Scalars.columns(scalars=sig[:, i]))
            if track.attitude is not None:
                _log_attitude(rec, track)
            reproj = getattr(track, "_reprojection", None)
            if reproj is not None and np.any(np.isfinite(reproj)):
                ok = np.isfinite(reproj)
                rec.send_columns(plot_path("track", "reprojection_px"),
                                 indexes=[rr.TimeColumn(TIME, duration=track.t[ok])],
                                 columns=rr.Scalars.columns(scalars=reproj[ok]))
        if extra is not None:
            extra(rec)
    finally:
        close_recording(rec)
