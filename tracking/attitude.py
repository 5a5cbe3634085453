"""The disc's attitude (roll phi, pitch theta) from its ellipses, with an honest sigma.

Each detection's ellipse is the image of the rim circle, so its shape says how the disc is
tilted to that camera (:mod:`tracking.attitude_shape`): the direction of the ellipse's minor
axis gives the plane through the line of sight that holds the normal, and its axis ratio how
far the normal leans towards the camera, but not to which side (the two circles that cut the
viewing cone, :func:`tracking.disc_centroid.circle_normals`). The attitude is estimated in
three steps:

1. **Start, with the two-fold ambiguity resolved.** Per detection the two candidate normals of
   its ellipse (its moments less the prior blur, :mod:`tracking.attitude_shape`); at a time
   seen by several cameras the candidate that the other cameras' candidates agree with, alone
   the one nearer the *lift direction* (perpendicular to the track's velocity in its vertical
   plane: a flat throw flies at a small angle of attack and roll)
   (:func:`tracking.disc_centroid.choose_normals`). The chosen normals at each time, averaged,
   start the smoother.
2. **Smoothing over time** (:mod:`tracking.attitude_filter`): a Kalman/RTS smoother of
   ``(phi, theta)`` with constant angular acceleration, every camera's shape vectors as
   measurements, a fast and a slow correlated error per camera, and each camera's imaging parameters (a
   constant blur and squash) as states; all noise from the innovation
   likelihood; relinearised about the smoothed attitude ``ROUNDS`` times. Detections whose
   shape is more than the gate (p = ``GATE_P``) from the smoothed prediction are dropped.
   Over time the flight's own motion carries the attitude through moments where one camera
   sees the disc edge-on, so a branch once chosen is kept.
3. **Raw attitudes** per time, for the fit: the weighted least-squares attitude of that time's
   kept shapes (each with its total noise, white and correlated), Gauss-Newton from the
   smoothed one (so on its branch), the imaging parameters held at their smoothed values;
   covariance ``(J^T W J + I / RAW_SIGMA_MAX^2)^-1``. Where the shapes do not fix the attitude (one camera
   seeing the disc edge-on: ``J`` loses a direction) the variance along that direction is
   ``RAW_SIGMA_MAX^2``, i.e. no information, never a confident wrong angle. Their errors are
   correlated in time as :meth:`AttitudeNoise.correlation` says.

A single camera holds its imaging parameters (at ``imaging_prior``'s centres) and counts their
uncertainty and its two branches as errors common to the clip (:func:`_with_mirror`;
``docs/attitude.md``, which also scores that sigma with the held values drawn from the prior).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy.stats import chi2

from dynamics.userwarnings import warning

from .attitude_filter import IMAGING_PRIOR, AttitudeFilter, AttitudeNoise
from .attitude_shape import (
    ShapeModel,
    disc_normal,
    lift_direction,
    measured_shape,
    normal_angles,
    shape_vector,
)
from .camera import Camera
from .disc_centroid import candidate_normals, choose_normals, ellipse_moments

#: Relinearisations of the smoother, each with its noise estimated again (the attitude moves by
#: << its sigma after the second; estimating the noise only in the first and last rounds left
#: the roll 1.5x worse on 1 s clips).
ROUNDS = 3
#: Outlier gate of a detection's shape against the smoothed prediction (chi-square, 2 dof).
GATE_P = 1e-4
#: Standard deviation given to a direction of the raw attitude that its shapes do not fix, rad.
RAW_SIGMA_MAX = 1.0
#: Gauss-Newton iterations of the raw attitudes.
RAW_ITERATIONS = 6
#: One camera: spread of the disc normal about the lift direction at release (a throw's angle of
#: attack and roll as thrown, each), rad, which decides between an ellipse's two branches
#: (:func:`mirror_angles`).
LIFT_SIGMA = float(np.radians(15.0))
#: The first seconds of the track over which the branches are compared with the lift direction:
#: the release, where :data:`LIFT_SIGMA` is a statement about the throw. Later the flight's own
#: dynamics move the disc from the lift direction (RMS 20 deg at release, 28 deg 0.6 s later over
#: throws drawn from the prior), which the prior does not describe: compared over a whole clip
#: the weight was overconfident (``docs/attitude.md``).
RELEASE_S = 0.1
#: A branch less probable than this is dropped rather than mixed in.
MIN_BRANCH = 0.01


@dataclass
class AttitudeResult:
    """The disc's attitude over a clip (lab frame; ``phi, theta`` in the model's convention, rad).

    Attributes
    ----------
    t : (K,) array
        Sample times, s (the position track's).
    angles : (K, 2) array
        RTS-smoothed ``(phi, theta)``, rad.
    cov : (K, 2, 2) array
        Their covariance, rad^2.
    raw_t : (m,) array
        Times of the raw (per-time) attitudes, s.
    raw_angles : (m, 2) array
        Raw ``(phi, theta)``, rad.
    raw_cov : (m, 2, 2) array
        Their covariance, rad^2.
    raw_group : (m,) int array
        Sample index of each raw attitude.
    noise : AttitudeNoise
        The estimated noise.
    imaging, imaging_sigma : (C, 2) arrays
        Each camera's imaging parameters ``(b' px^2, kappa)`` (:mod:`tracking.attitude_shape`)
        and their std (the prior's where held).
    used : (J,) bool array
        Whether each input detection was used (finite ellipse, not gated out).
    loglik : float
        Innovation log-likelihood of the last smoothing.
    common : (m, 2, r) array or None
        One camera: ``r`` error directions of the raw attitudes (rad) common to the whole clip
        (each held imaging parameter's two directions of :func:`_two_point` on each branch,
        weighted, and the spread between the branches, :func:`_with_mirror`), which ``raw_cov``
        (and ``cov``, likewise) includes as ``sum_r c_r c_r^T``; None with two or more cameras.
    noise_at_bounds : list of dict
        The noise parameters the search left at an edge of their range
        (:meth:`tracking.attitude_filter.AttitudeFilter.at_bounds`).
    branch_weight : float or None
        One camera: the probability of the chosen branch against its mirror from the flight's
        motion (:func:`_branch_weight`, before ``MIN_BRANCH`` drops a branch); None with two or
        more cameras (they resolve the ambiguity).
    branch : (K, 2) array or None
        One camera: the chosen branch's smoothed ``(phi, theta)``, rad, before the mixture (its
        mirror is :func:`mirror_angles` of it); None with two or more cameras.
    """

    t: np.ndarray
    angles: np.ndarray
    cov: np.ndarray
    raw_t: np.ndarray
    raw_angles: np.ndarray
    raw_cov: np.ndarray
    raw_group: np.ndarray
    noise: AttitudeNoise
    imaging: np.ndarray
    imaging_sigma: np.ndarray
    used: np.ndarray
    loglik: float
    common: np.ndarray | None = None
    noise_at_bounds: list[dict[str, Any]] = field(default_factory=list)
    branch_weight: float | None = None
    branch: np.ndarray | None = None

    @property
    def sigma(self) -> np.ndarray:
        """1-sigma of the smoothed ``(phi, theta)`` (K, 2), rad."""
        return np.sqrt(np.einsum("kii->ki", self.cov))

    @property
    def raw_sigma(self) -> np.ndarray:
        """1-sigma of the raw attitudes (m, 2), rad."""
        return np.sqrt(np.einsum("kii->ki", self.raw_cov))

    def summary(self, names: list[str]) -> dict[str, Any]:
        """What ``track.json`` holds about the attitude (camera ``names`` in rig order)."""
        deg = np.degrees(self.raw_sigma) if len(self.raw_t) else np.empty((0, 2))
        return {
            "samples": int(len(self.t)), "raw_samples": int(len(self.raw_t)),
            "detections_used": int(self.used.sum()), "detections_dropped": int((~self.used).sum()),
            "noise": {"sigma_shape": dict(zip(names, map(float, self.noise.sigma), strict=True)),
                      "anisotropy": self.noise.anisotropy, "fraction": self.noise.fraction,
                      "tau_s": self.noise.tau, "slow_fraction": self.noise.slow_fraction,
                      "slow_fraction_tangential": self.noise.slow_fraction_tangential,
                      "slow_tau_s": self.noise.slow_tau, "q_rad2_s5": self.noise.q},
            "noise_at_bounds": self.noise_at_bounds,
            "imaging": {n: {"blur_px2": float(v[0]), "blur_sigma_px2": float(e[0]),
                            "squash": float(v[1]), "squash_sigma": float(e[1])}
                        for n, v, e in zip(names, self.imaging, self.imaging_sigma, strict=True)},
            "held_imaging": self.common is not None,
            "branch_weight": self.branch_weight,
            "raw_correlation": self.noise.correlation(),
            "median_raw_sigma_deg": {"phi": float(np.median(deg[:, 0])) if len(deg) else None,
                                     "theta": float(np.median(deg[:, 1])) if len(deg) else None},
        }


def attitude_noise_warning(bounds: list[dict[str, Any]]) -> dict[str, Any]:
    """The ``attitude_noise_at_bound`` warning (:func:`dynamics.userwarnings.warning`) of an attitude
    noise search that stopped at the edge of its range (``bounds`` as
    :attr:`AttitudeResult.noise_at_bounds`)."""
    text = "; ".join(f"{b['parameter']} {b['value']:.3g} at its {b['side']} bound" for b in bounds)
    return warning("attitude_noise_at_bound",
                   f"the attitude's noise fit stopped at the edge of its range: {text}: the shape "
                   "noise model does not explain the ellipses (check the detections); the "
                   "attitude's sigma may be wrong", parameters=bounds)


def _without_blur(M_px: np.ndarray, blur: np.ndarray | float) -> np.ndarray:
    """Moments less an isotropic ``blur`` (px^2), the minor one kept >= 1e-4 of the major."""
    lam, V = np.linalg.eigh(np.where(np.isfinite(M_px), M_px, 0.0))
    l1 = np.maximum(lam[:, 1] - blur, 1e-12)
    l2 = np.maximum(lam[:, 0] - blur, 1e-4 * l1)
    out = np.einsum("kij,kj,klj->kil", V, np.stack([l2, l1], axis=1), V)
    return np.where(np.isfinite(M_px), out, np.nan)


def start_attitude(cameras: list[Camera], t: np.ndarray, k: np.ndarray, camera: np.ndarray,
                   uv: np.ndarray, M_px: np.ndarray, velocity: np.ndarray, *,
                   blur: np.ndarray | float = IMAGING_PRIOR[0][0]) -> np.ndarray:
    """Starting ``(phi, theta)`` (K, 2), rad, per sample from the chosen candidate normals.

    ``k`` (J,) sample of each detection, ``camera`` its index, ``uv`` (J, 2) its centre (px),
    ``M_px`` (J, 2, 2) its moments (px^2), ``velocity`` (K, 3) the track's, m/s; ``blur`` (px^2,
    per detection or one) is taken off the moments first. Samples without a usable detection
    take the nearest sample's attitude.
    """
    _, _, lab, ok = candidate_normals(cameras, camera, uv, _without_blur(M_px, blur))
    choice = choose_normals(lab, t[k], ok, reference=lift_direction(velocity[k]))
    n = lab[np.arange(len(k)), choice]
    n = np.where(n[:, 2:3] < 0, -n, n)
    acc = np.zeros((len(t), 3))
    np.add.at(acc, k[ok], n[ok])
    have = np.linalg.norm(acc, axis=1) > 0
    if not have.any():
        raise ValueError("no detection has a usable ellipse for the attitude")
    phi, theta = normal_angles(acc[have] / np.linalg.norm(acc[have], axis=1, keepdims=True))
    ts = t[have]
    return np.column_stack([np.interp(t, ts, phi), np.interp(t, ts, theta)])


def _basis(w: np.ndarray) -> np.ndarray:
    """Columns ``r, t`` (k, 2, 2): the unit vector along ``w`` and its perpendicular."""
    norm = np.linalg.norm(w, axis=1, keepdims=True)
    r = np.where(norm > 1e-9, w / np.where(norm > 1e-9, norm, 1.0), [[1.0, 0.0]])
    return np.stack([r, np.stack([-r[:, 1], r[:, 0]], axis=1)], axis=2)


def _shape_cov(noise: AttitudeNoise, camera: np.ndarray, scale: np.ndarray, basis: np.ndarray
               ) -> np.ndarray:
    """Total (white + correlated) covariance (J, 2, 2) of each detection's shape vector."""
    sig = np.asarray(noise.sigma)[camera] * scale
    d = np.stack([sig**2, (noise.anisotropy * sig) ** 2], axis=1)
    return np.einsum("kir,kr,kjr->kij", basis, d, basis)


