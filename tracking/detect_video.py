"""Run detection and association over one camera's video, streaming.

Background samples (colour, :class:`tracking.background.BackgroundModel`): every 4th of the
first 25 frames (a bounded look-ahead buffer), then a ring of every 8th frame that refreshes
the model every 48 frames from the last 9 samples (72 frames). Memory is constant in clip
length (at most 25 full frames are held). Each frame is compared with the model after its gain
(exposure drift, flicker) and shift (camera shake) against the model are measured; detections
are in the model's image frame (the pose its samples share: a shaking camera's mean pose over
the 72 frames), and the shifts are summarised for ``track.json``. The frames are compared and
the disc followed where the background's texture aligns with the frame
(:attr:`~tracking.background.Foreground.shift`: a smooth error of a swaying tree line harms
neither); the accepted detections are then moved into the model's frame by the camera's own
shift (:attr:`~tracking.background.Foreground.camera`: 0 along an axis the scene does not fix).
"""

from __future__ import annotations

import dataclasses
import math
import os
from collections import deque
from collections.abc import Callable

import numpy as np

from dynamics.userwarnings import warning

from .associate import DiscAssociator, min_relative_speed
from .background import BackgroundModel
from .camera import Camera
from .camera_track import CameraTrack
from .detect import axes_from_moments
from .release import free_flight_start
from .tracklets import drop_jumps
from .video import iter_frames

WARMUP = 25
WARMUP_STEP = 4
RING_STEP = 8
RING_SIZE = 9
REFRESH_EVERY = 48


NEAREST_M, FARTHEST_M = 2.0, 150.0  # range of the disc from a calibrated camera, m
MAX_DISC_ACCEL = 3 * 9.81  # m/s^2: a flying disc's largest acceleration (gravity, lift, drag)


def size_range_px(camera: Camera | None, diameter: float, image_size: tuple[int, int]
                  ) -> tuple[float, float]:
    """Plausible full major axis of the disc, px: at 2-150 m with a rig (nearer, it is a blur
    across the lens; a person walking past there is larger than a disc), else image-based."""
    w, h = image_size
    if camera is None:
        return 4.0, 0.5 * min(w, h)
    f = 0.5 * (camera.K[0, 0] + camera.K[1, 1])
    return max(3.0, f * diameter / FARTHEST_M), min(0.9 * min(w, h), f * diameter / NEAREST_M)


