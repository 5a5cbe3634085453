"""``render.rrd``: the rerun recording of one render (truth, cameras, videos, plots, blueprint)."""

from __future__ import annotations

import os

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from dynamics.recording import (
    PLOTS,
    TIME,
    TRUTH,
    TRUTH_DISC,
    TRUTH_DISC_RIM,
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

from .disc_image import rim_points

TRUTH_OVERLAY = "truth"  # camera_overlay_path(name, TRUTH_OVERLAY): true 2D disc centre


def render_blueprint(rig: Rig) -> rrb.Blueprint:
    """3D scene | one 2D view per camera (video + true centre) | truth plots."""
    cams = [rrb.Spatial2DView(origin=camera_path(c.name), name=c.name) for c in rig]
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Spatial3DView(origin=WORLD, name="world"),
            rrb.Vertical(*cams),
            rrb.TimeSeriesView(origin=PLOTS, name="truth"),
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
        A dense sampling of the true path, s and m (the 3D line).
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
        keep = (path_t >= min(times[0], 0.0)) & (path_t <= times[-1])
        rec.log(TRUTH, rr.LineStrips3D([path_xyz[keep]], colors=[[255, 200, 40]], radii=0.01),
                static=True)
        rec.send_columns(TRUTH_DISC, indexes=[rr.TimeColumn(TIME, duration=times)],
                         columns=rr.Points3D.columns(positions=states[:, 0:3]))
        rims = rim_points(states, diameter)[:, ::2]  # every other rim point is plenty in 3D
        for t, rim in zip(times, rims, strict=True):
            rec.set_time(TIME, duration=float(t))
            rec.log(TRUTH_DISC_RIM, rr.LineStrips3D([np.vstack([rim, rim[:1]])],
                                                         colors=[[240, 90, 40]], radii=0.004))
        speed = np.linalg.norm(states[:, 3:6], axis=1)
        for name, values in (("z", states[:, 2]), ("speed", speed), ("phi", states[:, 6]),
                             ("theta", states[:, 7])):
            rec.send_columns(plot_path("truth", name), indexes=[rr.TimeColumn(TIME, duration=times)],
                             columns=rr.Scalars.columns(scalars=values))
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