def estimate_attitude(cameras: list[Camera], t: np.ndarray, positions: np.ndarray,
                      velocities: np.ndarray, k: np.ndarray, camera: np.ndarray, uv: np.ndarray,
                      major: np.ndarray, minor: np.ndarray, angle: np.ndarray, *,
                      radius: float,
                      imaging_prior: tuple[tuple[float, float], tuple[float, float]] = IMAGING_PRIOR
                      ) -> AttitudeResult:
    """The disc's attitude over a clip from its detections' ellipses.

    Parameters
    ----------
    cameras : list of Camera
        The rig.
    t : (K,) float
        Sample times of the position track, s.
    positions, velocities : (K, 3) float
        The smoothed track at ``t`` (lab frame, m, m/s): where the disc is (the cone of each
        ellipse) and where it flies (the lift direction of step 1).
    k : (J,) int
        Sample index of each detection.
    camera : (J,) int
        Camera index of each detection.
    uv : (J, 2) float
        Measured (distorted) centres, px.
    major, minor, angle : (J,) float
        Measured ellipse: full axes (px), minor-axis direction (degrees), as in
        :class:`tracking.back_end.Measurement` (blur removed); NaN where unknown (not used).
    radius : float
        Disc radius, m.
    imaging_prior : ((float, float), (float, float))
        ``((b', sigma), (kappa, sigma))``: the prior of every camera's blur (px^2) and squash
        (default :data:`tracking.attitude_filter.IMAGING_PRIOR`). With two or more cameras the
        data estimate them from it; a single camera holds them at the centres and counts the
        sigmas as errors common to the clip (a camera whose imaging parameters were measured,
        e.g. in a stereo session, may pass them with their uncertainty).

    Returns
    -------
    AttitudeResult

    Raises
    ------
    ValueError
        No detection has a usable ellipse, or ``imaging_prior`` has a sigma that is not
        positive and finite.
    """
    (blur0, blur_sd), (squash0, squash_sd) = _checked_prior(imaging_prior)
    t = np.asarray(t, dtype=np.float64)
    k, camera = np.asarray(k, dtype=int), np.asarray(camera, dtype=int)
    major, minor, angle = (np.asarray(a, dtype=np.float64) for a in (major, minor, angle))
    uv = np.asarray(uv, dtype=np.float64).reshape(-1, 2)
    good = (np.isfinite(major) & np.isfinite(minor) & np.isfinite(angle) & (major > 0)
            & (minor >= 0) & (camera >= 0) & np.all(np.isfinite(uv), axis=1))
    order = np.flatnonzero(good)[np.argsort(k[good], kind="stable")]
    if not order.size:
        raise ValueError("no detection has a usable ellipse for the attitude")
    kk, cc, uvs = k[order], camera[order], uv[order]
    w = np.zeros((len(order), 2))
    for c, cam in enumerate(cameras):
        sel = np.flatnonzero(cc == c)
        if sel.size:
            T, tr = measured_shape(cam, uvs[sel], major[order][sel], minor[order][sel],
                                   angle[order][sel])
            w[sel] = shape_vector(T, tr)
    scale = np.ones(len(order))
    for c in range(len(cameras)):
        sel = cc == c
        if sel.any():
            scale[sel] = np.median(major[order][sel]) / major[order][sel]
    M_px = ellipse_moments(major[order], minor[order], angle[order])
    ref = start_attitude(cameras, t, kk, cc, uvs, M_px, velocities, blur=blur0)
    model = ShapeModel(cameras, cc, positions[kk], radius)
    start = np.zeros(6)
    start[:2] = ref[0]
    nc = len(cameras)
    imaging = np.tile([blur0, squash0], (nc, 1))
    filt = AttitudeFilter(t, kk, cc, nc, scale, start, imaging, free=len(np.unique(cc)) >= 2,
                          prior_sigma=(blur_sd, squash_sd))
    dt = filt.frame_interval()
    noise = AttitudeNoise(sigma=(0.01,) * nc, anisotropy=1.5, fraction=0.3, tau=2 * dt, q=100.0)
    hinv = None
    gate = chi2.ppf(1 - GATE_P, 2)
    # imaging parameters (and their std) of every detection at its time
    im_det = imaging[cc]
    im_sd = np.tile([blur_sd, squash_sd], (len(kk), 1))
    for _ in range(ROUNDS):
        basis, Ji = _linearise(filt, model, w, ref, im_det)
        noise, hinv = filt.estimate_noise(noise, hinv=hinv)
        xs, Ps, ll = filt.smooth(noise)
        ref = xs[:, :2].copy()
        im_det = filt.imaging(xs)[kk, cc]
        if filt.free:
            im_sd = np.sqrt(filt.imaging(np.diagonal(Ps, axis1=1, axis2=2)))[kk, cc]
        # gate: the shape's own noise and its imaging parameters' uncertainty
        r = w - model.predict(ref[kk], im_det)
        JS = Ji * im_sd[:, None, :]
        S = _shape_cov(noise, cc, scale, basis) + JS @ np.transpose(JS, (0, 2, 1))
        d2 = np.einsum("ki,ki->k", r, np.linalg.solve(S, r[..., None])[..., 0])
        filt.use = d2 <= gate
    cov = Ps[:, :2, :2].copy()
    groups, raw_angles, raw_cov = _raw_attitudes(model, w, kk, cc, scale, filt.use, ref, im_det,
                                                 noise)
    imaging = filt.imaging(xs[-1]).copy()
    imaging_sigma = (np.sqrt(filt.imaging(np.diagonal(Ps[-1]))) if filt.free else
                     np.tile([blur_sd, squash_sd], (nc, 1)))
    common = weight = branch = None
    if not filt.free:
        # One camera. Its held imaging parameters' prior uncertainties are errors common to the
        # clip, and so is which of the two branches is right (a single camera never tells which
        # side the disc leans): all go into every covariance, and the raw attitudes keep their
        # directions for the fit. Each parameter's effect is found by smoothing (and solving the
        # raw attitudes) again with it one sigma either side, and counted as the two points'
        # second moment (_two_point): where the disc is seen nearly edge-on the openness follows
        # the blur nonlinearly (as its square root), so one side moves and the other barely.
        held, raw_held = [], []
        for i in range(2):
            sm, raw = [], []
            for sign in (1.0, -1.0):
                im = imaging.copy()
                im[:, i] += sign * imaging_sigma[:, i]
                filt.x0[filt.istatic:] = im.T.reshape(-1)
                # from the cones cut with this blur (an edge-on solution cannot leave edge-on
                # by Gauss-Newton: there the shape's derivative in the openness is zero)
                a = start_attitude(cameras, t, kk, cc, uvs, M_px, velocities, blur=im[cc, 0])
                for _ in range(3):
                    _linearise(filt, model, w, a, im[cc])
                    a = filt.smooth(noise)[0][:, :2]
                sm.append(a - ref)
                raw.append(_raw_attitudes(model, w, kk, cc, scale, filt.use, a, im[cc], noise)[1]
                           - raw_angles)
            held.append(_two_point(*sm))
            raw_held.append(_two_point(*raw))
        filt.x0[filt.istatic:] = imaging.T.reshape(-1)
        rays = positions - cameras[int(cc[0])].center
        weight = _branch_weight(t, ref, velocities, rays)
        branch = ref
        ref, cov, _ = _with_mirror(ref, cov, np.concatenate(held, axis=2), rays, weight)
        raw_angles, raw_cov, common = _with_mirror(raw_angles, raw_cov,
                                                   np.concatenate(raw_held, axis=2),
                                                   rays[groups], weight)
    used = np.zeros(len(k), dtype=bool)
    used[order] = filt.use
    return AttitudeResult(t=t.copy(), angles=ref, cov=cov, raw_t=t[groups], raw_angles=raw_angles,
                          raw_cov=raw_cov, raw_group=groups, noise=noise, imaging=imaging,
                          imaging_sigma=imaging_sigma, used=used, loglik=ll, common=common,
                          noise_at_bounds=filt.at_bounds(noise), branch_weight=weight,
                          branch=branch)


