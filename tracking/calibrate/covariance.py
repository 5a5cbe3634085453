"""Uncertainty of a calibration from the Gauss-Newton normal matrix of its residuals.

For residuals ``r`` (detected minus projected pixels, all views stacked) and their Jacobian ``J``
with respect to the free intrinsics and every view's pose (:func:`cv2.projectPoints`' Jacobian:
``rvec tvec fx fy cx cy k1 k2 p1 p2 k3``), the covariance is
``sigma^2 (J^T J)^-1`` with ``sigma^2 = |r|^2 / (n - p)`` (``n`` residuals, ``p`` parameters);
the intrinsics' block of it is their covariance with every pose marginalised. This is what
:func:`cv2.calibrateCameraExtended` reports as ``stdDeviationsIntrinsics`` (its diagonal),
here with the off-diagonal terms that propagating it to the lens' mapping needs.
"""

from __future__ import annotations

from typing import Any

import cv2
import numpy as np

from ..camera import Camera

#: Intrinsic parameters in OpenCV's order.
INTRINSIC_NAMES: tuple[str, ...] = ("fx", "fy", "cx", "cy", "k1", "k2", "p1", "p2", "k3")


def intrinsic_covariance(camera: Camera, board: Any, views: list, *, free: list[bool]) -> np.ndarray:
    """Covariance (9, 9) of ``fx fy cx cy k1 k2 p1 p2 k3`` (0 rows/columns for fixed ones).

    Parameters
    ----------
    camera : Camera
        The calibrated intrinsics.
    board : Board
    views : list of BoardView
        With ``rvec``, ``tvec`` (board -> camera) from the calibration.
    free : list of 9 bool
        Which intrinsics were estimated.
    """
    free_idx = [i for i, f in enumerate(free) if f]
    nv = len(views)
    p = len(free_idx) + 6 * nv
    rows = []
    res = []
    for k, v in enumerate(views):
        proj, jac = cv2.projectPoints(board.corners[v.ids], v.rvec, v.tvec, camera.K, camera.dist)
        jac = np.asarray(jac, dtype=np.float64)
        block = np.zeros((jac.shape[0], p))
        block[:, :len(free_idx)] = jac[:, 6:15][:, free_idx]
        block[:, len(free_idx) + 6 * k:len(free_idx) + 6 * k + 6] = jac[:, :6]
        rows.append(block)
        res.append((v.uv - proj.reshape(-1, 2)).reshape(-1))
    J = np.vstack(rows)
    r = np.concatenate(res)
    dof = max(len(r) - p, 1)
    sigma2 = float(r @ r) / dof
    cov_all = sigma2 * np.linalg.pinv(J.T @ J)
    cov = np.zeros((9, 9))
    m = len(free_idx)
    cov[np.ix_(free_idx, free_idx)] = cov_all[:m, :m]
    return cov


def _with_params(camera: Camera, params: np.ndarray) -> Camera:
    fx, fy, cx, cy = params[:4]
    K = np.array([[fx, camera.K[0, 1], cx], [0.0, fy, cy], [0.0, 0.0, 1.0]])
    return camera.with_(K=K, dist=params[4:9])


def camera_params(camera: Camera) -> np.ndarray:
    """``fx fy cx cy k1 k2 p1 p2 k3`` of a camera (9,)."""
    return np.array([camera.K[0, 0], camera.K[1, 1], camera.K[0, 2], camera.K[1, 2], *camera.dist])


def undistortion_field(camera: Camera, uv: Any) -> np.ndarray:
    """Lens displacement at distorted pixels ``uv`` (n, 2): ideal minus distorted pixel, px.

    The ideal pixel is the undistorted point drawn with the same ``K``
    (:meth:`Camera.undistort_pixels`), so the field is what the distortion coefficients do to
    the image, apart from ``K``.
    """
    uv = np.asarray(uv, dtype=np.float64).reshape(-1, 2)
    return camera.undistort_pixels(uv) - uv


def field_std(camera: Camera, cov: np.ndarray, uv: Any, *, eps: float = 1e-6) -> np.ndarray:
    """RMS length (n,), px, of the error of :func:`undistortion_field` at ``uv``.

    First-order propagation of ``cov`` (over ``fx fy cx cy k1 k2 p1 p2 k3``) through the field
    at each point: ``sqrt(trace(J_i cov J_i^T))`` with the 2 x 9 Jacobian ``J_i`` by central
    differences (relative step ``eps``).
    """
    uv = np.asarray(uv, dtype=np.float64).reshape(-1, 2)
    p0 = camera_params(camera)
    jac = np.zeros((len(uv), 2, 9))
    for i in range(9):
        if cov[i, i] <= 0:
            continue
        h = eps * max(abs(p0[i]), 1.0) if i < 4 else eps
        up, dn = p0.copy(), p0.copy()
        up[i] += h
        dn[i] -= h
        jac[:, :, i] = (undistortion_field(_with_params(camera, up), uv)
                        - undistortion_field(_with_params(camera, dn), uv)) / (2 * h)
    var = np.einsum("nai,ij,naj->n", jac, cov, jac)
    return np.sqrt(np.maximum(var, 0.0))


def image_grid(size: tuple[int, int], *, n: int = 17) -> np.ndarray:
    """An ``n x m`` grid of pixels (m from the aspect) over the whole image, edges included (k, 2)."""
    w, h = size
    m = max(2, int(round(n * h / w)))
    uu, vv = np.meshgrid(np.linspace(0, w - 1, n), np.linspace(0, h - 1, m))
    return np.column_stack([uu.ravel(), vv.ravel()])
