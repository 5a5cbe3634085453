"""``render.rrd``: the rerun recording of one render (truth, cameras, videos, plots, blueprint)."""

from __future__ import annotations

import os

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from dynamics import Disc, Trajectory, log_trajectory
from dynamics.recording import (
    TIME,
    TRAJECTORY_QUANTITIES,
    TRUTH,
    WORLD,
    camera_overlay_path,
    camera_path,
    close_recording,
    open_recording,
    plot_path,
)
from tracking.camera import Camera
from tracking.rig import Rig
from tracking.rrlog import log_rig, log_video, to_rerun_pixels

TRUTH_OVERLAY = "truth"  # camera_overlay_path(name, TRUTH_OVERLAY): true 2D disc centre


def disc_with_diameter(diameter: float) -> Disc:
    """The default disc scaled to ``diameter`` (m), for drawing only."""
    import math

    return Disc(area=math.pi * diameter**2 / 4)


def render_blueprint(rig: Rig) -> rrb.Blueprint:
    """3D scene | one 2D view per camera (video + true centre) | truth plots."""
    cams = [rrb.Spatial2DView(origin=camera_path(c.name), name=c.name) for c in rig]
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Spatial3DView(origin=WORLD, name="world"),
            rrb.Vertical(*cams),
            rrb.Vertical(*[rrb.TimeSeriesView(origin=plot_path(q), name=q)
                           for q in TRAJECTORY_QUANTITIES]),
            column_shares=[2, 2, 1],
        ),
        collapse_panels=True,
    )


def log_render(path: str | os.PathLike, rig: Rig, videos: dict[str, os.PathLike],
               cameras: list[tuple[Camera, np.ndarray, np.ndarray, dict[str, np.ndarray]]],
               path_t: np.ndarray, path_xyz: np.ndarray, diameter: float) -> None:
    """Write ``render.rrd``.

    Parameters
    ----------
    path : path-like
    rig : Rig
    videos : dict
        MP4 per camera name.
    cameras : list of (camera, states (n, 12), times (n,) s, pixel truth dict)
        The true disc at every frame of every camera (3D disc, plots, 2D centres).
    path_t, path_xyz : ndarray (m,), (m, 3)
        A dense sampling of the true path, s and m (unused: the path is drawn through the
        frame-time states).
    diameter : float
        m.
    """
    rec = open_recording("render", path, blueprint=render_blueprint(rig))
    try:
        log_rig(rec, rig)
        for cam in rig:
            log_video(rec, cam, videos[cam.name])
        times, first = np.unique(np.concatenate([c[2] for c in cameras]), return_index=True)
        states = np.concatenate([c[1] for c in cameras])[first]
        # The truth, logged the same way as every other trajectory (dynamics.rrlog).
        log_trajectory(rec, Trajectory(t=times, states=states), entity=TRUTH,
                       disc=disc_with_diameter(diameter))
        for cam, _, t_cam, truth in cameras:
            ok = np.asarray(truth["visible"], dtype=bool)
            if ok.any():
                uv = to_rerun_pixels(np.column_stack([truth["u"], truth["v"]])[ok])
                rec.send_columns(camera_overlay_path(cam.name, TRUTH_OVERLAY),
                                 indexes=[rr.TimeColumn(TIME, duration=t_cam[ok])],
                                 columns=rr.Points2D.columns(positions=uv))
    finally:
        close_recording(rec)


def rrd_contents(path: str | os.PathLike) -> dict[str, set[str]]:
    """Entity path -> component columns stored in an ``.rrd`` (read back with ``rerun rrd print``).

    Paths are without the leading ``/``; blueprint entities are included.
    """
    import re
    import subprocess

    res = subprocess.run(["rerun", "rrd", "print", os.fspath(path)], capture_output=True,
                         text=True, check=True)
    found: dict[str, set[str]] = {}
    for m in re.finditer(r" - /(\S*) - data columns: \[([^\]]*)\]", res.stdout):
        found.setdefault(m.group(1), set()).update(m.group(2).split())
    return found