def _checked_prior(imaging_prior: Any) -> tuple[tuple[float, float], tuple[float, float]]:
    """``imaging_prior`` as ``((blur, sigma), (squash, sigma))`` floats; ValueError unless all
    are finite and both sigmas positive."""
    try:
        (b, sb), (q, sq) = ((float(x), float(y)) for x, y in imaging_prior)
    except (TypeError, ValueError):
        b = sb = q = sq = float("nan")
    if not (np.isfinite([b, sb, q, sq]).all() and sb > 0 and sq > 0):
        raise ValueError("imaging_prior must be ((blur px^2, sigma), (squash, sigma)) with finite "
                         f"values and sigmas > 0, got {imaging_prior!r}")
    return (b, sb), (q, sq)


def _linearise(filt: AttitudeFilter, model: ShapeModel, w: np.ndarray, ref: np.ndarray,
               imaging: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Set ``filt``'s affine measurements about attitudes ``ref`` (K, 2) and the detections'
    imaging parameters ``imaging`` (J, 2); returns their shape bases and imaging derivatives."""
    kk = filt.k
    wp, Ja, Ji = model.jacobian(ref[kk], imaging)
    basis = _basis(wp)
    z = w - wp + np.einsum("kij,kj->ki", Ja, ref[kk]) + np.einsum("kij,kj->ki", Ji, imaging)
    filt.set_linearisation(z, Ja, Ji, basis)
    return basis, Ji


def _two_point(plus: np.ndarray, minus: np.ndarray) -> np.ndarray:
    """One parameter's error directions (k, 2, 2) from the changes ``plus`` and ``minus`` (k, 2)
    it makes one sigma either side: ``plus / sqrt(2)`` and ``-minus / sqrt(2)``.

    Under a prior symmetric about the held value, the two points +-sigma (weight 1/2 each) give
    the error's second moment across samples ``i, j`` as ``(p_i p_j^T + m_i m_j^T) / 2``, which
    two independent N(0, 1) along these directions reproduce exactly. Where the response is
    linear (``minus = -plus``) both directions are ``plus / sqrt(2)`` and together count as
    ``plus``; where it is one-sided (an openness that cannot go below edge-on: one side moves,
    the other barely) the moving side counts ``1 / sqrt(2)`` of its change.
    """
    return np.stack([plus, -minus], axis=2) / np.sqrt(2.0)


def mirror_angles(angles: np.ndarray, rays: np.ndarray) -> np.ndarray:
    """The other branch of a single camera's attitudes (k, 2), rad: each normal reflected
    across the plane perpendicular to the line of sight ``rays`` (k, 3), lab frame.

    An ellipse seen by one camera is the image of a disc leaning towards the camera as well as
    of one leaning away by as much (the two candidates of
    :func:`tracking.disc_centroid.circle_normals`, mirror images to leading order in the disc's
    apparent size): they differ in the sign of the normal's component along the line of sight.
    """
    d = rays / np.linalg.norm(rays, axis=1, keepdims=True)
    n = disc_normal(angles[:, 0], angles[:, 1])
    m = n - 2.0 * np.einsum("ki,ki->k", n, d)[:, None] * d
    return np.column_stack(normal_angles(m))


def _branch_weight(t: np.ndarray, angles: np.ndarray, velocities: np.ndarray,
                   rays: np.ndarray) -> float:
    """Probability of the chosen branch against its mirror from the flight's motion at release:
    the normal's deviation ``delta_k`` from the lift direction over the first :data:`RELEASE_S`
    of the track (times ``t``, s), ``p ~ exp(-mean_k delta_k^2 / (2 LIFT_SIGMA^2))`` (a mean,
    not a sum: a throw's angle of attack and roll are one deviation)."""
    early = t <= t[0] + RELEASE_S
    lift = lift_direction(velocities[early])
    score = []
    for a in (angles[early], mirror_angles(angles[early], rays[early])):
        c = np.abs(np.einsum("ki,ki->k", disc_normal(a[:, 0], a[:, 1]), lift))
        score.append(-0.5 * float(np.mean(np.arccos(np.clip(c, 0.0, 1.0)) ** 2)) / LIFT_SIGMA**2)
    return float(1.0 / (1.0 + np.exp(np.clip(score[1] - score[0], -700.0, 700.0))))


def _with_mirror(angles: np.ndarray, cov: np.ndarray, held: np.ndarray, rays: np.ndarray,
                 weight: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One camera's attitudes as the two-branch mixture, with its held imaging parameters' errors.

    ``weight`` on branch ``a`` (``angles`` (k, 2), covariance ``cov`` (k, 2, 2) and the held
    parameters' error directions ``held`` (k, 2, p), :func:`_two_point`), ``1 - weight`` on its
    mirror ``b`` (:func:`mirror_angles`; ``cov`` and ``held`` mapped by its Jacobian ``J``). Returns the mean
    ``w a + (1 - w) b``, the covariance ``w cov + (1 - w) J cov J^T + sum_r c_r c_r^T`` and the
    error directions ``c`` (k, 2, r) common to the clip: ``sqrt(w) held``, ``sqrt(1 - w) J
    held`` and the branches' spread ``sqrt(w (1 - w)) (a - b)`` (those that are not zero). Where
    the branches are close (the disc seen nearly edge-on) the mean is the edge-on attitude with
    a sigma as wide as their separation. A branch with a weight below ``MIN_BRANCH`` is dropped
    (the other is taken as it is).
    """
    b = mirror_angles(angles, rays)
    h = 1e-6
    Jm = np.stack([(mirror_angles(angles + [h, 0.0], rays) - b) / h,
                   (mirror_angles(angles + [0.0, h], rays) - b) / h], axis=2)
    w = 1.0 if weight >= 1.0 - MIN_BRANCH else 0.0 if weight <= MIN_BRANCH else weight
    mean = w * angles + (1.0 - w) * b
    c = np.concatenate([np.sqrt(w) * held, np.sqrt(1.0 - w) * (Jm @ held),
                        np.sqrt(w * (1.0 - w)) * (angles - b)[:, :, None]], axis=2)
    c = c[:, :, np.any(c != 0.0, axis=(0, 1))]
    out = w * cov + (1.0 - w) * (Jm @ cov @ np.transpose(Jm, (0, 2, 1))) + c @ np.transpose(c, (0, 2, 1))
    return mean, 0.5 * (out + np.transpose(out, (0, 2, 1))), c


def track_attitude(meas: list, cameras: list[Camera], names: list[str], t: np.ndarray,
                   states: np.ndarray, groups: list, used: list[list[bool]], *,
                   radius: float,
                   imaging_prior: tuple[tuple[float, float], tuple[float, float]] = IMAGING_PRIOR
                   ) -> AttitudeResult | None:
    """:func:`estimate_attitude` of a position track's measurements (``tracking.track``'s step).

    ``meas`` the 2D measurements (:class:`tracking.back_end.Measurement`), ``cameras`` and
    ``names`` the rig's, ``t`` (K,) and ``states`` (K, >= 6) the smoothed position track (m,
    m/s), ``groups`` its observations per sample and ``used`` their kept flags: a detection the
    position smoother dropped is not used here either; ``imaging_prior`` as
    :func:`estimate_attitude`'s (a bad one raises ValueError). None if no kept detection has an
    ellipse.
    """
    _checked_prior(imaging_prior)
    index = {n: i for i, n in enumerate(names)}
    sample = {(o.camera, round(o.t, 9)): (k, bool(u))
              for k, (g, uk) in enumerate(zip(groups, used, strict=True))
              for o, u in zip(g, uk, strict=True)}
    rows = [(m, *sample.get((index.get(m.camera, -1), round(m.t, 9)), (-1, False))) for m in meas]
    rows = [(m, k) for m, k, u in rows if u]
    if not rows:
        return None
    ms = [m for m, _ in rows]
    try:
        return estimate_attitude(
            cameras, t, states[:, 0:3], states[:, 3:6], np.array([k for _, k in rows]),
            np.array([index[m.camera] for m in ms]), np.array([[m.u, m.v] for m in ms]),
            np.array([m.major for m in ms]), np.array([m.minor for m in ms]),
            np.array([m.angle for m in ms]), radius=radius, imaging_prior=imaging_prior)
    except ValueError:
        return None


def _raw_attitudes(model: ShapeModel, w: np.ndarray, k: np.ndarray, camera: np.ndarray,
                   scale: np.ndarray, use: np.ndarray, ref: np.ndarray, imaging: np.ndarray,
                   noise: AttitudeNoise) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per-time weighted least-squares attitudes from the kept shapes (step 3 of the module doc),
    the detections' imaging parameters ``imaging`` (J, 2) held.

    Returns the sample indices (m,), attitudes (m, 2) and covariances (m, 2, 2).
    """
    groups = np.unique(k[use])
    a = ref[groups].copy()
    pos = np.searchsorted(groups, k)
    sel = np.flatnonzero(use)
    sub = ShapeModel(model.cameras, model.camera[sel], model.X[sel], model.radius)
    prior = np.eye(2) / RAW_SIGMA_MAX**2
    for it in range(RAW_ITERATIONS + 1):
        wp, Ja, _ = sub.jacobian(a[pos[sel]], imaging[sel])
        if it == 0:
            W = np.linalg.inv(_shape_cov(noise, camera[sel], scale[sel], _basis(wp)))
        A = np.zeros((len(groups), 2, 2))
        g = np.zeros((len(groups), 2))
        np.add.at(A, pos[sel], np.einsum("kai,kab,kbj->kij", Ja, W, Ja))
        np.add.at(g, pos[sel], np.einsum("kai,kab,kb->ki", Ja, W, w[sel] - wp))
        cov = np.linalg.inv(A + prior)
        if it == RAW_ITERATIONS:
            break
        # Gauss-Newton with the weak prior about the smoothed attitude, which keeps a direction
        # the shapes do not fix where the smoother has it; angles of the disc's normal with n_z > 0
        a = a + np.einsum("kij,kj->ki", cov, g - (a - ref[groups]) / RAW_SIGMA_MAX**2)
        a = np.column_stack(normal_angles(disc_normal(a[:, 0], a[:, 1])))
    return groups, a, 0.5 * (cov + np.transpose(cov, (0, 2, 1)))
