"""Log cameras, rigs and camera videos into a rerun recording stream.

Entity paths and timelines come from :mod:`dynamics.recording` only:

* ``camera_path(name)`` (``world/cameras/<name>``): ``Transform3D`` (camera -> world, i.e. the
  camera centre ``C = -R^T t`` and rotation ``R^T``) and ``Pinhole`` (``K``, image size,
  OpenCV's RDF camera axes), static.
* ``camera_video_path(name)``: ``AssetVideo`` (static) and one ``VideoFrameReference`` per
  frame on the ``time`` timeline (duration, s of flight: ``time_offset`` + container time).

Pixel coordinates: OpenCV puts pixel centres at integers, rerun at half-integers (pixel
``(0, 0)`` covers ``[0, 1]^2``). :func:`to_rerun_pixels` converts; the Pinhole's principal
point is shifted by the same half pixel so 3D points project onto the right pixels.
"""

from __future__ import annotations

import os
from typing import Any

import numpy as np
import rerun as rr

from dynamics.recording import TIME, camera_path, camera_video_path

from .camera import Camera
from .rig import Rig


def to_rerun_pixels(uv: Any) -> np.ndarray:
    """OpenCV pixel coordinates (n, 2) -> rerun 2D image coordinates (n, 2): ``uv + 0.5``."""
    return np.asarray(uv, dtype=np.float64).reshape(-1, 2) + 0.5


def log_camera(rec: rr.RecordingStream, camera: Camera) -> None:
    """Log one camera's pose (Transform3D) and intrinsics (Pinhole) as static data."""
    K = np.array(camera.K, dtype=np.float64)
    K[0, 2] += 0.5
    K[1, 2] += 0.5
    rec.log(camera_path(camera.name),
            rr.Transform3D(translation=camera.center, mat3x3=camera.R.T),
            rr.Pinhole(image_from_camera=K, resolution=list(camera.image_size),
                       camera_xyz=rr.ViewCoordinates.RDF, image_plane_distance=1.0),
            static=True)


def log_rig(rec: rr.RecordingStream, rig: Rig) -> None:
    """Log every camera of ``rig`` (frusta in the 3D view), see :func:`log_camera`."""
    for camera in rig:
        log_camera(rec, camera)


def log_video(rec: rr.RecordingStream, camera: Camera, path: str | os.PathLike) -> np.ndarray:
    """Log an H.264/AV1/VP9 MP4 as the camera's image and reference every frame on ``time``.

    Parameters
    ----------
    rec : rerun.RecordingStream
    camera : Camera
        Its ``time_offset`` (s) maps container time 0 to flight time.
    path : path-like
        The MP4 file (embedded into the recording).

    Returns
    -------
    ndarray
        Flight times (s) of the referenced frames.
    """
    entity = camera_video_path(camera.name)
    asset = rr.AssetVideo(path=os.fspath(path))
    rec.log(entity, asset, static=True)
    ts_ns = np.asarray(asset.read_frame_timestamps_nanos(), dtype=np.int64)
    times = camera.time_offset + ts_ns * 1e-9
    rec.send_columns(entity, indexes=[rr.TimeColumn(TIME, duration=times)],
                     columns=rr.VideoFrameReference.columns_nanos(ts_ns))
    return times
