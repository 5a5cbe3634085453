"""Consistency checks of a tracked clip, and the warnings they raise (``track.json``).

* **The rig**: the noise fit's rig error model (:mod:`tracking.noise_fit`) kept means the
  cameras disagree by more than the detector's noise (``rig_disagreement``).
* **Noise parameters at a bound** of their physical range (:func:`noise_fit.at_bounds`): the
  noise model could not explain the data inside it (``noise_at_bound``).
* **Too few samples** for the noise fit (``noise_few_samples``).
* **The smoothed track against its own raw points**: with ``d_k`` the smoothed position minus
  the raw point of time ``k`` and ``C_k`` the raw point's covariance, the normalised distance
  ``d_k^T C_k^-1 d_k`` averages ``3 - tr(C_k^-1 P_k)`` (``P_k`` the smoothed covariance: the
  smoothed estimate uses the raw point's measurements, so ``cov d = C - P``); a mean far
  above that, or single points beyond the 3-sigma chi-square bound, mean the smoother left its
  measurements (``track_inconsistent``).
* **Reprojection against the stated pixel noise**: the kept measurements' residuals about the
  projected smoothed track, each divided by its stated marginal std (white, correlated and rig
  error), have an RMS at most ~1 if the noise model is right (``track_reprojection``).
* **A stretch seen by one camera** of a multi-camera rig (no other camera's kept measurement
  within 0.75 frame intervals) longer than ``SINGLE_VIEW_MAX_S``: there the depth comes only from
  the curvature of that camera's image track under the motion model, and a slow detection bias
  (the background's sway, a hand beside the disc) moves it by decimetres that sigma does not
  hold (``track_single_view``).
* **The track ends early**: more than a quarter of the clip's measurement times lie after
  its last kept one, all dropped (``track_ended_early``: :func:`trailing_loss_warning`).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np
from scipy.stats import chi2

from dynamics.userwarnings import warning

from . import noise_fit
from .smoother import END_AFTER

if TYPE_CHECKING:
    from .noise_fit import NoiseFit
    from .smoother import SmoothResult, TrackSmoother

#: fewer samples than this: the noise fit (4-9 parameters) is poorly determined
MIN_SAMPLES = 30
#: mean normalised distance of the smoothed track from its raw points, over its expectation
NEES_RATIO_MAX = 3.0
#: share of raw points allowed beyond the chi-square(3) bound of 3 sigma (p = 0.0027 each)
NEES_OUTSIDE_MAX = 0.15
#: RMS of the reprojection residuals over the stated pixel noise
REPROJECTION_RATIO_MAX = 2.0
#: longest stretch of a multi-camera track seen by one camera alone without a warning, s
SINGLE_VIEW_MAX_S = 0.1
#: two cameras' measurements this many frame intervals apart or less are of one time
SHARED_FRAMES = 0.75

_PARAMETER_TEXT = {"sigma_px": "white pixel noise", "q": "jerk density",
                   "sigma_bias": "correlated pixel error", "sigma_size": "size noise",
                   "sigma_rig": "rig error"}
_UNITS = {"sigma_px": "px", "sigma_bias": "px", "sigma_size": "px", "sigma_rig": "px", "q": "m^2/s^5"}


def raw_consistency(res: SmoothResult) -> dict[str, float]:
    """The smoothed track against its raw points (see the module docstring).

    Returns ``{"mean", "expected", "ratio", "outside", "points"}``: the mean normalised distance,
    its expectation, their ratio, the share beyond ``chi2(3)`` at 3 sigma, the raw point count.
    """
    if not len(res.raw_t):
        return {"mean": float("nan"), "expected": float("nan"), "ratio": float("nan"),
                "outside": float("nan"), "points": 0}
    d = res.states[res.raw_group, :3] - res.raw_positions
    Cinv = np.linalg.inv(res.raw_cov)
    nees = np.einsum("ki,kij,kj->k", d, Cinv, d)
    expected = 3.0 - np.einsum("kij,kji->k", Cinv, res.covs[res.raw_group, :3, :3])
    mean, exp_mean = float(np.mean(nees)), float(max(np.mean(expected), 1e-3))
    return {"mean": mean, "expected": exp_mean, "ratio": mean / exp_mean,
            "outside": float(np.mean(nees > chi2.ppf(1 - 0.0027, 3))), "points": int(len(nees))}


def reprojection_ratio(sm: TrackSmoother, res: SmoothResult) -> float:
    """RMS over every kept centre coordinate of ``(measured - projected smoothed) / std`` with
    ``std`` the noise model's marginal std of that camera coordinate (:meth:`NoiseModel.total_px`)
    (nan without kept measurements)."""
    std = res.noise.total_px(len(sm.cameras)).reshape(-1, 2)
    proj = [c.project(res.states[:, :3]) for c in sm.cameras]  # (groups, 2) per camera
    r = [(np.array([o.u, o.v]) - proj[o.camera][k]) / std[o.camera]
         for k, (g, used) in enumerate(zip(sm.groups, res.used, strict=True))
         for o, u in zip(g, used, strict=True) if u]
    return float(np.sqrt(np.mean(np.square(r)))) if r else float("nan")


def shared_with_another(t: np.ndarray, camera: np.ndarray, fps: float) -> np.ndarray:
    """For each measurement (time ``t``, s; ``camera`` any label), whether another camera has one
    within :data:`SHARED_FRAMES` frame intervals (``fps``: the slowest camera's rate): the two
    are of one time (unsynchronised cameras are at most half a frame apart)."""
    t, camera = np.asarray(t, dtype=np.float64), np.asarray(camera)
    tol = SHARED_FRAMES / fps
    out = np.zeros(len(t), bool)
    for c in np.unique(camera):
        mine = camera == c
        other = np.sort(t[~mine])
        if not len(other):
            continue
        k = np.searchsorted(other, t[mine])
        before = np.abs(t[mine] - other[np.clip(k - 1, 0, len(other) - 1)])
        after = np.abs(other[np.clip(k, 0, len(other) - 1)] - t[mine])
        out[mine] = np.minimum(before, after) <= tol
    return out


def single_view_stretches(sm: TrackSmoother, res: SmoothResult) -> list[dict[str, Any]]:
    """Stretches of a multi-camera track where one camera alone measured the disc.

    A kept measurement is *shared* if another camera has a kept measurement within 0.75 frame
    intervals of it (unsynchronised cameras included); a stretch is a run of consecutive kept
    measurement times with none shared. Returns one dict per stretch, in time order:
    ``{"camera", "t_start", "t_end", "seconds", "samples"}`` (times in s of flight); empty
    with a single camera.
    """
    if len(sm.cameras) < 2:
        return []
    kept = [(o.t, o.camera) for g, used in zip(sm.groups, res.used, strict=True)
            for o, u in zip(g, used, strict=True) if u]
    if not kept:
        return []
    t = np.array([k[0] for k in kept])
    cam = np.array([k[1] for k in kept])
    shared = shared_with_another(t, cam, min(c.fps for c in sm.cameras))
    times, at = np.unique(t, return_inverse=True)
    alone = np.bincount(at, weights=shared, minlength=len(times)) == 0  # no time of it shared
    out: list[dict[str, Any]] = []
    k = 0
    while k < len(times):
        if not alone[k]:
            k += 1
            continue
        j = k
        while j + 1 < len(times) and alone[j + 1]:
            j += 1
        cams = sorted({int(c) for c in cam[(t >= times[k]) & (t <= times[j])]})
        out.append({"camera": sm.cameras[cams[0]].name if len(cams) == 1 else
                    ", ".join(sm.cameras[c].name for c in cams),
                    "t_start": float(times[k]), "t_end": float(times[j]),
                    "seconds": float(times[j] - times[k]), "samples": int(j - k + 1)})
        k = j + 1
    return out


def _at_bound_text(b: dict) -> str:
    name = b["parameter"]
    what = (f"the error scale of {name.split('.')[1]}'s {name.split('.')[2]}" if name.startswith("axis_scale")
            else _PARAMETER_TEXT.get(name, name))
    edge = "floor" if b["side"] == "lower" else "ceiling"
    return f"{what} {b['value']:.3g} {_UNITS.get(name, '')}".rstrip() + f" (its {edge})"


def track_warnings(sm: TrackSmoother, fit: NoiseFit, res: SmoothResult) -> tuple[list[dict], dict[str, Any]]:
    """Warnings of one tracked clip and the figures behind them.

    Returns ``(warnings, consistency)``: the :func:`dynamics.userwarnings.warning` entries and a dict
    for ``track.json`` (``raw_points`` of :func:`raw_consistency`, ``reprojection_ratio``,
    ``noise_at_bounds``, ``rig_test``).
    """
    out: list[dict] = []
    noise = res.noise
    n_cam = len(sm.cameras)
    if fit.rig_kept and fit.rig_size > fit.rig_floor:
        det = float(np.sqrt(np.mean(noise.detector_px(n_cam) ** 2)))
        out.append(warning(
            "rig_disagreement",
            f"the cameras disagree by {fit.rig_size:.2g} px RMS, beyond the detector's noise "
            f"({det:.2g} px): check the rig (camera poses, focal lengths, distortion, time "
            f"offsets); sigma includes it as a rig error of {noise.sigma_rig:.2g} px",
            disagreement_px=fit.rig_size, detector_px=det, sigma_rig_px=noise.sigma_rig))
    bounds = noise_fit.at_bounds(sm, noise, rig_floor=fit.rig_floor)
    if bounds:
        out.append(warning(
            "noise_at_bound",
            "the noise fit stopped at the edge of a physical range: "
            + "; ".join(_at_bound_text(b) for b in bounds)
            + ": the noise model does not explain the measurements (check the rig and the "
            "detections); sigma may be wrong",
            parameters=bounds))
    n = int(np.sum([any(u) for u in res.used]))
    if n < MIN_SAMPLES:
        out.append(warning(
            "noise_few_samples",
            f"only {n} measurement times: the noise fit ({len(sm._pack(noise))} parameters) is "
            f"poorly determined from fewer than {MIN_SAMPLES}, so sigma is uncertain; track a "
            "longer clip or a higher frame rate",
            samples=n, minimum=MIN_SAMPLES))
    raw = raw_consistency(res)
    if raw["points"] and (raw["ratio"] > NEES_RATIO_MAX or raw["outside"] > NEES_OUTSIDE_MAX):
        out.append(warning(
            "track_inconsistent",
            f"the smoothed track is {np.sqrt(raw['ratio']):.2g}x farther from its raw 3D points "
            f"than their sigma allows ({100 * raw['outside']:.0f} % beyond 3 sigma): the motion "
            "or noise model does not fit (check the rig and the detections); sigma is not reliable",
            nees_ratio=raw["ratio"], outside_3sigma=raw["outside"]))
    rep = reprojection_ratio(sm, res)
    if rep > REPROJECTION_RATIO_MAX:
        out.append(warning(
            "track_reprojection",
            f"the track's reprojection residuals are {rep:.2g}x the stated pixel noise: the noise "
            "model does not fit the measurements (check the rig and the detections); sigma may be "
            "too small",
            ratio=rep))
    single = single_view_stretches(sm, res)
    long = [s for s in single if s["seconds"] > SINGLE_VIEW_MAX_S]
    if long:
        worst = max(long, key=lambda s: s["seconds"])
        out.append(warning(
            "track_single_view",
            f"for {worst['seconds']:.2g} s (t {worst['t_start']:.3f}-{worst['t_end']:.3f} s, "
            f"{worst['samples']} samples) only {worst['camera']} saw the disc"
            + (f" ({len(long)} such stretches)" if len(long) > 1 else "")
            + ": there the depth rests on one view and sigma may be too small (check that every "
            "camera sees the whole flight; consistency.single_view in track.json lists the stretches)",
            stretches=long))
    consistency = {"raw_points": raw, "reprojection_ratio": rep, "noise_at_bounds": bounds,
                   "single_view": single,
                   "rig_test": None if fit.rig is None else {
                       "likelihood_ratio": fit.rig_lr, "threshold": noise_fit.RIG_LR,
                       "disagreement_px": fit.rig_size, "detector_px": fit.detector_rms,
                       "kept": fit.rig_kept, "stated_px": fit.rig_floor}}
    return out, consistency


#: Share of a clip's measurement times which, dropped after the track's end, is warned about.
TRAILING_LOSS = 0.25


def trailing_loss_warning(t: np.ndarray, kept: np.ndarray) -> dict[str, Any] | None:
    """``track_ended_early`` when the smoother ended the track (:data:`tracking.smoother.END_AFTER`
    measurement times in a row rejected by its gated forward pass, and the backward pass kept
    no more: :meth:`tracking.smoother_gate.Gating.backward_gate`) with more than
    :data:`TRAILING_LOSS` of the clip's measurement times after its end, all dropped; else None.

    Parameters
    ----------
    t : ndarray, shape (n,)
        The measurement times, s.
    kept : ndarray of bool, shape (n,)
        Whether any measurement of each time was kept.
    """
    n = len(kept)
    if not kept.any():
        return None
    last = n - 1 - int(np.argmax(kept[::-1]))
    after = n - 1 - last
    if after < END_AFTER or after <= TRAILING_LOSS * n:
        return None
    return warning(
        "track_ended_early",
        f"the track ends at t = {t[last]:.3f} s: the {after} measurement times after it (of {n}) "
        "do not follow the flight and were dropped (another object, the disc at rest, or "
        "detections neither the smoother's forward nor its backward gated pass kept, e.g. where "
        "one camera alone saw the disc); check track.json's dropped list against the videos",
        t_end_s=float(t[last]), dropped_times=int(after), times=int(n))

