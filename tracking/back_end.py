"""The back end: 2D detections -> the disc's smoothed 3D track, its noise and its attitude.

:class:`Measurement` is one 2D detection (what detection hands over, what ``measurements.csv``
holds and external detections give); :func:`smooth_measurements` removes the perspective shift
of each centroid (:mod:`tracking.disc_centroid`), estimates the pixel noise
(:mod:`tracking.noise_fit`), smooths with the RTS smoother (:mod:`tracking.smoother`), checks
the track's consistency (:mod:`tracking.checks`) and estimates the attitude
(:mod:`tracking.attitude`). :mod:`tracking.pipeline` runs it after detection; the warm-up
(:mod:`tracking.warmup`) runs it on a synthetic track to compile its passes.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from dynamics import Disc
from dynamics.userwarnings import warning

from .attitude import attitude_noise_warning, track_attitude
from .checks import shared_with_another, track_warnings
from .detect_video import direction_of
from .disc_centroid import perspective_offsets
from .noise_fit import fit_noise
from .rig import Rig
from .smoother import TrackSmoother, group_observations, reprojection_errors
from .triangulate import SIZE_SYSTEMATIC, Observation, size_scale_covariance

__all__ = ["Measurement", "centroid_shifts", "disc_diameter", "make_smoother", "one_camera_fallback",
           "shares_a_time", "smooth_measurements"]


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


def disc_diameter() -> float:
    """The disc's diameter, m (:class:`dynamics.Disc`'s ``2 sqrt(A / pi)``)."""
    return float(Disc().diameter)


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

    Parameters
    ----------
    meas : list of Measurement
        2D detections (px) of cameras of ``rig``; with one camera each needs its apparent size.
    rig : Rig
        The calibrated cameras (world frame: z up, m).
    shifts : (k, 2) ndarray, optional
        Each measurement's centroid shift, px (default :func:`centroid_shifts`).

    Returns
    -------
    smoother : TrackSmoother
        Over the world-frame state (position m, velocity m/s, acceleration m/s^2).
    groups : list of list of Observation
        The observations per measurement time, in time order.

    Raises
    ------
    ValueError
        A camera not in the rig, or a single camera without apparent sizes.
    """
    diameter = disc_diameter()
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

    Returns a dict: ``"result"`` the smoothed track (world frame, z up: states in m, m/s,
    m/s^2 with covariances, raw points, kept flags), ``"groups"`` the observations per time,
    ``"reprojection"`` the per-time RMS reprojection error (px), ``"centroid_shifts"`` (k, 2) px
    aligned with ``meas``, ``"warnings"`` and ``"consistency"``, ``"attitude"``.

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
                         radius=0.5 * disc_diameter()) if attitude else None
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
    whose cameras never agree on a point (:class:`tracking.smoother.NoConsistentViewsError`:
    one camera followed something else, or they never saw the disc at the same time): depth
    from that camera's apparent sizes. Returns the result (its groups' camera indices those of ``rig``, and a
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