def detect_video(path: str | os.PathLike, *, name: str, camera: Camera | None, diameter: float,
                 time_offset: float = 0.0, disc_px: tuple[float, float] | None = None,
                 on_frame: Callable[[int], None] | None = None) -> tuple[CameraTrack, np.ndarray]:
    """Detect the disc in every frame of one video.

    Parameters
    ----------
    path : path-like
        Video file.
    name : str
        Camera name (for reports).
    camera : Camera or None
        Calibrated camera (sets the plausible disc size), or None without a rig.
    diameter : float
        Disc diameter, m.
    time_offset : float
        Flight time of the first frame, s (frame time = offset + container pts time).
    disc_px : (float, float), optional
        Plausible full major axis of the disc in this video, px (instead of the rig's range).
    on_frame : callable, optional
        Called with the frame index after each frame (progress bars).

    Returns
    -------
    (CameraTrack, ndarray)
        Accepted detections with gaps/counts (``CameraTrack.shifts``: each frame's measured
        image shift, px), and every frame's flight time (s).
    """
    frames = iter_frames(path, colour=True)
    assoc: DiscAssociator | None = None
    buffer: list = []
    ring: deque = deque(maxlen=RING_SIZE)
    bg: BackgroundModel | None = None
    times: list[float] = []
    shifts: list[tuple[float, float]] = []  # each frame's against its background model, px
    camera_shifts: list[tuple[float, float]] = []  # the camera's own part of it, px

    def run(fr) -> None:
        t = time_offset + fr.t
        times.append(t)
        fg = bg.compare(fr.image, fr.planes)
        shifts.append(fg.shift)
        camera_shifts.append(fg.camera)
        assoc.process(fr.index, t, fg)
        if fr.index % RING_STEP == 0:
            ring.append((fr.image.copy(), tuple(p.copy() for p in fr.planes)))
        if fr.index > WARMUP and fr.index % REFRESH_EVERY == 0 and len(ring) == RING_SIZE:
            _refresh(list(ring))
        if on_frame is not None:
            on_frame(fr.index)

    def _refresh(samples) -> None:
        nonlocal bg
        bg = BackgroundModel([s[0] for s in samples], chroma=[s[1] for s in samples])

    def _start(samples) -> None:
        nonlocal assoc
        _refresh([(b.image, b.planes) for b in samples])
        h, w = buffer[0].image.shape[:2]
        size = disc_px if disc_px is not None else size_range_px(camera, diameter, (w, h))
        assoc = DiscAssociator(name, size_range=size, min_rel_speed=min_relative_speed(diameter),
                               max_accel=MAX_DISC_ACCEL / diameter)

    for fr in frames:
        if bg is None:
            buffer.append(fr)
            if len(buffer) < WARMUP:
                continue
            _start(buffer[::WARMUP_STEP])
            for b in buffer:
                run(b)
            buffer = []
        else:
            run(fr)
    if bg is None:  # clip shorter than the warm-up
        _start(buffer[:: max(1, len(buffer) // 7)])
        for b in buffer:
            run(b)
    result = assoc.finish()
    result.shifts = np.asarray(shifts, dtype=float).reshape(-1, 2)
    result.camera_shifts = np.asarray(camera_shifts, dtype=float).reshape(-1, 2)
    _split_release(result, max_accel=MAX_DISC_ACCEL / diameter)
    sway = result.shifts - result.camera_shifts  # each frame's translation less the camera's
    for det in result.detections + result.held:  # followed where the texture aligns: moved
        du, dv = (float(x) for x in sway[det.frame])  # by the camera's own shift instead of that
        if du or dv:
            det.blob = dataclasses.replace(det.blob, u=det.blob.u + du, v=det.blob.v + dv)
    return result, np.asarray(times)


def _split_release(ct: CameraTrack, *, max_accel: float) -> None:
    """Move the detections before free flight (:func:`tracking.release.free_flight_start`)
    from ``ct.detections`` to ``ct.held`` (and the flight's jumps, judged again without the
    hand's motion: :func:`tracking.tracklets.drop_jumps`); ``ct.free_flight`` is the first one
    after. ``max_accel``: a flying disc's largest image acceleration, its lengths / s^2."""
    dets = ct.detections
    if not dets:
        return
    k = free_flight_start(np.array([d.t for d in dets]), np.array([[d.blob.u, d.blob.v] for d in dets]),
                          np.array([d.blob.major for d in dets]), accel_lengths=max_accel)
    ct.held = sorted(ct.held + dets[:k], key=lambda d: d.frame)
    if k:  # judged against the flight alone (the hand's motion hid a jump at its start)
        free = drop_jumps(dets[k:])
        ct.dropped_tracklets += len(dets) - k - len(free)
        ct.detections = free
    ct.free_flight = ct.detections[0]


SHAKE_WARN_PX = 1.5  # camera shake (largest shift against the background) worth a warning, px
SHAKE_MAX_FRACTION = 0.02  # of the image width: beyond this the camera moves too much to track


def shift_summary(shifts: np.ndarray) -> dict[str, float]:
    """``rms`` and ``max`` (px) of per-frame image shifts ``(n, 2)``."""
    mag = np.hypot(*shifts.T) if len(shifts) else np.zeros(1)
    return {"rms": float(np.sqrt(np.mean(mag**2))), "max": float(np.max(mag))}


def camera_shake(name: str, camera_shifts: np.ndarray, width: int
                 ) -> tuple[dict[str, float], list[dict]]:
    """Summary (:func:`shift_summary`, px) of one camera's shake, each frame's own shift of the
    camera against its background model (:attr:`CameraTrack.camera_shifts`: not what the
    registration aligns of a swaying tree line), and its warnings: ``camera_motion`` above
    :data:`SHAKE_WARN_PX`, ``camera_moves_too_much`` above :data:`SHAKE_MAX_FRACTION` of the
    image ``width`` (px)."""
    summary = shift_summary(camera_shifts)
    peak, rms = summary["max"], summary["rms"]
    warnings = []
    if peak > SHAKE_MAX_FRACTION * width:
        warnings.append(warning(
            "camera_moves_too_much", f"camera {name} moves by up to {peak:.0f} px during the clip: "
            "too much to track against a background; fix the camera (tripod) and film again",
            camera=name, max_shift_px=peak))
    elif peak > SHAKE_WARN_PX:
        warnings.append(warning(
            "camera_motion", f"camera {name} shakes by up to {peak:.1f} px (rms {rms:.1f} px); "
            "detections were registered to the background, but check that the tripod is firm",
            camera=name, max_shift_px=peak, rms_shift_px=rms))
    return summary, warnings


def deblurred_axes(track: CameraTrack, exposure: float) -> list[tuple[float, float, float, float]]:
    """Major/minor axes (px), major-axis direction (deg) and apparent size (px, the outline's
    major axis, :attr:`Blob.size`) with motion blur removed.

    A blur of image displacement ``l`` (px, = image velocity x exposure) convolves the disc with
    a segment, adding ``l l^T / 12`` to its second moments: ``M_disc = M - l l^T / 12`` (applied
    to the coverage moments and to the outline's). The image velocity comes from central
    differences of neighbouring detections.
    """
    dets = track.detections
    out = []
    n = len(dets)
    for i, d in enumerate(dets):
        b = d.blob
        plain = (b.major, b.minor, b.angle, b.size if math.isfinite(b.size) else b.major)
        if exposure <= 0 or n < 2:
            out.append(plain)
            continue
        j0, j1 = max(0, i - 1), min(n - 1, i + 1)
        if j0 == j1 or dets[j1].t == dets[j0].t or dets[j1].frame - dets[j0].frame > 3:
            out.append(plain)
            continue
        vel = np.array([dets[j1].blob.u - dets[j0].blob.u, dets[j1].blob.v - dets[j0].blob.v]) \
            / (dets[j1].t - dets[j0].t)
        ell = vel * exposure
        axes = _deblurred(b.m_uu, b.m_uv, b.m_vv, ell)
        if axes is None:
            out.append(plain)
            continue
        outline = _deblurred(b.s_uu, b.s_uv, b.s_vv, ell)
        out.append((*axes, outline[0] if outline is not None else plain[3]))
    return out


def _deblurred(muu: float, muv: float, mvv: float, ell: np.ndarray) -> tuple[float, float, float] | None:
    """:func:`axes_from_moments` of ``M - l l^T / 12``; None if that is not positive definite."""
    muu, muv, mvv = muu - ell[0] ** 2 / 12, muv - ell[0] * ell[1] / 12, mvv - ell[1] ** 2 / 12
    if not (muu > 0 and mvv > 0 and muu * mvv - muv * muv > 0):
        return None
    return axes_from_moments(muu, muv, mvv)


def direction_of(angle_deg: float) -> tuple[float, float]:
    """Unit image vector along the major axis at ``angle_deg`` (+u towards +v)."""
    a = math.radians(angle_deg)
    return math.cos(a), math.sin(a)
