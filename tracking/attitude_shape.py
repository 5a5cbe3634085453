"""The disc's attitude seen in one image: the shape of its ellipse as a function of the normal.

Angles and normal. The model's rotation ``R = B(theta) C(phi)`` maps lab to disc-plane
coordinates (:mod:`dynamics.model`), so the disc normal in the lab frame is its last row,

    n(phi, theta) = (sin theta, -sin phi cos theta, cos phi cos theta),

and back ``theta = asin n_x``, ``phi = atan2(-n_y, n_z)`` for the sign with ``n_z > 0`` (``n``
and ``-n`` are the same disc).

Measured shape. A detection's ellipse has second central moments ``M`` (px^2; its full axes
and minor-axis angle, :func:`tracking.disc_centroid.ellipse_moments`), mapped to undistorted
pixels by the local Jacobian ``J`` of the undistortion (``J M J^T``). Its traceless part
``T = ((M_uu - M_vv) / 2, M_uv)`` and trace ``tr`` give the shape vector

    w = 2 T / tr,          |w| = (l1 - l2) / (l1 + l2),   direction 2 psi,

(``l1 >= l2`` the moments along the axes, ``psi`` the minor axis' direction). It does not
depend on the ellipse's size, so a radially symmetric weighting of the disc by the detector
(its rim band, :mod:`tracking.detect`) leaves it unchanged, and it is smooth in the normal:
seen edge-on (``l2 -> 0``) ``|w| -> 1`` quadratically in the opening angle, so an edge-on view
carries no first-order information on which way, or how far, the disc is open.

Predicted shape. The rim circle (centre ``X`` from the position track, normal ``n``, radius
``r``) images to an ellipse whose moments ``M_e`` follow exactly (pinhole perspective) from its
dual conic (:func:`exact_shape`); ``l1 >= l2`` its principal moments. The measured ellipse
differs from it in two ways that each camera's two *imaging parameters* describe:

* the imaging chain (optics, pixel sampling, the codec) blurs the disc, adding a variance
  ``b`` (px^2, isotropic; the *blur*) to every measured moment;
* the detector weights the disc (its rim band, which the threshold cuts more or less where it
  is a few pixels wide, :mod:`tracking.detect`), which scales the moments by ``k`` (no effect on
  the shape) and the minor one by ``kappa`` more (the *squash*; on rendered footage 0.93-1.05
  where the disc is open).

So ``M ~ k (diag(l1, kappa l2) + b' I)`` in the ellipse's axes (``b' = b / k``) and

    w = (l1 - kappa l2) / (l1 + kappa l2 + 2 b') (cos 2 psi, sin 2 psi),

with one ``(b', kappa)`` per camera (:mod:`tracking.attitude_filter` estimates them with the
attitude; on rendered footage ``b'`` ~0.3-0.5 px^2). The blur matters where the disc is seen
nearly edge-on (there the minor moment is ``b`` rather than the disc's own, and ignoring it
makes a disc seen edge-on look several degrees open), the squash where it is open.
"""

from __future__ import annotations

import numpy as np

from .camera import Camera
from .disc_centroid import circle_homography, ellipse_moments

#: Step of the central differences of the shape with respect to phi and theta, rad.
ANGLE_STEP = 1e-5


def disc_normal(phi: np.ndarray, theta: np.ndarray) -> np.ndarray:
    """Unit disc normals (k, 3), lab frame: the last row of ``R = B(theta) C(phi)`` (rad)."""
    phi, theta = np.asarray(phi, dtype=np.float64), np.asarray(theta, dtype=np.float64)
    ct = np.cos(theta)
    return np.stack([np.sin(theta), -np.sin(phi) * ct, np.cos(phi) * ct], axis=-1)


