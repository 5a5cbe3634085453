"""Perspective bias of the disc's image centroid, and its correction.

The image of a circle's centre is not the centre of its image: under perspective the near
half of the disc images larger than the far half, which moves the image centroid by
~``f (r / Z)^2`` px (hundredths of a pixel here; ~2 sigma of the pixel noise of a clean 720p
render, and the same in every clip of a given throw and rig, so no noise model absorbs it).
The detector measures the centroid; the measurement model projects the centre. The tracker
subtracts the shift below from every detection that has an ellipse before 3D recovery
(:func:`perspective_offsets`, called by :func:`tracking.back_end.make_smoother`).

Exact model (the reference). A circle (centre ``C``, unit normal ``n``, radius ``r``) images
under a pinhole to the conic ``Q_px = K^-T H^-T diag(1, 1, -1) H^-1 K^-1``,
``H = [r a, r b, C_c]`` (``a, b`` orthonormal in-plane axes, ``C_c`` the centre in camera
axes). Its centre is ``x_e = -A^-1 q`` for ``Q_px = [[A, q], [q^T, c]]``:
:func:`centroid_offset` is ``x_e - pi(C)``.

Leading order (what is applied). In camera axes let ``s`` be a point of the disc relative to
``C``, ``Z = C_z``, ``p0 = C_xy / Z``. Its image is

    p = p0 + d1 - (s_z / Z) d1 + O(s^3),    d1 = (s_xy - p0 s_z) / Z,

and the image's area element varies as ``P_z^-3 ~ 1 - 3 s_z / Z``. Averaging over the disc
(``E[d1] = 0``) the centroid moves by ``-4 E[s_z d1] / Z``. On the plane ``s_z = g . d1`` with
``g = grad_p Z = -Z^2 n_xy / (n . C)``, so with the image's second-moment matrix
``M = E[d1 d1^T]`` (normalised image units, ``M = F^-1 M_px F^-1``, ``F = diag(fx, fy)``)

    delta = F 4 M n_xy / (n . (p0, 1))        (pixels).

A radially symmetric weighting of the disc scales the shift and ``M`` alike (both are
``E_w[s^2]``), so the detector's measured moments carry its own weighting: a rim that the
coverage normalisation under-weights (``tracking.detect``) shrinks the measured axes and the
shift by the same factor. The formula is checked against the exact conic and the renderer's
rim polygon in ``tests/test_tracking_centroid.py``.

The normal is not tracked. A measured ellipse (centre, moments ``M``: semi-axes ``2 sqrt(lambda)``)
is the base of a cone ``X^T Q X = 0`` through the camera centre; with ``Q``'s eigenvalues
``l1 >= l2 > 0 > l3`` (eigenvectors ``e1, e2, e3``) the planes cutting it in a circle have
normals ``sqrt((l1 - l2) / (l1 - l3)) e1 +- sqrt((l2 - l3) / (l1 - l3)) e3``
(:func:`circle_normals`). Of the two, the one that agrees best with the other cameras' at the
same time is used; with a single camera at that time, the one nearer the lab vertical (a disc
in flight is within a few tens of degrees of level; a single camera's depth error dwarfs the
shift anyway).
"""

from __future__ import annotations

import numpy as np

from .camera import Camera


