"""``track``: videos (or external 2D detections) -> smoothed 3D track with honest sigma.

Steps: per-camera streaming detection and gated association (:mod:`tracking.detect_video`),
then the back end (:mod:`tracking.back_end`: removal of the perspective shift of each
detection's centroid, pixel-measurement fusion with estimated noise and RTS smoothing, the
disc's attitude from its ellipses), outputs written atomically (:mod:`tracking.outputs`).
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from . import outputs
from .back_end import Measurement, disc_diameter, one_camera_fallback, shares_a_time, smooth_measurements
from .checks import trailing_loss_warning
from .clock import check_clocks
from .detect_video import camera_shake, deblurred_axes, detect_video, shift_summary
from .noise_fit import SIGMA_RIG_RANGE
from .rig import Rig, check_rig, load_rig
from .smoother import NoConsistentViewsError
from .track_result import Track
from .triangulate import SIZE_SYSTEMATIC, Observation
from .video import probe_video
from .warmup import announce_first_compile, start_warmup


class DiscNotFoundError(ValueError):
    """No camera found the disc (the summary is still written)."""


def resolve_inputs(videos: Sequence[str | os.PathLike], rig: Rig | str | os.PathLike | None
                   ) -> tuple[list[Path], Rig | None]:
    """Check videos against the rig (count and image size); videos default to the rig's."""
    if rig is not None and not isinstance(rig, Rig):
        rig = load_rig(rig)
    paths = [Path(v) for v in videos]
    if not paths and rig is not None:
        missing = [c.name for c in rig if c.video is None]
        if missing:
            raise ValueError(f"no VIDEO given and rig camera(s) {', '.join(missing)} name no video")
        paths = [rig.video_path(c) for c in rig]
    if not paths:
        raise ValueError("give at least one VIDEO (or a --rig whose cameras name their videos)")
    if rig is not None and len(rig) != len(paths):
        raise ValueError(f"the rig has {len(rig)} camera(s) ({', '.join(rig.names)}) but "
                         f"{len(paths)} video(s) were given; give one video per camera, in rig order")
    for i, p in enumerate(paths):
        info = probe_video(p)
        if rig is not None:
            cam = rig[i]
            if (info.width, info.height) != tuple(cam.image_size):
                raise ValueError(f"video {p} is {info.width}x{info.height} but rig camera {cam.name} "
                                 f"has image_size {cam.image_size[0]}x{cam.image_size[1]}")
    return paths, rig


def detect_all(paths: list[Path], rig: Rig | None, *, progress: bool = False,
               disc_px: tuple[float, float] | None = None
               ) -> tuple[list[Measurement], dict[str, Any]]:
    """Detect the disc in each video; returns the measurements (free flight only) and
    per-camera counts, the free flight's first frame, the camera shake and warnings
    (``disc_px``: the disc's plausible major axis, px, instead of the rig's range)."""
    from tqdm import tqdm

    diameter = disc_diameter()
    meas: list[Measurement] = []
    info: dict[str, Any] = {"frames_read": {}, "detections": {}, "gaps": [], "rejected_blobs": {},
                            "videos": {}, "frame_times": {}, "free_flight": {}, "camera_shift_px": {},
                            "image_shift_px": {}, "warnings": []}
    for i, p in enumerate(paths):
        cam = rig[i] if rig is not None else None
        name = cam.name if cam is not None else f"cam{i}"
        n_hint = (probe_video(p).n_frames or None) if progress else None  # bar length only
        bar = tqdm(total=n_hint, desc=f"track {name}", unit="frame", leave=False) if progress \
            else None
        try:
            ct, times = detect_video(p, name=name, camera=cam, diameter=diameter,
                                     time_offset=cam.time_offset if cam is not None else 0.0,
                                     disc_px=disc_px,
                                     on_frame=None if bar is None else lambda _k, bar=bar: bar.update(1))
        finally:
            if bar is not None:
                bar.close()
        axes = deblurred_axes(ct, cam.exposure if cam is not None else 0.0)
        for d, (major, minor, major_dir, size) in zip(ct.detections, axes, strict=True):
            if d.blob.partial:  # its outline may miss part of the disc: no size for depth
                size = float("nan")
            meas.append(Measurement(t=d.t, camera=name, frame=d.frame, u=d.blob.u, v=d.blob.v,
                                    major=major, minor=minor, angle=(major_dir + 90.0) % 180.0,
                                    size=size))
        info["frames_read"][name] = ct.frames_read
        info["detections"][name] = len(ct.detections)
        info["rejected_blobs"][name] = ct.rejected_blobs
        info["gaps"].extend(ct.gaps)
        info["videos"][name] = str(p)
        info["frame_times"][name] = times
        ff = ct.free_flight
        info["free_flight"][name] = None if ff is None else {
            "frame": int(ff.frame), "t": float(ff.t), "held_detections": len(ct.held)}
        summary, warnings = camera_shake(name, ct.camera_shifts, probe_video(p).width)
        info["camera_shift_px"][name] = summary  # what the camera moved
        info["image_shift_px"][name] = shift_summary(ct.shifts)  # where frames were compared
        info["warnings"].extend(warnings)
    return meas, info


