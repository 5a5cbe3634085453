"""The one place that names rerun entity paths and timelines, and opens recordings.

Every package logs its own objects into a :class:`rerun.RecordingStream` it is given, using
only the names defined here. It lives in ``dynamics`` because that is the bottom layer that
every other package may import.

Timelines
---------
``time``  : duration, seconds of flight (everywhere). Never logged with another type.
``frame`` : sequence, the frame index within one camera's video.

Entity tree
-----------
``world/truth``                     true 3D path (and disc orientation)
``world/track/raw``                 raw 3D measurements
``world/track/smoothed``            smoothed 3D track (with sigma)
``world/cameras/<name>``            Transform3D + Pinhole; ``.../video`` AssetVideo +
                                    VideoFrameReference; ``.../video/detections`` 2D overlays
``plots/<name>``                    scalar time series
``posterior/...``                   parameter traces and predictive paths
"""

from __future__ import annotations

import os
import uuid
from pathlib import Path

import rerun as rr
import rerun.blueprint as rrb

TIME = "time"
FRAME = "frame"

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


def posterior_trace_path(parameter: str) -> str:
    return f"{POSTERIOR_TRACES}/{parameter}"


def set_time(rec: rr.RecordingStream, seconds: float) -> None:
    """Set the ``time`` timeline (a duration in seconds of flight)."""
    rec.set_time(TIME, duration=float(seconds))


def set_frame(rec: rr.RecordingStream, index: int) -> None:
    """Set the ``frame`` timeline (a sequence)."""
    rec.set_time(FRAME, sequence=int(index))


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