def normal_angles(n: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(phi, theta)`` (rad) of unit normals (..., 3), lab frame, taking the sign with ``n_z > 0``."""
    n = np.asarray(n, dtype=np.float64)
    n = np.where(n[..., 2:3] < 0, -n, n)
    return np.arctan2(-n[..., 1], n[..., 2]), np.arcsin(np.clip(n[..., 0], -1.0, 1.0))


def lift_direction(velocity: np.ndarray) -> np.ndarray:
    """Unit vectors (k, 3) perpendicular to ``velocity`` (k, 3), lab frame, in the vertical
    plane through it and pointing up: the disc normal of a flight at zero angle of attack and
    zero roll (the lab vertical where the velocity is zero or vertical)."""
    v = np.asarray(velocity, dtype=np.float64).reshape(-1, 3)
    speed = np.linalg.norm(v, axis=1, keepdims=True)
    vh = np.divide(v, speed, out=np.zeros_like(v), where=speed > 0)
    up = np.array([0.0, 0.0, 1.0]) - vh[:, 2:3] * vh
    norm = np.linalg.norm(up, axis=1, keepdims=True)
    return np.where(norm > 1e-6, up / np.where(norm > 1e-6, norm, 1.0), [[0.0, 0.0, 1.0]])


def shape_from_moments(M: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Traceless part ``T`` (k, 2) and trace (k,) of moments ``M`` (k, 2, 2)."""
    T = np.stack([0.5 * (M[:, 0, 0] - M[:, 1, 1]), M[:, 0, 1]], axis=1)
    return T, M[:, 0, 0] + M[:, 1, 1]


def measured_shape(camera: Camera, uv: np.ndarray, major: np.ndarray, minor: np.ndarray,
                   angle: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(T, tr)`` (px^2, undistorted pixels) of measured ellipses of one camera.

    ``uv`` (k, 2) distorted centres (px); ``major, minor`` full axes (px) and ``angle`` the
    minor axis' direction (degrees), as in :class:`tracking.back_end.Measurement`.
    """
    uv = np.asarray(uv, dtype=np.float64).reshape(-1, 2)
    M = ellipse_moments(major, minor, angle).reshape(-1, 2, 2)
    if np.any(camera.dist != 0) and len(uv):
        h = 0.5  # px: the distortion's Jacobian varies over hundreds of pixels
        pts = np.concatenate([uv, uv + [h, 0.0], uv + [0.0, h]])
        und = camera.undistort_pixels(pts).reshape(3, -1, 2)
        J = np.stack([(und[1] - und[0]) / h, (und[2] - und[0]) / h], axis=2)   # d und / d uv
        M = J @ M @ np.transpose(J, (0, 2, 1))
    return shape_from_moments(M)


def exact_shape(camera: Camera, X: np.ndarray, n: np.ndarray, radius: float
                ) -> tuple[np.ndarray, np.ndarray]:
    """``(T_e, tr_e)`` (px^2, undistorted pixels) of the rim circles (centres ``X``, unit normals
    ``n``, both (k, 3) lab frame, m; ``radius`` m) imaged by ``camera`` (exact perspective).

    From the dual conic ``D = P diag(1, 1, -1) P^T`` (``P`` the circle's homography,
    :func:`tracking.disc_centroid.circle_homography``), which stays regular where the point
    conic degenerates (seen edge-on the image is a segment): with ``c = D[:2, 2] / D[2, 2]`` the
    ellipse centre, ``M_e = (c c^T - D[:2, :2] / D[2, 2]) / 4``.
    """
    P = circle_homography(camera, X, n, radius)
    D = np.einsum("kij,j,klj->kil", P, np.array([1.0, 1.0, -1.0]), P)
    c = D[:, :2, 2] / D[:, 2:3, 2]
    M = 0.25 * (np.einsum("ki,kj->kij", c, c) - D[:, :2, :2] / D[:, 2:3, 2:3])
    return shape_from_moments(M)


def shape_vector(T: np.ndarray, tr: np.ndarray, blur: np.ndarray | float = 0.0,
                 squash: np.ndarray | float = 1.0) -> np.ndarray:
    """``w`` (k, 2) of moments with traceless part ``T`` (k, 2) and trace ``tr`` (k,), px^2, imaged
    with ``blur`` (px^2) and ``squash`` (see the module docstring; defaults: as they are)."""
    blur = np.asarray(blur, dtype=np.float64)
    squash = np.asarray(squash, dtype=np.float64)
    half = np.linalg.norm(T, axis=1)                                    # (l1 - l2) / 2
    l1, l2 = 0.5 * tr + half, 0.5 * tr - half
    u = np.divide(T, half[:, None], out=np.zeros_like(T), where=half[:, None] > 0)
    return ((l1 - squash * l2) / (l1 + squash * l2 + 2.0 * blur))[:, None] * u


class ShapeModel:
    """Predicted shape vectors of a set of detections as a function of the disc's attitude.

    Parameters
    ----------
    cameras : list of Camera
    camera : (k,) int
        Camera index of each detection.
    X : (k, 3) float
        Disc centre at each detection, lab frame, m (from the position track).
    radius : float
        Disc radius, m.
    """

    def __init__(self, cameras: list[Camera], camera: np.ndarray, X: np.ndarray, radius: float) -> None:
        self.cameras = cameras
        self.camera = np.asarray(camera, dtype=int)
        self.X = np.asarray(X, dtype=np.float64).reshape(-1, 3)
        self.radius = float(radius)
        self._sel = [np.flatnonzero(self.camera == c) for c in range(len(cameras))]

    def exact(self, angles: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(T_e, tr_e)`` (k, 2), (k,) of every detection for attitudes ``angles`` (k, 2) = (phi, theta)."""
        n = disc_normal(angles[:, 0], angles[:, 1])
        T, tr = np.zeros((len(n), 2)), np.zeros(len(n))
        for cam, sel in zip(self.cameras, self._sel, strict=True):
            if sel.size:
                T[sel], tr[sel] = exact_shape(cam, self.X[sel], n[sel], self.radius)
        return T, tr

    def predict(self, angles: np.ndarray, imaging: np.ndarray) -> np.ndarray:
        """Shape vectors (k, 2) for attitudes (k, 2) and imaging parameters (k, 2) = (blur px^2,
        squash)."""
        T, tr = self.exact(angles)
        return shape_vector(T, tr, imaging[:, 0], imaging[:, 1])

    def jacobian(self, angles: np.ndarray, imaging: np.ndarray
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(w, dw/d(phi, theta) (k, 2, 2), dw/d(blur, squash) (k, 2, 2))`` at attitudes (k, 2)
        and imaging parameters (k, 2).

        The angle derivatives are central differences (step :data:`ANGLE_STEP`); the imaging
        ones analytic: with ``D = l1 + kappa l2 + 2 b'`` and ``u`` the unit direction of ``w``,
        ``dw/db' = -2 w / D`` and ``dw/dkappa = -2 l2 (l1 + b') u / D^2``.
        """
        angles = np.asarray(angles, dtype=np.float64).reshape(-1, 2)
        imaging = np.asarray(imaging, dtype=np.float64).reshape(-1, 2)
        k = len(angles)
        h = ANGLE_STEP
        steps = np.array([[0.0, 0.0], [h, 0.0], [-h, 0.0], [0.0, h], [0.0, -h]])
        stacked = (angles[None] + steps[:, None]).reshape(-1, 2)
        big = ShapeModel(self.cameras, np.tile(self.camera, 5), np.tile(self.X, (5, 1)), self.radius)
        T, tr = big.exact(stacked)
        im = np.tile(imaging, (5, 1))
        w = shape_vector(T, tr, im[:, 0], im[:, 1]).reshape(5, k, 2)
        J = np.stack([(w[1] - w[2]) / (2 * h), (w[3] - w[4]) / (2 * h)], axis=2)
        b, kappa = imaging[:, 0], imaging[:, 1]
        half = np.linalg.norm(T[:k], axis=1)
        l1, l2 = 0.5 * tr[:k] + half, 0.5 * tr[:k] - half
        u = np.divide(T[:k], half[:, None], out=np.zeros((k, 2)), where=half[:, None] > 0)
        D = l1 + kappa * l2 + 2.0 * b
        dimg = np.stack([-2.0 * w[0] / D[:, None], (-2.0 * l2 * (l1 + b) / D**2)[:, None] * u], axis=2)
        return w[0], J, dimg
