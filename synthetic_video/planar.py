"""A textured plane seen by a camera, anti-aliased by supersampling, with exact lens geometry.

Used for calibration boards in front of a camera (:mod:`synthetic_video.board`) and for flat
field markers on the ground (:mod:`synthetic_video.markers`). The geometry is the project's one
camera model: every sub-pixel sample's ray comes from :meth:`tracking.camera.Camera.normalised`
(OpenCV's distortion inverted to convergence), so an edge of the texture lands where
:meth:`~tracking.camera.Camera.project` puts it.

Conventions: pixel centres at integers (OpenCV); a pixel ``(x, y)`` is the mean of
``s x s`` samples at ``x + (i + 1/2) / s - 1/2``, ``i = 0..s-1`` (same in y). The plane is
``z = 0`` of a frame ``F`` with ``x_cam = R x_F + t`` (for a board, ``F`` is the board frame;
for ground markers, the world frame).
"""

from __future__ import annotations

import cv2
import numpy as np

from tracking.camera import Camera

Box = tuple[int, int, int, int]  # x0, y0, x1, y1 (pixels, x1 and y1 exclusive)


def sample_offsets(supersample: int) -> np.ndarray:
    """Sub-pixel sample offsets (s,) from a pixel centre, px."""
    s = int(supersample)
    return (np.arange(s) + 0.5) / s - 0.5


class SampleRays:
    """Normalised image coordinates ``(x/z, y/z)`` of every sub-pixel sample of a camera.

    Computed once (the inverse distortion is the costly part) and sliced per box.

    Parameters
    ----------
    camera : Camera
        Its ``K`` and ``dist`` are used (not its pose).
    supersample : int
        Samples per pixel per axis.
    box : (x0, y0, x1, y1), optional
        Only the pixels of this box (default: the whole image).
    """

    def __init__(self, camera: Camera, *, supersample: int = 3, box: Box | None = None) -> None:
        self.s = int(supersample)
        if self.s < 1:
            raise ValueError(f"supersample must be >= 1, got {supersample}")
        w, h = camera.image_size
        self.box = (0, 0, w, h) if box is None else tuple(int(v) for v in box)
        x0, y0, x1, y1 = self.box
        off = sample_offsets(self.s)
        xs = (np.arange(x0, x1)[:, None] + off[None, :]).ravel()
        ys = (np.arange(y0, y1)[:, None] + off[None, :]).ravel()
        self.norm = np.empty((len(ys), len(xs), 2), dtype=np.float32)
        for r0 in range(0, len(ys), 256):  # in bands: bounded temporary memory
            yy, xx = np.meshgrid(ys[r0:r0 + 256], xs, indexing="ij")
            band = camera.normalised(np.column_stack([xx.ravel(), yy.ravel()]))
            self.norm[r0:r0 + len(yy)] = band.reshape(len(yy), len(xs), 2)

    def window(self, box: Box) -> np.ndarray:
        """Normalised coordinates (s (y1-y0), s (x1-x0), 2) of the samples of the pixels in ``box``."""
        x0, y0, x1, y1 = box
        bx, by = self.box[0], self.box[1]
        if x0 < bx or y0 < by or x1 > self.box[2] or y1 > self.box[3]:
            raise ValueError(f"box {box} is outside the rays' box {self.box}")
        s = self.s
        return self.norm[s * (y0 - by):s * (y1 - by), s * (x0 - bx):s * (x1 - bx)]


def ray_homography(R: np.ndarray, t: np.ndarray, plane_to_texture: np.ndarray) -> np.ndarray:
    """3x3 ``M`` taking a normalised ray ``(x, y, 1)`` to texture coordinates ``(a w, b w, w)``.

    A point ``(X, Y, 0)`` of frame F is seen along ``x_cam = R (X, Y, 0) + t = H (X, Y, 1)`` with
    ``H = [r1 r2 t]``; the ray ``(x, y, 1) = x_cam / z`` hence meets the plane at
    ``(X, Y, 1) ~ H^-1 (x, y, 1)``, and the texture pixel is ``A (X, Y, 1)``:
    ``M = [A; 0 0 1] H^-1``. ``w > 0`` where the ray meets the plane in front of the camera.
    """
    R = np.asarray(R, dtype=np.float64)
    H = np.column_stack([R[:, 0], R[:, 1], np.asarray(t, dtype=np.float64).reshape(3)])
    A = np.vstack([np.asarray(plane_to_texture, dtype=np.float64), [0.0, 0.0, 1.0]])
    M = A @ np.linalg.inv(H)
    # (X, Y, 1) / s = H^-1 (x, y, 1) with s = z_cam > 0 in front: keep that sign in w
    return M