def _summary_base(rig: Rig | None, info: dict[str, Any]) -> dict[str, Any]:
    return {
        "cameras": rig.names if rig is not None else list(info.get("frames_read", {})),
        "videos": info.get("videos", {}),
        "frames_read": info.get("frames_read", {}),
        "detections": info.get("detections", {}),
        "rejected_blobs": info.get("rejected_blobs", {}),
        "gaps": info.get("gaps", []),
        "free_flight": info.get("free_flight", {}),
        "camera_shift_px": info.get("camera_shift_px", {}),
        "image_shift_px": info.get("image_shift_px", {}),
    }


def track(videos: Sequence[str | os.PathLike] = (), *, rig: Rig | str | os.PathLike | None = None,
          out: str | os.PathLike | None = None, progress: bool = False,
          detections: str | os.PathLike | None = None, fps: float | None = None,
          overwrite: bool = False, recording: bool = True, extra=None,
          size_systematic: float = SIZE_SYSTEMATIC, rig_error: float = 0.0,
          disc_px: tuple[float, float] | None = None) -> Track:
    """Track the disc: videos (or a detections CSV) -> :class:`Track`.

    Parameters
    ----------
    videos : sequence of path-like
        One video per rig camera, in rig order (default: the rig's own ``video`` entries).
    rig : Rig or path, optional
        Calibrated cameras; without it only the pixel track is produced.
    out : path-like, optional
        Output folder (``track.csv``, ``measurements.csv``, ``track.json``, ``track.rrd``);
        written to a temporary folder and renamed into place when complete.
    progress : bool
        Show a tqdm bar per video (stderr).
    detections : path-like, optional
        External 2D detections (``measurements.csv`` layout; ``t, camera, u, v`` required, or
        ``frame`` with ``fps``) instead of videos; needs ``rig``.
    fps : float, optional
        Frame rate for ``frame``-indexed detections, frames/s.
    overwrite : bool
        Replace an existing ``out`` folder.
    recording : bool
        Write ``track.rrd``.
    extra : callable, optional
        ``extra(track, folder, rec)`` runs inside the temporary output folder with the open
        ``track.rrd`` stream before it is renamed into place (``track --fit`` uses it).
    size_systematic : float
        Single camera only: standard deviation of the apparent size's relative error common to
        the clip (the disc's visible outline against its true diameter; default 0.03), included
        in every position's covariance as :func:`tracking.triangulate.size_scale_covariance`.
    rig_error : float
        Two or more cameras: a rig error (px, each camera coordinate) that sigma includes at
        least, e.g. the calibration's reprojection RMS; the data can show only the part of a
        rig error that crosses the epipolar lines (see ``docs/rig_errors.md``). Default 0: the
        rig error the data show, if any. A rig whose cameras state their calibration's error
        (``rig_error_px``, written by ``calibrate pose``) raises it to their RMS
        (:attr:`Rig.stated_rig_error`); ``track.json``'s ``rig_error`` says which was used.
    disc_px : (float, float), optional
        The disc's plausible full major axis in the videos, px (instead of the rig's range
        of 2-150 m, or the image-based one without a rig).

    Returns
    -------
    Track
        Smoothed track (empty 3D arrays without a rig) with ``summary`` (its ``warnings``: the
        rig's sanity and the track's consistency, :mod:`tracking.checks`).

    Raises
    ------
    ValueError
        Bad input (message says what to fix); :class:`DiscNotFoundError` if no detection.
    """
    if not (math.isfinite(size_systematic) and 0.0 <= size_systematic < 0.5):
        raise ValueError(f"size_systematic must be a fraction in [0, 0.5), got {size_systematic}")
    if not (math.isfinite(rig_error) and 0.0 <= rig_error <= SIGMA_RIG_RANGE[1]):
        raise ValueError(f"rig_error must be a pixel error in [0, {SIGMA_RIG_RANGE[1]:g}] px, "
                         f"got {rig_error}")
    if disc_px is not None and not (len(disc_px) == 2 and all(math.isfinite(x) for x in disc_px)
                                    and 1.0 <= disc_px[0] < disc_px[1]):
        raise ValueError(f"disc_px must be MIN:MAX px with 1 <= MIN < MAX, got {disc_px}")
    if out is not None:
        outputs.check_target(out, overwrite=overwrite)
    if progress and rig is not None:
        announce_first_compile()
    if detections is not None:
        if rig is None:
            raise ValueError("--detections needs --rig (3D recovery needs calibrated cameras)")
        if not isinstance(rig, Rig):
            rig = load_rig(rig)
        rig_warnings = check_rig(rig)
        meas = outputs.read_detections(detections, rig=rig, fps=fps)
        info: dict[str, Any] = {"detections": {}, "frames_read": {}}
        for m in meas:
            info["detections"][m.camera] = info["detections"].get(m.camera, 0) + 1
        paths: list[Path] = []
        source = {"detections": str(detections)}
    else:
        paths, rig = resolve_inputs(videos, rig)
        rig_warnings = check_rig(rig) if rig is not None else []
        warm = start_warmup(rig) if rig is not None else None  # overlaps the video reading
        meas, info = detect_all(paths, rig, progress=progress, disc_px=disc_px)
        if warm is not None:
            warm.join()
        source = {}
    summary = {**source, **_summary_base(rig, info), "warnings": rig_warnings}
    summary["warnings"].extend(info.get("warnings", []))
    summary["detections_total"] = len(meas)
    n_frames = sum(summary["frames_read"].values()) if summary["frames_read"] else 0
    summary["detection_rate"] = (len(meas) / n_frames) if n_frames else None

    if not meas:
        summary["mode"] = "none"
        summary["message"] = "the disc was never found"
        tr = Track.empty(summary)
        if out is not None:
            outputs.write_outputs(out, tr, meas, None, rig, paths, overwrite=overwrite,
                                  recording=False)
        where = f"; summary written to {Path(out) / 'track.json'}" if out is not None else ""
        what = ", ".join(map(str, paths)) or "the detections"
        raise DiscNotFoundError(f"the disc was never found in {what}{where}")
    if rig is None:
        summary["mode"] = "pixels"
        summary["message"] = "3D needs --rig: only the pixel track (measurements.csv) was written"
        tr = Track.empty(summary)
        if out is not None:
            outputs.write_outputs(out, tr, meas, None, rig, paths, overwrite=overwrite,
                                  recording=recording)
        return tr

    # the rig's clocks against the detections: a wrong one is warned, and the measured offset
    # used with its uncertainty in sigma (tracking.clock)
    clock = check_clocks(meas, rig) if len(rig) >= 2 else None
    if clock is not None:
        meas, rig = clock.measurements, clock.rig
        summary["warnings"].extend(clock.warnings)
    # the least rig error in sigma: the option's, the one the rig's calibration states, or that
    # with a measured clock's uncertainty added (each camera in quadrature, RMS over cameras)
    from_rig = min(rig.stated_rig_error, SIGMA_RIG_RANGE[1]) if len(rig) >= 2 else 0.0
    from_clock = 0.0
    if clock is not None and clock.applied:
        clocked = replace(rig, cameras=tuple(
            c.with_(rig_error_px=math.hypot(c.rig_error_px, clock.clock_px[c.name])) for c in rig))
        from_clock = min(clocked.stated_rig_error, SIGMA_RIG_RANGE[1])
    floor = max(rig_error, from_rig, from_clock)
    try:
        if len(rig) >= 2 and not shares_a_time(meas, rig):
            raise NoConsistentViewsError("no two cameras measured the disc at the same time")
        sm = smooth_measurements(meas, rig, size_systematic=size_systematic, rig_error=floor)
        used = rig  # the cameras the 3D track rests on
    except NoConsistentViewsError:
        if len(rig) < 2:
            raise
        sm, used = one_camera_fallback(meas, rig, size_systematic=size_systematic)
        floor = from_rig = from_clock = 0.0
    summary["warnings"] = summary["warnings"] + sm["warnings"]  # rig sanity, detection, track
    summary["consistency"] = {**sm["consistency"],
                              "time_offset": None if clock is None else clock.summary()}
    res, groups, reproj = sm["result"], sm["groups"], sm["reprojection"]
    raw_corr = res.noise.raw_correlation() if len(used) >= 2 else None
    sh, cam = sm["centroid_shifts"], np.array([m.camera for m in meas])
    # the detector's own centres (as in measurements.csv), not the shift-corrected ones
    measured = {(m.camera, m.frame, round(m.t, 9)): (m.u, m.v) for m in meas}

    def _dropped(o: Observation) -> dict[str, Any]:
        name = rig[o.camera].name
        u, v = measured.get((name, o.frame, round(o.t, 9)), (o.u, o.v))
        return {"t": float(o.t), "camera": name, "frame": int(o.frame), "u": float(u), "v": float(v)}

    dropped = [_dropped(o) for g, u in zip(groups, res.used, strict=True)
               for o, k in zip(g, u, strict=True) if not k]
    summary.update({
        "mode": "mono" if len(used) == 1 else "stereo" if len(used) == 2 else f"{len(used)}-view",
        "cameras_used": used.names,
        "samples": len(res.t),
        "raw_points": len(res.raw_t),
        "noise": {"sigma_px": res.noise.sigma_px, "q_jerk_m2_s5": res.noise.q,
                  "sigma_size_px": res.noise.sigma_size, "sigma_bias_px": res.noise.sigma_bias,
                  "tau_s": res.noise.tau,
                  # the rig error (px, every camera coordinate; 0: not in the model)
                  "sigma_rig_px": res.noise.sigma_rig,
                  # each camera's centre error std per image axis, relative to sigma_px and
                  # sigma_bias_px (camera 0's u)
                  "axis_scale": {name: {"u": float(s[0]), "v": float(s[1])} for name, s in
                                 zip(used.names, res.noise.scales(len(used)).reshape(-1, 2), strict=True)},
                  "method": "max innovation log-likelihood (quasi-Newton), outliers gated at p=1e-4"},
        # with one camera the depth comes from the (white) size, so the pixel error's correlation
        # does not carry over to every component: not stated (independent) there
        "raw_correlation": None if raw_corr is None else {
            **raw_corr, "model": "per component of the covariance-whitened raw point error: "
                                 "(1 - fraction) delta + fraction exp(-|dt| / tau_s)"},
        # subtracted from each detection's centre before 3D (tracking.disc_centroid)
        "centroid_shift_px": {
            "rms": {name: float(np.sqrt(np.mean(np.sum(sh[cam == name] ** 2, axis=1))))
                    for name in used.names if np.any(cam == name)},
            "model": "perspective shift of the disc image's centroid from the centre's image, "
                     "leading order, from each detection's ellipse"},
        # one camera: the depth scale's clip-common error from the apparent size, in every sigma
        "size_systematic": {"fraction": size_systematic,
                            "centre_m": [float(c) for c in used[0].center],
                            "model": "relative error k of the apparent size common to the clip; "
                                     "each position moves by -k (X - C) along its ray (C: the "
                                     "camera centre, centre_m), covariance fraction^2 "
                                     "(X - C)(X - C)^T in every sigma, one k for all samples"}
        if len(used) == 1 else None,
        # two or more cameras: the rig's calibration error, when the cameras disagree (or one is
        # stated), in every sigma; correlated over tau_s (the fit's raw_correlation holds it
        # approximately, as its correlated share)
        "rig_error": {"sigma_px": res.noise.sigma_rig, "tau_s": res.noise.tau_rig,
                      "stated_px": floor,
                      # where stated_px came from: "option" (--rig-error / rig_error), "rig"
                      # (the RMS over cameras of the rig file's rig_error_px), "clock" (that
                      # with a measured clock's uncertainty, clock_px), or None
                      "stated_from": None if floor == 0 else "option" if rig_error >= floor
                      else "rig" if from_rig >= floor else "clock",
                      "option_px": rig_error,
                      "rig_px": {c.name: c.rig_error_px for c in rig}, "rig_rms_px": from_rig,
                      "clock_px": None if clock is None else clock.clock_px,
                      "model": "each camera coordinate's image of the disc is displaced by a "
                               "Gauss-Markov error of std sigma_px and correlation time tau_s, "
                               "independent between cameras and coordinates (tracking.noise_fit)"}
        if res.noise.has_rig else None,
        "rms_reprojection_px": float(np.sqrt(np.nanmean(reproj ** 2))) if np.any(np.isfinite(reproj))
        else None,
        "dropped_outliers": len(dropped),
        "dropped": dropped,
        "log_likelihood": res.loglik,
        "attitude": None if sm["attitude"] is None else sm["attitude"].summary(used.names),
    })
    # the track spans the first to the last time with a kept measurement (dropped leading or
    # trailing detections, e.g. another object before lock or the disc at rest after landing)
    any_used = np.array([any(u) for u in res.used])
    k0, k1 = int(np.argmax(any_used)), len(any_used) - int(np.argmax(any_used[::-1]))
    sl = slice(k0, k1)
    summary["samples"] = k1 - k0
    ended = trailing_loss_warning(res.t, any_used)
    if ended is not None:
        summary["warnings"] = summary["warnings"] + [ended]
    tr = Track(t=res.t[sl], positions=res.states[sl, 0:3], velocities=res.states[sl, 3:6],
               cov=res.covs[sl, 0:3, 0:3], raw_t=res.raw_t, raw_positions=res.raw_positions,
               raw_cov=res.raw_cov, raw_correlation=raw_corr, summary=summary)
    att = sm["attitude"]
    if att is not None:
        tr.attitude, tr.attitude_cov = att.angles[sl], att.cov[sl]
        tr.raw_attitude_t, tr.raw_attitude, tr.raw_attitude_cov = att.raw_t, att.raw_angles, att.raw_cov
        tr.raw_attitude_correlation, tr.raw_attitude_common = att.noise.correlation(), att.common
    reproj = reproj[sl]
    tr._reprojection = reproj  # per-sample RMS px, for the recording
    tr._groups, tr._raw_group, tr._used = groups, res.raw_group, res.used
    if out is not None:
        outputs.write_outputs(out, tr, meas, sm, rig, paths, overwrite=overwrite, recording=recording,
                              extra=extra)
    return tr
