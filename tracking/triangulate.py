"""Pixel measurement model of the disc and raw 3D recovery from one time's measurements.

Measurement model (all through :meth:`Camera.project`, i.e. with distortion):

* centre: ``(u, v) = project(X)`` for the disc centre ``X`` (world, m);
* apparent size (single camera): the major axis of the disc's image is the image of the
  diameter perpendicular to the line of sight, ``major = |project(X + D/2 e) - project(X - D/2 e)|``,
  with ``e`` the unit vector perpendicular to the viewing ray that images along the measured
  major-axis direction (``K^-1 (a, 0)`` in camera axes, made perpendicular to the ray). For a
  circle of diameter ``D`` this holds for any tilt (the diameter perpendicular to the line of
  sight is not foreshortened).

Raw 3D points: N-view DLT on undistorted pixels (``cv2.undistortPoints``) as a start, refined by
Gauss-Newton on the full model; the covariance is ``(J^T W J)^-1`` with ``W`` the inverse pixel
(and size) noise, i.e. the estimated pixel noise propagated to 3D.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .camera import Camera


@dataclass(frozen=True)
class Observation:
    """One camera's measurement of the disc at one time.

    ``t`` flight time (s); ``u, v`` distorted pixel centre (px); ``major`` full major axis (px,
    ``nan`` if unknown); ``direction`` unit image direction of the major axis (``(nan, nan)`` if
    unknown); ``frame`` the camera's frame index (-1 if unknown).
    """

    t: float
    camera: int
    u: float
    v: float
    major: float = float("nan")
    direction: tuple[float, float] = (float("nan"), float("nan"))
    frame: int = -1


def _major_direction(camera: Camera, X: np.ndarray, direction: tuple[float, float]) -> np.ndarray:
    """Unit world vectors (n, 3) perpendicular to the line of sight that image along ``direction``.

    For a pinhole, moving the pixel by ``a`` turns the ray by ``K^-1 (a, 0)`` in camera axes;
    its component perpendicular to the line of sight is the disc diameter that images there.
    """
    a = np.asarray(direction, dtype=np.float64)
    if not np.all(np.isfinite(a)):
        a = np.array([1.0, 0.0])
    d = X - camera.center
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    e = camera.R.T @ np.array([a[0] / camera.K[0, 0], a[1] / camera.K[1, 1], 0.0])
    e = e[None, :] - (d @ e)[:, None] * d
    return e / np.linalg.norm(e, axis=1, keepdims=True)


def predict_major(camera: Camera, X: np.ndarray, direction: tuple[float, float], diameter: float
                  ) -> np.ndarray:
    """Predicted full major axis (px) of the disc image for centres ``X`` (n, 3) world, m."""
    X = np.atleast_2d(np.asarray(X, dtype=np.float64))
    half = 0.5 * diameter * _major_direction(camera, X, direction)
    ends = camera.project(np.vstack([X + half, X - half]))
    n = len(X)
    return np.linalg.norm(ends[:n] - ends[n:], axis=1)


def measurement_function(cameras: list[Camera], obs: list[Observation], *, use_size: bool,
                         diameter: float):
    """``h(X)`` for a group of observations: (n, 3) centres -> (n, m) predicted measurements.

    Components per observation: ``u, v`` and, with ``use_size`` and a finite ``major``, ``major``.
    """

    def h(X: np.ndarray) -> np.ndarray:
        X = np.atleast_2d(X)
        n = len(X)
        cols = []
        for o in obs:
            cam = cameras[o.camera]
            if use_size and np.isfinite(o.major):
                half = 0.5 * diameter * _major_direction(cam, X, o.direction)
                uv = cam.project(np.vstack([X, X + half, X - half]))  # one projection call
                cols.append(uv[:n])
                cols.append(np.linalg.norm(uv[n:2 * n] - uv[2 * n:], axis=1)[:, None])
            else:
                cols.append(cam.project(X))
        return np.hstack(cols)

    return h


def measurement_vector(obs: list[Observation], *, use_size: bool) -> tuple[np.ndarray, np.ndarray]:
    """Stacked measurement ``z`` and a 0/1 mask of which entries are sizes (same order as h)."""
    z, is_size = [], []
    for o in obs:
        z += [o.u, o.v]
        is_size += [0, 0]
        if use_size and np.isfinite(o.major):
            z.append(o.major)
            is_size.append(1)
    return np.asarray(z, dtype=np.float64), np.asarray(is_size, dtype=bool)


def triangulate_dlt(cameras: list[Camera], obs: list[Observation]) -> np.ndarray:
    """Linear N-view triangulation (DLT) of undistorted pixel centres, world m (3,)."""
    rows = []
    for o in obs:
        cam = cameras[o.camera]
        u, v = cam.undistort_pixels([[o.u, o.v]])[0]
        P = cam.projection_matrix
        rows += [u * P[2] - P[0], v * P[2] - P[1]]
    _, _, vt = np.linalg.svd(np.asarray(rows))
    Xh = vt[-1]
    return Xh[:3] / Xh[3]


def mono_from_size(camera: Camera, o: Observation, diameter: float) -> np.ndarray:
    """Single-camera centre from the pinhole range ``r = f D / major`` along the pixel's ray."""
    f = 0.5 * (camera.K[0, 0] + camera.K[1, 1])
    r = f * diameter / o.major
    return camera.center + r * camera.rays([[o.u, o.v]])[0]