def _plane_axes(n: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Orthonormal in-plane axes (k, 3) x 2 of unit normals ``n`` (k, 3)."""
    helper = np.where(np.abs(n[:, 2:3]) < 0.9, [[0.0, 0.0, 1.0]], [[1.0, 0.0, 0.0]])
    a = np.cross(n, helper)
    a /= np.linalg.norm(a, axis=1, keepdims=True)
    return a, np.cross(n, a)


def circle_homography(camera: Camera, X: np.ndarray, n: np.ndarray, radius: float) -> np.ndarray:
    """Homographies (k, 3, 3) from the unit circle's plane ``(x, y, 1)`` to undistorted pixels:
    ``P = K [r a, r b, R X + t]`` for circles with centres ``X`` and normals ``n`` (k, 3), world m
    (``a, b`` orthonormal in-plane axes)."""
    X, n = np.atleast_2d(X), np.atleast_2d(n)
    a, b = _plane_axes(n)
    H = np.stack([radius * a @ camera.R.T, radius * b @ camera.R.T, X @ camera.R.T + camera.t], axis=2)
    return camera.K @ H


def image_conics(camera: Camera, X: np.ndarray, n: np.ndarray, radius: float) -> np.ndarray:
    """Pixel conics (k, 3, 3) of circles with centres ``X`` and normals ``n`` (k, 3), world m."""
    Pinv = np.linalg.inv(circle_homography(camera, X, n, radius))
    return np.einsum("kji,jl,klm->kim", Pinv, np.diag([1.0, 1.0, -1.0]), Pinv)


def centroid_offset(camera: Camera, X: np.ndarray, n: np.ndarray, radius: float) -> np.ndarray:
    """Exact image-ellipse centre minus the projected centre (k, 2), px (undistorted pinhole).

    ``X`` circle centres (k, 3) and ``n`` unit normals (k, 3), world frame, m.
    """
    X = np.atleast_2d(X)
    Q = image_conics(camera, X, n, radius)
    centre = -np.linalg.solve(Q[:, :2, :2], Q[:, :2, 2][..., None])[..., 0]
    xc = X @ camera.R.T + camera.t
    pin = (xc @ camera.K.T)[:, :2] / xc[:, 2:3]
    return centre - pin


def ellipse_moments(major: np.ndarray, minor: np.ndarray, angle_deg: np.ndarray) -> np.ndarray:
    """Second central moments (k, 2, 2), px^2, of filled ellipses.

    ``major, minor`` full axes (px); ``angle_deg`` the minor axis' direction, degrees from +u
    towards +v (:class:`tracking.back_end.Measurement`'s convention). A semi-axis ``a`` has
    moment ``a^2 / 4``.
    """
    th = np.radians(np.asarray(angle_deg, dtype=np.float64))
    e_min = np.stack([np.cos(th), np.sin(th)], axis=-1)
    e_maj = np.stack([-e_min[..., 1], e_min[..., 0]], axis=-1)
    lam_maj = (np.asarray(major, dtype=np.float64) / 4.0) ** 2
    lam_min = (np.asarray(minor, dtype=np.float64) / 4.0) ** 2
    return (lam_maj[..., None, None] * e_maj[..., :, None] * e_maj[..., None, :]
            + lam_min[..., None, None] * e_min[..., :, None] * e_min[..., None, :])


def circle_normals(p: np.ndarray, M: np.ndarray) -> np.ndarray:
    """The two unit normals (k, 2, 3), camera axes, of circles imaging to the given ellipses.

    ``p`` ellipse centres (k, 2) and ``M`` second moments (k, 2, 2), both normalised image
    units (undistorted; ``x / z``). Each normal has ``n_z >= 0`` (``n`` and ``-n`` are the same
    disc). Degenerate ellipses (a zero axis) give NaN.
    """
    k = len(p)
    det = M[:, 0, 0] * M[:, 1, 1] - M[:, 0, 1] * M[:, 1, 0]
    good = np.isfinite(det) & (det > 0) & np.isfinite(p).all(axis=1)
    W = np.linalg.inv(4.0 * np.where(good[:, None, None], M, np.eye(2)))  # (x - p)^T W (x - p) = 1
    Wp = np.einsum("kij,kj->ki", W, p)
    Q = np.zeros((k, 3, 3))
    Q[:, :2, :2] = W
    Q[:, :2, 2] = Q[:, 2, :2] = -Wp
    Q[:, 2, 2] = np.einsum("ki,ki->k", p, Wp) - 1.0
    ok = good & np.all(np.isfinite(Q), axis=(1, 2))
    lam, V = np.linalg.eigh(np.where(ok[:, None, None], Q, np.eye(3)))      # ascending
    # an ellipse's cone has two eigenvalues of one sign: make them the positive pair
    flip = np.sum(lam > 0, axis=1) == 1
    lam = np.where(flip[:, None], -lam[:, ::-1], lam)
    V = np.where(flip[:, None, None], V[:, :, ::-1], V)
    l1, l2, l3 = lam[:, 2], lam[:, 1], lam[:, 0]
    e1, e3 = V[:, :, 2], V[:, :, 0]
    a = np.sqrt(np.clip((l1 - l2) / (l1 - l3), 0.0, 1.0))[:, None]
    b = np.sqrt(np.clip((l2 - l3) / (l1 - l3), 0.0, 1.0))[:, None]
    n = np.stack([a * e1 + b * e3, a * e1 - b * e3], axis=1)
    n /= np.linalg.norm(n, axis=2, keepdims=True)
    n *= np.where(n[:, :, 2:3] < 0, -1.0, 1.0)
    n[~ok] = np.nan
    return n


def leading_offset(camera: Camera, p: np.ndarray, M: np.ndarray, n: np.ndarray) -> np.ndarray:
    """Leading-order centroid shift (k, 2), px: ``F 4 M n_xy / (n . (p, 1))``.

    ``p`` (k, 2) and ``M`` (k, 2, 2) normalised image units (see :func:`circle_normals`);
    ``n`` (k, 3) unit plane normals, camera axes (either sign).
    """
    f = np.array([camera.K[0, 0], camera.K[1, 1]])
    denom = n[:, 0] * p[:, 0] + n[:, 1] * p[:, 1] + n[:, 2]
    return f * 4.0 * np.einsum("kij,kj->ki", M, n[:, :2]) / denom[:, None]


def candidate_normals(cameras: list[Camera], camera: np.ndarray, uv: np.ndarray, M_px: np.ndarray
                      ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Both candidate disc normals of each detection's ellipse, world frame (:func:`circle_normals`).

    Parameters
    ----------
    cameras : list of Camera
        The rig's cameras.
    camera : (k,) int
        Index into ``cameras`` of each detection (others, e.g. -1, are skipped).
    uv : (k, 2) float
        Measured (distorted) centres, px.
    M_px : (k, 2, 2) float
        Second central moments of the ellipses, px^2 (:func:`ellipse_moments`); NaN where unknown.

    Returns
    -------
    p : (k, 2)
        Undistorted normalised centres (0 where skipped).
    M : (k, 2, 2)
        Moments in normalised image units, ``F^-1 M_px F^-1`` (0 where skipped).
    lab : (k, 2, 3)
        The two unit normals, world frame (``R^T n``); NaN where unknown or degenerate.
    ok : (k,) bool
        Whether both candidates are finite.
    """
    camera = np.asarray(camera, dtype=int)
    uv = np.asarray(uv, dtype=np.float64).reshape(-1, 2)
    k = len(uv)
    M_px = np.asarray(M_px, dtype=np.float64).reshape(k, 2, 2)
    ok = np.isfinite(M_px).all(axis=(1, 2))
    p = np.zeros((k, 2))
    M = np.zeros((k, 2, 2))
    lab = np.full((k, 2, 3), np.nan)
    for c, cam in enumerate(cameras):
        sel = np.flatnonzero(ok & (camera == c))
        if sel.size:
            # normalised image units: p = K^-1 (u, v, 1) undistorted, M = F^-1 M_px F^-1
            p[sel] = cam.normalised(uv[sel])
            Fi = np.linalg.inv(cam.K)[:2, :2]
            M[sel] = Fi @ M_px[sel] @ Fi.T
            lab[sel] = circle_normals(p[sel], M[sel]) @ cam.R      # R^T n, row-wise
    ok &= np.isfinite(lab).all(axis=(1, 2))
    return p, M, lab, ok


def choose_normals(lab: np.ndarray, t: np.ndarray, ok: np.ndarray, *,
                   reference: np.ndarray | None = None) -> np.ndarray:
    """Index (k,) of the candidate normal (of :func:`candidate_normals`) taken per detection.

    Detections at one time (equal ``t``) share the disc's normal: each takes the candidate that
    agrees best with the other detections' candidates at its time (summed over them of the
    largest ``|cos|`` of the angle between normals; ``n`` and ``-n`` are the same disc). A
    detection alone at its time takes the candidate nearest ``reference`` (k, 3), world frame
    (default: the lab vertical).
    """
    ref = np.broadcast_to([0.0, 0.0, 1.0] if reference is None else reference, (len(lab), 3))
    choice = np.argmax(np.abs(np.einsum("kad,kd->ka", np.nan_to_num(lab), ref)), axis=1)
    sel = np.flatnonzero(ok)
    _, group, count = np.unique(np.asarray(t, dtype=np.float64)[sel], return_inverse=True,
                                return_counts=True)
    order = np.argsort(group, kind="stable")
    slot = np.empty(len(sel), dtype=int)              # position within its time's group
    slot[order] = np.arange(len(sel)) - np.repeat(np.cumsum(count) - count, count)
    L = np.zeros((len(count), max(count, default=0), 2, 3))
    L[group, slot] = lab[sel]
    best = np.abs(np.einsum("giad,gjbd->giajb", L, L)).max(axis=4)      # (G, m, 2, m)
    mm = L.shape[1]
    best[:, np.arange(mm), :, np.arange(mm)] = 0.0                       # not with itself
    multi = count[group] >= 2
    choice[sel[multi]] = np.argmax(best.sum(axis=3)[group, slot], axis=1)[multi]
    return choice


def perspective_offsets(cameras: list[Camera], camera: np.ndarray, t: np.ndarray, uv: np.ndarray,
                        major: np.ndarray, minor: np.ndarray, angle: np.ndarray) -> np.ndarray:
    """Perspective shift (k, 2), px, of each detection's centroid from the disc centre's image.

    Parameters
    ----------
    cameras : list of Camera
        The rig's cameras.
    camera : (k,) int
        Index into ``cameras`` of each detection.
    t : (k,) float
        Detection times, s (detections at one time share the disc's normal).
    uv : (k, 2) float
        Measured (distorted) centres, px.
    major, minor, angle : (k,) float
        Measured full axes (px) and minor-axis direction (degrees), as in
        :class:`tracking.back_end.Measurement`; NaN where unknown (no shift is applied).

    Returns
    -------
    ndarray (k, 2)
        ``delta`` to subtract from ``uv``; 0 where the ellipse is unknown or degenerate.
    """
    camera = np.asarray(camera, dtype=int)
    M_px = ellipse_moments(major, minor, angle)
    M_px[~(np.asarray(minor, dtype=np.float64) > 0)] = np.nan
    p, M, lab, ok = candidate_normals(cameras, camera, uv, M_px)
    # the candidate agreeing best with the other cameras' candidates at the same time; alone:
    # nearest vertical
    choice = choose_normals(lab, t, ok)
    out = np.zeros((len(p), 2))
    for c, cam in enumerate(cameras):
        sel = np.flatnonzero(ok & (camera == c))
        if sel.size:
            n_cam = lab[sel, choice[sel]] @ cam.R.T
            out[sel] = leading_offset(cam, p[sel], M[sel], n_cam)
    return np.where(np.isfinite(out), out, 0.0)
