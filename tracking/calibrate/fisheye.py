"""Wide lenses: OpenCV's fisheye model as the start of a calibration in the rig's lens model.

The rig has one camera model (:class:`tracking.camera.Camera`: ``K`` and ``k1 k2 p1 p2 k3``).
For a wide lens the plain calibration can start too far from the answer; the equidistant fisheye
model (:func:`cv2.fisheye.calibrate`) converges there. Its mapping is then converted to the
rig's model -- ``K`` and ``dist`` fitted by least squares to the fisheye's rays through a grid
over the whole image -- and :func:`cv2.calibrateCamera` refines that (``k3`` free) on the board
views themselves, so the result is a least-squares fit of the rig's model to the data.
"""

from __future__ import annotations

import cv2
import numpy as np
from scipy.optimize import least_squares

from .covariance import image_grid


def convert_fisheye(K: np.ndarray, D: np.ndarray, size: tuple[int, int]
                    ) -> tuple[np.ndarray, np.ndarray, float]:
    """``K``, ``dist (5,)`` of the rig's model closest to a fisheye ``K, D`` over the image.

    Returns the model and its largest pixel error over a 33-point-wide grid of the image.
    """
    grid = image_grid(size, n=33)
    norm = cv2.fisheye.undistortPoints(grid.reshape(-1, 1, 2).astype(np.float64), K, D).reshape(-1, 2)
    pts = np.column_stack([norm, np.ones(len(norm))])

    def resid(p: np.ndarray) -> np.ndarray:
        Kp = np.array([[p[0], 0.0, p[2]], [0.0, p[1], p[3]], [0.0, 0.0, 1.0]])
        uv, _ = cv2.projectPoints(pts, np.zeros(3), np.zeros(3), Kp, p[4:9])
        return (uv.reshape(-1, 2) - grid).ravel()

    p0 = np.array([K[0, 0], K[1, 1], K[0, 2], K[1, 2], 0.0, 0.0, 0.0, 0.0, 0.0])
    fit = least_squares(resid, p0, method="lm", xtol=1e-12, ftol=1e-12)
    p = fit.x
    err = float(np.max(np.linalg.norm(resid(p).reshape(-1, 2), axis=1)))
    return np.array([[p[0], 0.0, p[2]], [0.0, p[1], p[3]], [0.0, 0.0, 1.0]]), p[4:9], err


def calibrate_fisheye(obj: list[np.ndarray], img: list[np.ndarray], size: tuple[int, int]):
    """Calibrate through the fisheye model (see the module docstring).

    Returns ``K, dist (5,), rvecs, tvecs`` of the rig's model refined on the views, and
    ``{"fisheye_rms_px", "conversion_max_px"}``: the fisheye fit's RMS residual and the largest
    difference between its mapping and the converted one over the image, px.
    """
    crit = (cv2.TERM_CRITERIA_COUNT + cv2.TERM_CRITERIA_EPS, 200, 1e-12)
    o64 = [o.astype(np.float64).reshape(-1, 1, 3) for o in obj]
    i64 = [i.astype(np.float64).reshape(-1, 1, 2) for i in img]
    try:
        rms_f, Kf, Df, _, _ = cv2.fisheye.calibrate(
            o64, i64, size, None, None,
            flags=cv2.fisheye.CALIB_RECOMPUTE_EXTRINSIC | cv2.fisheye.CALIB_FIX_SKEW, criteria=crit)
    except cv2.error as exc:
        raise ValueError(f"the fisheye calibration failed ({str(exc).splitlines()[-1].strip()}); "
                         "try without --fisheye") from None
    K0, d0, err = convert_fisheye(Kf, Df, size)
    _, K, dist, rvecs, tvecs = cv2.calibrateCamera(obj, img, size, K0.copy(), d0.reshape(1, 5).copy(),
                                                   flags=cv2.CALIB_USE_INTRINSIC_GUESS, criteria=crit)
    return K, dist, rvecs, tvecs, {"fisheye_rms_px": float(rms_f), "conversion_max_px": err}
