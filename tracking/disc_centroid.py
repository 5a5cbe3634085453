"""Perspective bias of the disc's image centroid: the image of a circle's centre is not its centre.

A circle (centre ``C``, unit normal ``n``, radius ``r``; world, m) images under a pinhole to the
ellipse of the conic ``Q_px = K^-T H^-T diag(1, 1, -1) H^-1 K^-1`` with ``H = [r a, r b, C_c]``
(``a, b`` orthonormal in-plane axes and ``C_c`` the centre, camera frame). The detector measures
the centre of that ellipse (its area centroid), ``x_e = -A^-1 q`` for ``Q_px = [[A, q], [q^T, c]]``,
whereas the measurement model projects ``C``; near the limb the near half of the disc images
larger than the far half, which moves the centroid by ~``f (r / Z)^2`` px (hundredths of a pixel
here, the same size as the averaged noise of a whole flight). :func:`centroid_offset` is
``x_e - pi(C)`` on the undistorted pinhole (the lens distortion changes a 0.02 px shift by far
less than the noise).

The normal is not tracked; :func:`fit_normals` estimates it per time from the measured ellipse
shapes of all cameras (normalised second-moment matrices, least squares over a grid of normals
on the upper hemisphere; ``n`` and ``-n`` are the same disc), which also resolves the two-fold
ambiguity of a single view when two cameras see the disc.

Status: a measured and tested model of the bias (``tests/test_inference_correlated.py`` checks
it against the renderer's rim-polygon centroid), not yet applied by :func:`tracking.track`:
removing it from the detections lowers the 3D error, but then the noise-model fit of
:mod:`tracking.smoother` picks a shorter correlation time on short clips and the smoothed
sigma becomes overconfident (on the 0.6 s 1080p stereo clip of ``tests/test_tracking_accuracy.py``:
smoothed RMSE 1.19 -> 0.98 mm, raw 1.75 -> 1.63 mm, but the smoothed normalised-error std 1.18 -> 1.59,
outside its 0.7-1.4 bound). Applying it needs a sturdier noise-model fit first.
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


def image_conics(camera: Camera, X: np.ndarray, n: np.ndarray, radius: float) -> np.ndarray:
    """Pixel conics (k, 3, 3) of circles with centres ``X`` and normals ``n`` (k, 3), world m."""
    X, n = np.atleast_2d(X), np.atleast_2d(n)
    a, b = _plane_axes(n)
    H = np.stack([radius * a @ camera.R.T, radius * b @ camera.R.T, X @ camera.R.T + camera.t], axis=2)
    P = camera.K @ H                                     # plane (x, y, 1) -> pixels
    Pinv = np.linalg.inv(P)
    return np.einsum("kji,jl,klm->kim", Pinv, np.diag([1.0, 1.0, -1.0]), Pinv)


def _centre_and_shape(Q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Ellipse centres (k, 2) and unit-trace second-moment matrices (k, 2, 2) of conics."""
    A, q = Q[:, :2, :2], Q[:, :2, 2]
    centre = -np.linalg.solve(A, q[..., None])[..., 0]
    M = np.linalg.inv(A)
    M /= np.trace(M, axis1=1, axis2=2)[:, None, None]
    return centre, M


def centroid_offset(camera: Camera, X: np.ndarray, n: np.ndarray, radius: float) -> np.ndarray:
    """Image-ellipse centre minus the projected centre (k, 2), px (undistorted pinhole)."""
    X = np.atleast_2d(X)
    centre, _ = _centre_and_shape(image_conics(camera, X, n, radius))
    xc = X @ camera.R.T + camera.t
    pin = (xc @ camera.K.T)[:, :2] / xc[:, 2:3]
    return centre - pin


def shape_matrix(major: float, minor: float, angle_deg: float) -> np.ndarray:
    """Unit-trace second-moment matrix (2, 2) of an ellipse; ``angle`` = minor-axis direction."""
    c, s = np.cos(np.radians(angle_deg)), np.sin(np.radians(angle_deg))
    e_min, e_maj = np.array([c, s]), np.array([-s, c])
    M = major**2 * np.outer(e_maj, e_maj) + minor**2 * np.outer(e_min, e_min)
    return M / np.trace(M)


def hemisphere_grid(n_polar: int = 40, n_azimuth: int = 120) -> np.ndarray:
    """Unit normals (k, 3) covering the upper hemisphere (``n`` and ``-n`` are the same disc)."""
    th = np.arccos(1.0 - (np.arange(n_polar) + 0.5) / n_polar)      # uniform in cos(polar)
    ph = 2 * np.pi * np.arange(n_azimuth) / n_azimuth
    T, F = np.meshgrid(th, ph, indexing="ij")
    return np.column_stack([np.sin(T).ravel() * np.cos(F).ravel(), np.sin(T).ravel() * np.sin(F).ravel(),
                            np.cos(T).ravel()])


def fit_normal(cameras: list[Camera], X: np.ndarray, shapes: list[tuple[int, np.ndarray]], radius: float,
               grid: np.ndarray) -> np.ndarray:
    """The grid normal whose predicted ellipse shapes best match the measured ones (3,).

    ``shapes``: ``(camera index, unit-trace moment matrix)`` per camera seeing the disc at ``X``.
    """
    cost = np.zeros(len(grid))
    Xk = np.broadcast_to(X, grid.shape)
    for ci, M in shapes:
        _, Mp = _centre_and_shape(image_conics(cameras[ci], Xk, grid, radius))
        cost += np.sum((Mp - M) ** 2, axis=(1, 2))
    return grid[int(np.argmin(cost))]
