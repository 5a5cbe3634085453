"""What tracking the disc in one camera's video gives: :class:`CameraTrack`."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .hypothesis import Detection

__all__ = ["CameraTrack"]


@dataclass
class CameraTrack:
    """Result of tracking the disc in one camera's video.

    Attributes
    ----------
    camera : str
    detections : list of Detection
        The disc's detections in frame order.
    frames_read : int
    last_frame : int
        Index of the last frame read (-1: none).
    rejected_blobs : int
        Measured blobs not taken as the disc.
    measured : int
        Sub-pixel blob measurements made (the expensive step).
    max_measured : int
        The most made in one frame (bounded by :data:`tracking.associate.MAX_MEASURED`).
    skipped_candidates : int
        Coarse candidates left unmeasured by the per-frame cap.
    lookback_measured : int
        Sub-pixel measurements made looking back from newly confirmed tracks (at most
        :data:`tracking.associate.MAX_MEASURED` per looked-back frame,
        :data:`tracking.associate.BACKTRACK` frames per confirmation).
    shifts : (n, 2) ndarray
        Each frame's translation against the background (where it is compared), px: the
        camera's shake and whatever else the registration aligns (a swaying tree line).
    camera_shifts : (n, 2) ndarray
        The camera's own part of ``shifts`` (:attr:`tracking.background.Foreground.camera`),
        px: what the camera moved.
    dropped_tracklets : int
        Detections of tracklets that do not continue the flight, and single jumps off it
        (:mod:`tracking.tracklets`).
    held : list of Detection
        Detections before free flight (the disc in the thrower's hand), not in ``detections``.
    free_flight : Detection or None
        The first detection in free flight (:mod:`tracking.release`).
    """

    camera: str
    detections: list[Detection] = field(default_factory=list)
    frames_read: int = 0
    last_frame: int = -1
    rejected_blobs: int = 0
    measured: int = 0
    max_measured: int = 0
    skipped_candidates: int = 0
    lookback_measured: int = 0
    shifts: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    camera_shifts: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    dropped_tracklets: int = 0
    held: list[Detection] = field(default_factory=list)
    free_flight: Detection | None = None

    @property
    def gaps(self) -> list[dict]:
        """Runs of frames without a detection between the track's ``detections`` (frame order):
        dicts of ``camera``, ``from_frame``, ``to_frame``, ``from_t``, ``to_t`` (s) and
        ``missing_frames``; and one ``at_end`` (``to_frame``, ``to_t`` None) after the last
        detection to :attr:`last_frame` if the clip goes on without the disc."""
        dets, cam = self.detections, self.camera
        out = [{"camera": cam, "from_frame": int(a.frame), "to_frame": int(b.frame),
                "from_t": float(a.t), "to_t": float(b.t), "missing_frames": int(b.frame - a.frame - 1)}
               for a, b in zip(dets[:-1], dets[1:], strict=True) if b.frame - a.frame > 1]
        if dets and self.last_frame > dets[-1].frame:
            out.append({"camera": cam, "from_frame": int(dets[-1].frame), "to_frame": None,
                        "from_t": float(dets[-1].t), "to_t": None,
                        "missing_frames": int(self.last_frame - dets[-1].frame), "at_end": True})
        return out
