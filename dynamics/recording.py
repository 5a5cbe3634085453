"""The one place that names rerun entity paths and timelines, and opens recordings.

Every package logs its own objects into a :class:`rerun.RecordingStream` it is given, using
only the names defined here. It lives in ``dynamics`` because that is the bottom layer that
every other package may import.

Timelines
---------
``time``  : duration, seconds of flight (everywhere). Never logged with another type.
``frame`` : sequence, the frame index within one camera's video.
``step``  : sequence, the emcee step index (posterior parameter traces).
``offset``: duration, a candidate camera time offset, s (``calibrate.rrd``'s scan only).

Entity tree
-----------
``world/truth``                     true trajectory: ``.../path`` line strip, ``.../disc``
                                    Transform3D + ellipsoid (``.../disc/marker`` spin mark)
``world/track/raw``                 raw 3D measurements
``world/track/smoothed``            smoothed 3D track (with sigma); ``.../disc`` the measured
                                    attitude: Transform3D (disc plane -> lab) over ``time``,
                                    ``.../disc/rim`` circle and ``.../disc/normal`` arrow
``world/cameras/<name>``            Transform3D + Pinhole; ``.../video`` AssetVideo +
                                    VideoFrameReference; ``.../video/detections`` 2D overlays
``plots/<name>``                    scalar time series (``plots/<quantity>/<trajectory>``)
``posterior/...``                   parameter traces and predictive paths
``posterior/warnings``              the fit's warnings (a markdown text document)
``world/calibration/...``           surveyed points, boards seen in an intrinsics clip
``plots/calibration/<name>/...``    calibration residuals, sharpness, time-offset scan
"""

from __future__ import annotations

import os
import uuid
from pathlib import Path

import rerun as rr
import rerun.blueprint as rrb

TIME = "time"
FRAME = "frame"
STEP = "step"

WORLD = "world"
TRUTH = "world/truth"
TRUTH_DISC = "world/truth/disc"
TRACK_RAW = "world/track/raw"
TRACK_SMOOTHED = "world/track/smoothed"
CAMERAS = "world/cameras"
PLOTS = "plots"
POSTERIOR = "posterior"
POSTERIOR_TRACES = "posterior/traces"
POSTERIOR_PREDICTIVE = "world/posterior/predictive"
POSTERIOR_WARNINGS = "posterior/warnings"


def camera_path(name: str) -> str:
    """Entity of a camera (Transform3D + Pinhole)."""
    return f"{CAMERAS}/{name}"


def camera_video_path(name: str) -> str:
    """Entity of a camera's image plane: AssetVideo + VideoFrameReference."""
    return f"{camera_path(name)}/video"


def camera_overlay_path(name: str, what: str) -> str:
    """2D overlays over a camera image, e.g. ``what="detections"`` or ``"truth"``."""
    return f"{camera_video_path(name)}/{what}"


def plot_path(*parts: str) -> str:
    """Scalar plot entity ``plots/<part>/<part>...``."""
    return "/".join((PLOTS, *parts))


def trajectory_line_path(entity: str) -> str:
    """3D path (line strip) of a trajectory logged under ``entity`` (e.g. ``world/truth``)."""
    return f"{entity}/path"


def disc_path(entity: str) -> str:
    """The disc body (Transform3D + flat ellipsoid) of a trajectory; ``TRUTH_DISC`` for truth."""
    return f"{entity}/disc"


def disc_rim_path(entity: str) -> str:
    """The disc's rim circle (child of :func:`disc_path`)."""
    return f"{disc_path(entity)}/rim"


def disc_normal_path(entity: str) -> str:
    """The disc's normal arrow (child of :func:`disc_path`)."""
    return f"{disc_path(entity)}/normal"


def disc_marker_path(entity: str) -> str:
    """A radial mark painted on the disc (child of :func:`disc_path`) that shows its spin."""
    return f"{disc_path(entity)}/marker"


def trajectory_label(entity: str) -> str:
    """Short label of a trajectory entity: ``world/truth`` -> ``truth``."""
    prefix = f"{WORLD}/"
    label = entity[len(prefix):] if entity.startswith(prefix) else entity
    return label.replace("/", "_")


#: Scalar quantities of a trajectory, each plotted under ``plots/<quantity>/<label>`` so that
#: several trajectories (truth, track, fit) share one plot per quantity.
TRAJECTORY_QUANTITIES: tuple[str, ...] = ("z", "speed", "alpha")