SIZE_SYSTEMATIC = 0.03  # default relative error of the apparent size common to a clip (1 sigma)


def size_scale_covariance(points: np.ndarray, centre: np.ndarray, fraction: float) -> np.ndarray:
    """Covariance (n, 3, 3), m^2, of single-camera points from an error of the apparent size
    common to the whole clip.

    The size measures the disc's visible outline, which differs from its true diameter by an
    amount set by its appearance (a rim whose colour is close to the background's, an edge-on
    view's faint tips, blur) that no frame of the clip reveals. A relative size error ``k`` moves
    each depth-from-size point ``X`` along its ray, ``X' = C + (X - C) / (1 + k)``, i.e. by
    ``-k (X - C)`` to first order; with ``k ~ N(0, fraction^2)`` the same for every sample the
    covariance is ``fraction^2 (X - C)(X - C)^T``, fully correlated between samples.

    Parameters
    ----------
    points : (n, 3) array
        Estimated positions, world frame, m.
    centre : (3,) array
        The camera centre, world frame, m.
    fraction : float
        Standard deviation of ``k`` (dimensionless).
    """
    d = np.asarray(points, dtype=np.float64).reshape(-1, 3) - np.asarray(centre, dtype=np.float64)
    return fraction**2 * np.einsum("ni,nj->nij", d, d)


def _jacobian_residual(h, z: np.ndarray, X: np.ndarray, step: float = 1e-4
                       ) -> tuple[np.ndarray, np.ndarray]:
    """Central-difference Jacobian of ``h`` at ``X`` and the residual ``z - h(X)`` (one ``h`` call)."""
    Z = h(np.vstack([X + step * np.eye(3), X - step * np.eye(3), X[None]]))
    return ((Z[:3] - Z[3:6]) / (2 * step)).T, z - Z[6]


def refine_point(h, z: np.ndarray, sigmas: np.ndarray, X0: np.ndarray, *, iterations: int = 5
                 ) -> tuple[np.ndarray, np.ndarray, float]:
    """Gauss-Newton weighted least squares ``min sum ((z - h(X)) / sigma)^2``.

    Returns the point (3,), its covariance ``(J^T W J)^-1`` (3, 3) and the chi-square.
    """
    X = np.asarray(X0, dtype=np.float64).copy()
    w = 1.0 / np.asarray(sigmas) ** 2
    J, r = _jacobian_residual(h, z, X)
    for _ in range(iterations):
        if not np.all(np.isfinite(r)) or not np.all(np.isfinite(J)):
            break
        A = J.T @ (w[:, None] * J)
        dx = np.linalg.solve(A, J.T @ (w * r))
        X += dx
        J, r = _jacobian_residual(h, z, X)
        if np.linalg.norm(dx) < 1e-7:
            break
    cov = np.linalg.inv(J.T @ (w[:, None] * J))
    return X, cov, float(np.sum(w * r * r))