def sample_texture(norm: np.ndarray, M: np.ndarray, texture: np.ndarray
                   ) -> tuple[np.ndarray, np.ndarray]:
    """Bilinear texture values seen along rays.

    Parameters
    ----------
    norm : (h, w, 2) float32
        Normalised image coordinates of the rays (:meth:`SampleRays.window`).
    M : (3, 3) ndarray
        :func:`ray_homography`.
    texture : (th, tw) or (th, tw, c) float32
        Pixel centres at integer texture coordinates.

    Returns
    -------
    values : (h, w, c) float32
        Texture values (0 where the ray misses the texture).
    inside : (h, w) bool
        The ray meets the plane in front of the camera, on the texture.
    """
    abw = cv2.transform(norm, M.astype(np.float32))
    w = abw[..., 2]
    front = w > 1e-12
    safe = np.where(front, w, np.float32(1.0))
    a, b = abw[..., 0] / safe, abw[..., 1] / safe
    th, tw = texture.shape[:2]
    inside = front & (a >= -0.5) & (a <= tw - 0.5) & (b >= -0.5) & (b <= th - 0.5)
    a[~inside] = -10.0
    b[~inside] = -10.0
    vals = cv2.remap(texture, a, b, interpolation=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    if vals.ndim == 2:
        vals = vals[..., None]
    vals[~inside] = 0.0
    return vals, inside


def pixel_mean(samples: np.ndarray, supersample: int) -> np.ndarray:
    """Average ``s x s`` blocks of sub-pixel samples (s h, s w, ...) -> (h, w, ...)."""
    s = int(supersample)
    h, w = samples.shape[0] // s, samples.shape[1] // s
    return samples.reshape(h, s, w, s, *samples.shape[2:]).mean(axis=(1, 3))


def render_plane(rays: SampleRays, box: Box, poses: list[tuple[np.ndarray, np.ndarray]],
                 texture: np.ndarray, plane_to_texture: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The textured plane over the pixels of ``box``, averaged over several poses (motion blur).

    With fewer poses than ``s^2`` sub-pixel samples every pose is rendered at all ``s x s``
    samples; with more, pose ``p`` is rendered at sample ``p mod s^2`` only (stratified over
    space and time: each pixel still averages ``len(poses)`` samples, at ``s^2`` phases).

    Parameters
    ----------
    rays : SampleRays
    box : (x0, y0, x1, y1)
        Pixels to render.
    poses : list of (R (3, 3), t (3,))
        Plane frame -> camera at each sub-frame sample (``x_cam = R x_F + t``).
    texture : (th, tw) or (th, tw, c) float32
    plane_to_texture : (2, 3) ndarray
        Affine map from plane metres ``(X, Y, 1)`` to texture pixel coordinates.

    Returns
    -------
    premultiplied : (h, w, c) float32
        Mean over samples and poses of the texture value (0 where a sample misses the texture).
    coverage : (h, w) float32
        Fraction of samples on the texture; composite as ``premultiplied + (1 - coverage) * bg``.
    """
    s = rays.s
    norm = rays.window(box)
    stratified = len(poses) >= s * s
    acc = cov = None
    for p, (R, t) in enumerate(poses):
        view = norm[(p // s) % s::s, p % s::s] if stratified else norm
        vals, inside = sample_texture(np.ascontiguousarray(view), ray_homography(R, t, plane_to_texture),
                                      texture)
        if not stratified:
            vals, inside = pixel_mean(vals, s), pixel_mean(inside.astype(np.float32), s)
        acc = vals if acc is None else acc + vals
        cov = inside.astype(np.float32) if cov is None else cov + inside
    n = float(len(poses))
    return acc / n, cov / n


def box_of(uv: np.ndarray, image_size: tuple[int, int], *, pad: int = 2) -> Box | None:
    """Pixel box (x0, y0, x1, y1) around image points ``uv`` (n, 2), clipped; None if outside."""
    uv = np.asarray(uv, dtype=np.float64).reshape(-1, 2)
    uv = uv[np.all(np.isfinite(uv), axis=1)]
    if not len(uv):
        return None
    w, h = image_size
    x0 = max(int(np.floor(uv[:, 0].min())) - pad, 0)
    y0 = max(int(np.floor(uv[:, 1].min())) - pad, 0)
    x1 = min(int(np.ceil(uv[:, 0].max())) + pad + 1, w)
    y1 = min(int(np.ceil(uv[:, 1].max())) + pad + 1, h)
    return (x0, y0, x1, y1) if x1 > x0 and y1 > y0 else None


def outline_points(extent: tuple[float, float, float, float], n: int = 16) -> np.ndarray:
    """Points (4 n, 3) along the rectangle ``extent = (x0, y0, x1, y1)`` on ``z = 0``, m."""
    x0, y0, x1, y1 = extent
    s = np.linspace(0.0, 1.0, n, endpoint=False)
    xs = np.concatenate([x0 + (x1 - x0) * s, np.full(n, x1), x1 - (x1 - x0) * s, np.full(n, x0)])
    ys = np.concatenate([np.full(n, y0), y0 + (y1 - y0) * s, np.full(n, y1), y1 - (y1 - y0) * s])
    return np.column_stack([xs, ys, np.zeros(4 * n)])