def quantity_plot_path(quantity: str, entity: str) -> str:
    """Scalar series of one trajectory quantity: ``plots/<quantity>/<label of entity>``."""
    return plot_path(quantity, trajectory_label(entity))


def posterior_trace_path(parameter: str) -> str:
    """Scalar trace of one fitted parameter (logged on the ``step`` timeline)."""
    return f"{POSTERIOR_TRACES}/{parameter}"


def posterior_predictive_path(what: str = "paths") -> str:
    """3D posterior-predictive paths (``what="paths"``) or the posterior-mean path (``"mean"``)."""
    return f"{POSTERIOR_PREDICTIVE}/{what}"


def set_time(rec: rr.RecordingStream, seconds: float) -> None:
    """Set the ``time`` timeline (a duration in seconds of flight)."""
    rec.set_time(TIME, duration=float(seconds))


def set_frame(rec: rr.RecordingStream, index: int) -> None:
    """Set the ``frame`` timeline (a sequence)."""
    rec.set_time(FRAME, sequence=int(index))


def set_step(rec: rr.RecordingStream, index: int) -> None:
    """Set the ``step`` timeline (a sequence: emcee step index)."""
    rec.set_time(STEP, sequence=int(index))


def open_recording(application_id: str, path: str | os.PathLike, *,
                   blueprint: rrb.BlueprintLike | None = None) -> rr.RecordingStream:
    """A new recording stream that saves to ``path`` (an ``.rrd`` file).

    ``blueprint`` (a :mod:`rerun.blueprint` layout) is stored as the default layout, so
    ``rerun FILE.rrd`` opens on it. Call :func:`close_recording` when done.
    """
    rec = rr.RecordingStream(application_id=f"disctrack_{application_id}",
                             recording_id=uuid.uuid4())
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    rec.save(os.fspath(path), default_blueprint=blueprint)
    rec.log(WORLD, rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
    return rec


def close_recording(rec: rr.RecordingStream) -> None:
    """Flush and disconnect a recording stream opened by :func:`open_recording`."""
    rec.flush()
    rec.disconnect()


# --- camera-sweep curves (added for synthetic_video.sweep; additive) -------------------------
#: Duration timeline of the sweep curves: the camera's frame interval 1/fps, seconds.
#: (Frame rates such as 7.5 fps are not integers, so no sequence timeline fits; a frame
#: interval is a genuine duration.) Only ``sweep.rrd`` uses it.
FRAME_INTERVAL = "frame_interval"
SWEEP_PLOTS = "plots/sweep"


def sweep_plot_path(condition: str, parameter: str, what: str) -> str:
    """Scalar series of a sweep: ``plots/sweep/<condition>/<parameter>/<what>``.

    ``condition`` (e.g. ``sigma=5cm``) is reduced to ``[A-Za-z0-9_-]`` for the entity path.
    """
    safe = "".join(c if c.isalnum() or c in "_-" else "_" for c in condition)
    return f"{SWEEP_PLOTS}/{safe}/{parameter}/{what}"


def set_frame_interval(rec: rr.RecordingStream, fps: float) -> None:
    """Set the ``frame_interval`` timeline to ``1 / fps`` seconds (a duration)."""
    rec.set_time(FRAME_INTERVAL, duration=1.0 / float(fps))


# --- calibration (added for tracking.calibrate; additive) -------------------------------------
#: Duration timeline of the time-offset scan in ``calibrate.rrd``: a candidate ``time_offset``
#: of a camera, s (it is no flight time, so it gets a timeline of its own).
OFFSET = "offset"
#: Surveyed field points (3D, world frame) used for camera poses.
FIELD_POINTS = "world/calibration/points"
#: Overlay names under :func:`camera_overlay_path`: detected board corners, the calibrated
#: model's reprojection of them, clicked/refined surveyed points and their reprojection.
BOARD_CORNERS = "board_corners"
BOARD_REPROJECTED = "board_reprojected"
POINTS_OBSERVED = "points"
POINTS_REPROJECTED = "points_reprojected"
CALIBRATION_PLOTS = "plots/calibration"


def calibration_board_path(name: str) -> str:
    """The board (3D, in front of camera ``name`` at the origin) at each used view of an intrinsics clip."""
    return f"{WORLD}/calibration/boards/{name}"


def calibration_plot_path(name: str, what: str) -> str:
    """Scalar series of a calibration: ``plots/calibration/<camera>/<what>``."""
    return f"{CALIBRATION_PLOTS}/{name}/{what}"
