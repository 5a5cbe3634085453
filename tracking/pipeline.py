"""``track``: videos (or external 2D detections) -> smoothed 3D track with honest sigma.

Steps: per-camera streaming detection and gated association (:mod:`tracking.detect_video`),
removal of the perspective shift of each detection's centroid (:mod:`tracking.disc_centroid`),
pixel-measurement fusion with estimated noise and RTS smoothing (:mod:`tracking.smoother`),
the disc's attitude from its ellipses (:mod:`tracking.attitude`), outputs written atomically
(:mod:`tracking.outputs`).
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from dynamics.userwarnings import warning

from .attitude import attitude_noise_warning, track_attitude
from .checks import shared_with_another, track_warnings, trailing_loss_warning
from .clock import check_clocks
from .detect_video import camera_shake, deblurred_axes, detect_video, direction_of, shift_summary
from .disc_centroid import perspective_offsets
from .noise_fit import SIGMA_RIG_RANGE, fit_noise
from .rig import Rig, check_rig, load_rig
from .smoother import NoConsistentViewsError, TrackSmoother, group_observations, reprojection_errors
from .track_result import Track
from .triangulate import SIZE_SYSTEMATIC, Observation, size_scale_covariance
from .video import probe_video
from .warmup import announce_first_compile, start_warmup


class DiscNotFoundError(ValueError):
    """No camera found the disc (the summary is still written)."""


@dataclass
class Measurement:
    """One 2D detection: flight time (s), camera, frame, centre (px), ellipse (px, degrees).

    ``angle`` follows :func:`cv2.fitEllipse` with ``size = (minor, major)``: the direction of
    the minor axis, degrees from +u towards +v in [0, 180) (the major axis is at angle - 90).
    ``major, minor, angle`` are the ellipse of the moments the centre was measured with (the
    centroid's perspective shift follows them); ``size`` is the apparent diameter (px) that a
    single camera's depth comes from (the outline's major axis; NaN where the outline may not
    hold the whole disc, :attr:`tracking.detect.Blob.partial`: that detection gives no depth).
    """

    t: float
    camera: str
    frame: int
    u: float
    v: float
    major: float = float("nan")
    minor: float = float("nan")
    angle: float = float("nan")
    size: float = float("nan")

    @property
    def apparent_size(self) -> float:
        """The apparent diameter for depth from size, px: ``size`` (NaN: none)."""
        return self.size


def _disc_diameter() -> float:
    from dynamics import Disc

    return float(Disc().diameter)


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

    diameter = _disc_diameter()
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


def centroid_shifts(meas: list[Measurement], rig: Rig) -> np.ndarray:
    """Perspective shift (k, 2), px, of each measurement's centroid from the disc centre's image.

    See :mod:`tracking.disc_centroid`; 0 for measurements without an ellipse (external
    detections with ``u, v`` only) and for cameras not in the rig.
    """
    index = {c.name: i for i, c in enumerate(rig)}
    if not meas:
        return np.zeros((0, 2))
    cam = np.array([index.get(m.camera, -1) for m in meas])
    shifts = perspective_offsets(
        list(rig.cameras), cam, np.array([m.t for m in meas]), np.array([[m.u, m.v] for m in meas]),
        np.array([m.major for m in meas]), np.array([m.minor for m in meas]),
        np.array([m.angle for m in meas]))
    return np.where((cam >= 0)[:, None], shifts, 0.0)


def make_smoother(meas: list[Measurement], rig: Rig, *, shifts: np.ndarray | None = None
                  ) -> tuple[TrackSmoother, list[list[Observation]]]:
    """The :class:`TrackSmoother` of 2D measurements and their observations grouped by time.

    The observations' centres are the measured ones minus ``shifts`` (default
    :func:`centroid_shifts`): the image of the disc's centre, which the filter's projection
    models.
    """
    diameter = _disc_diameter()
    index = {c.name: i for i, c in enumerate(rig)}
    use_size = len(rig) == 1
    if shifts is None:
        shifts = centroid_shifts(meas, rig)
    obs = []
    for m, (du, dv) in zip(meas, shifts, strict=True):
        if m.camera not in index:
            raise ValueError(f"detections name camera {m.camera!r}, not in the rig ({', '.join(rig.names)})")
        major = m.apparent_size if use_size else float("nan")
        direction = direction_of(m.angle - 90.0) if np.isfinite(m.angle) else (float("nan"),) * 2
        obs.append(Observation(t=m.t, camera=index[m.camera], u=m.u - du, v=m.v - dv, major=major,
                               direction=direction, frame=m.frame))
    if use_size and not any(np.isfinite(o.major) for o in obs):
        raise ValueError("a single camera needs the disc's apparent size (a 'size' or 'major' column) "
                         "for depth")
    groups = group_observations(obs)
    return TrackSmoother(list(rig.cameras), groups, diameter=diameter, use_size=use_size), groups


def smooth_measurements(meas: list[Measurement], rig: Rig, *,
                        size_systematic: float = SIZE_SYSTEMATIC, rig_error: float = 0.0,
                        attitude: bool = True) -> dict[str, Any]:
    """3D recovery + noise estimation + RTS smoothing of 2D measurements (any cameras of the rig),
    and the disc's attitude (``"attitude"``: :class:`tracking.attitude.AttitudeResult`, None
    without ellipses or with ``attitude=False``).

    With one camera the positions' covariances (smoothed and raw) include
    :func:`size_scale_covariance` of a clip-common relative size error ``size_systematic``.
    ``rig_error`` (px) states a rig error the covariances include at least
    (:func:`tracking.noise_fit.fit_noise`'s ``rig_floor``). The result holds the consistency
    checks' ``warnings`` and figures (:func:`tracking.checks.track_warnings`).
    """
    shifts = centroid_shifts(meas, rig)
    sm, groups = make_smoother(meas, rig, shifts=shifts)
    fit = fit_noise(sm, rig_floor=rig_error)
    res = sm.smooth(fit.noise, fit.used)
    warnings, consistency = track_warnings(sm, fit, res)
    if len(rig) == 1 and size_systematic > 0:
        centre = rig[0].center
        res.covs[:, :3, :3] += size_scale_covariance(res.states[:, :3], centre, size_systematic)
        res.raw_cov += size_scale_covariance(res.raw_positions, centre, size_systematic)
    reproj = reprojection_errors(list(rig.cameras), groups, res.states[:, :3], res.used)
    att = track_attitude(meas, list(rig.cameras), rig.names, res.t, res.states, groups, res.used,
                         radius=0.5 * _disc_diameter()) if attitude else None
    if att is not None and att.noise_at_bounds:
        warnings.append(attitude_noise_warning(att.noise_at_bounds))
    return {"groups": groups, "result": res, "reprojection": reproj, "centroid_shifts": shifts,
            "warnings": warnings, "consistency": consistency, "attitude": att}


def shares_a_time(meas: list[Measurement], rig: Rig) -> bool:
    """True if two cameras measured the disc at one time somewhere
    (:func:`tracking.checks.shared_with_another`)."""
    return bool(np.any(shared_with_another([m.t for m in meas], [m.camera for m in meas],
                                           min(c.fps for c in rig))))


def one_camera_fallback(meas: list[Measurement], rig: Rig, *, size_systematic: float,
                        attitude: bool = True) -> tuple[dict[str, Any], Rig]:
    """:func:`smooth_measurements` of the camera with the most measurements alone, for a rig
    whose cameras never agree on a point (:class:`NoConsistentViewsError`: one camera followed
    something else, or they never saw the disc at the same time): depth from that camera's
    apparent sizes. Returns the result (its groups' camera indices those of ``rig``, and a
    ``track_one_camera`` warning first) and the one-camera rig used."""
    counts = {c.name: sum(m.camera == c.name for m in meas) for c in rig}
    best = max(rig.names, key=lambda n: counts[n])  # rig order breaks ties
    one = Rig((rig[best],), base_dir=rig.base_dir)
    sm = smooth_measurements([m for m in meas if m.camera == best], one,
                             size_systematic=size_systematic, attitude=attitude)
    k = rig.names.index(best)
    sm["groups"] = [[replace(o, camera=k) for o in g] for g in sm["groups"]]
    mine = np.array([m.camera == best for m in meas])
    shifts = np.full((len(meas), 2), np.nan)  # aligned with meas, as smooth_measurements' are
    shifts[mine] = sm["centroid_shifts"]
    sm["centroid_shifts"] = shifts
    others = ", ".join(f"{n} {counts[n]}" for n in rig.names if n != best)
    sm["warnings"].insert(0, warning(
        "track_one_camera",
        f"the cameras' detections never agree on a point (detections: {best} {counts[best]}, "
        f"{others}): the track uses {best} alone, with depth from the disc's apparent size; "
        "check the other cameras' detections (measurements.csv, track.rrd) and the rig",
        camera=best, detections=counts))
    return sm, one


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
    from . import outputs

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
