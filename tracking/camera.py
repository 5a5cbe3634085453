"""The one camera model of the project: an OpenCV pinhole camera with distortion.

Conventions (OpenCV): world -> camera ``x_cam = R x_world + t``; camera axes x right, y down,
z forward (optical axis); pixels ``u`` right, ``v`` down, origin at the top-left pixel's
corner-centred grid as OpenCV uses it. World frame: z up, ground z = 0 (metres).
Intrinsics ``K`` (3x3, pixels), distortion ``dist = (k1, k2, p1, p2, k3)``.
Projection goes through :func:`cv2.projectPoints`; its inverse (pixels -> rays) through
:func:`cv2.undistortPoints` iterated to convergence (:data:`UNDISTORT_CRITERIA`: OpenCV's default
stops after 5 iterations, which leaves errors of 0.2-3 px in the corners of an image with a phone
lens' distortion, e.g. k1 = -0.3).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Any

import cv2
import numpy as np

#: Termination of the iterative undistortion: at most 100 iterations, or the distorted point
#: reproduced to 1e-9 px.
UNDISTORT_CRITERIA = (cv2.TERM_CRITERIA_COUNT + cv2.TERM_CRITERIA_EPS, 100, 1e-9)


def _matrix(value: Any, shape: tuple[int, ...], what: str) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"{what} must be numeric with shape {shape}") from None
    if arr.shape != shape:
        raise ValueError(f"{what} must have shape {shape}, got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{what} must be finite")
    return arr


@dataclass(frozen=True, eq=False)
class Camera:
    """A calibrated camera.

    Parameters
    ----------
    name : str
        Unique name within a rig (e.g. ``"cam0"``).
    image_size : (int, int)
        Width, height in pixels.
    K : (3, 3) array
        Intrinsic matrix, pixels.
    dist : (5,) array
        OpenCV distortion ``k1 k2 p1 p2 k3``.
    R : (3, 3) array
        World -> camera rotation (orthonormal, det +1).
    t : (3,) array
        World -> camera translation, m (``x_cam = R x_world + t``).
    fps : float
        Nominal frame rate, frames/s (> 0).
    exposure : float
        Shutter-open time per frame, s (0 = instantaneous).
    time_offset : float
        Flight time of frame 0, s (frame k is at ``time_offset + k / fps``).
    video : str or None
        Video file, relative to the rig file.
    """

    name: str
    image_size: tuple[int, int]
    K: np.ndarray
    dist: np.ndarray = field(default_factory=lambda: np.zeros(5))
    R: np.ndarray = field(default_factory=lambda: np.eye(3))
    t: np.ndarray = field(default_factory=lambda: np.zeros(3))
    fps: float = 120.0
    exposure: float = 0.0
    time_offset: float = 0.0
    video: str | None = None

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name:
            raise ValueError("camera name must be a non-empty string")
        where = f"camera {self.name!r}"
        try:
            w, h = (int(v) for v in self.image_size)
        except (TypeError, ValueError):
            raise ValueError(f"{where}: image_size must be [width, height]") from None
        if w <= 0 or h <= 0:
            raise ValueError(f"{where}: image_size must be positive, got {w}x{h}")
        object.__setattr__(self, "image_size", (w, h))
        K = _matrix(self.K, (3, 3), f"{where}: K")
        if K[0, 0] <= 0 or K[1, 1] <= 0 or not np.allclose(K[2], [0, 0, 1]) or K[1, 0] != 0:
            raise ValueError(f"{where}: K must be [[fx,s,cx],[0,fy,cy],[0,0,1]] with fx, fy > 0")
        dist = np.asarray(self.dist, dtype=np.float64).reshape(-1)
        if dist.shape != (5,):
            raise ValueError(f"{where}: dist must have 5 values k1 k2 p1 p2 k3, got {dist.size}")
        R = _matrix(self.R, (3, 3), f"{where}: R")
        if not np.allclose(R @ R.T, np.eye(3), atol=1e-6) or np.linalg.det(R) < 0:
            raise ValueError(f"{where}: R must be a rotation matrix (orthonormal, det +1)")
        t = _matrix(np.asarray(self.t, dtype=np.float64).reshape(-1), (3,), f"{where}: t")
        for attr, v in (("K", K), ("dist", dist), ("R", R), ("t", t)):
            v.setflags(write=False)
            object.__setattr__(self, attr, v)
        fps = float(self.fps)
        if not math.isfinite(fps) or fps <= 0:
            raise ValueError(f"{where}: fps must be > 0, got {self.fps}")
        object.__setattr__(self, "fps", fps)
        exposure = float(self.exposure)
        if not math.isfinite(exposure) or exposure < 0 or exposure > 1.0 / fps:
            raise ValueError(f"{where}: exposure must be in [0, 1/fps] s, got {self.exposure}")
        object.__setattr__(self, "exposure", exposure)
        object.__setattr__(self, "time_offset", float(self.time_offset))

    # ---- geometry -------------------------------------------------------------------------
    @property
    def width(self) -> int:
        return self.image_size[0]

    @property
    def height(self) -> int:
        return self.image_size[1]

    @property
    def center(self) -> np.ndarray:
        """Camera centre in world coordinates, m: ``C = -R^T t``."""
        return -self.R.T @ self.t

    @property
    def rvec(self) -> np.ndarray:
        """Rodrigues vector of ``R`` (OpenCV)."""
        return cv2.Rodrigues(self.R)[0].reshape(3)

    @property
    def projection_matrix(self) -> np.ndarray:
        """3x4 ``P = K [R | t]`` (ignores distortion)."""
        return self.K @ np.column_stack([self.R, self.t])

    def to_camera(self, points: Any) -> np.ndarray:
        """World points (n, 3) -> camera coordinates (n, 3), m."""
        pts = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        return pts @ self.R.T + self.t

    def project(self, points: Any) -> np.ndarray:
        """World points (n, 3), m -> distorted pixel coordinates (n, 2) via cv2.projectPoints.

        Points behind the camera (z_cam <= 0) give ``nan``.
        """
        pts = np.ascontiguousarray(np.asarray(points, dtype=np.float64).reshape(-1, 3))
        if pts.shape[0] == 0:
            return np.empty((0, 2))
        uv, _ = cv2.projectPoints(pts, self.rvec, self.t, self.K, self.dist)
        uv = uv.reshape(-1, 2)
        uv[self.to_camera(pts)[:, 2] <= 0] = np.nan
        return uv

    def undistort_pixels(self, uv: Any) -> np.ndarray:
        """Distorted pixels (n, 2) -> ideal (undistorted) pixels (n, 2) with the same K."""
        pts = np.asarray(uv, dtype=np.float64).reshape(-1, 1, 2)
        if pts.shape[0] == 0:
            return np.empty((0, 2))
        return cv2.undistortPoints(pts, self.K, self.dist, P=self.K,
                                   criteria=UNDISTORT_CRITERIA).reshape(-1, 2)

    def normalised(self, uv: Any) -> np.ndarray:
        """Distorted pixels (n, 2) -> undistorted normalised image coordinates ``(x/z, y/z)`` (n, 2)."""
        pts = np.asarray(uv, dtype=np.float64).reshape(-1, 1, 2)
        if pts.shape[0] == 0:
            return np.empty((0, 2))
        return cv2.undistortPoints(pts, self.K, self.dist, criteria=UNDISTORT_CRITERIA).reshape(-1, 2)

    def rays(self, uv: Any) -> np.ndarray:
        """Unit viewing rays (n, 3) in world coordinates through distorted pixels ``uv``."""
        norm = self.normalised(uv)
        d_cam = np.column_stack([norm, np.ones(len(norm))])
        d = d_cam @ self.R  # R^T d_cam, row-wise
        return d / np.linalg.norm(d, axis=1, keepdims=True)

    def in_view(self, uv: Any, *, margin: float = 0.0) -> np.ndarray:
        """Boolean mask of pixels inside the image (by ``margin`` px)."""
        uv = np.asarray(uv, dtype=np.float64).reshape(-1, 2)
        return ((uv[:, 0] >= margin) & (uv[:, 0] <= self.width - 1 - margin)
                & (uv[:, 1] >= margin) & (uv[:, 1] <= self.height - 1 - margin))

    # ---- time -----------------------------------------------------------------------------
    def frame_times(self, n_frames: int) -> np.ndarray:
        """Flight times of frames 0..n-1 at the nominal rate, s (frame centre = shutter open + exposure/2)."""
        return self.time_offset + np.arange(int(n_frames)) / self.fps

    # ---- construction ---------------------------------------------------------------------
    def with_(self, **changes: Any) -> Camera:
        """A copy with fields changed (validated again)."""
        return replace(self, **changes)

    @classmethod
    def look_at(
        cls,
        name: str,
        *,
        position: Any,
        target: Any,
        hfov_deg: float,
        image_size: tuple[int, int] = (1920, 1080),
        up: Any = (0.0, 0.0, 1.0),
        **kwargs: Any,
    ) -> Camera:
        """A distortion-free camera at ``position`` looking at ``target`` (world, m).

        ``hfov_deg`` is the horizontal field of view in degrees; square pixels, principal point
        at the image centre; ``up`` is the world direction that appears up in the image.
        """
        c = np.asarray(position, dtype=np.float64)
        f = np.asarray(target, dtype=np.float64) - c
        if np.linalg.norm(f) == 0:
            raise ValueError("look_at: position and target coincide")
        if not 0 < hfov_deg < 180:
            raise ValueError(f"look_at: hfov_deg must be in (0, 180), got {hfov_deg}")
        z = f / np.linalg.norm(f)
        x = np.cross(z, np.asarray(up, dtype=np.float64))
        if np.linalg.norm(x) < 1e-9:
            raise ValueError("look_at: viewing direction is parallel to 'up'")
        x /= np.linalg.norm(x)
        y = np.cross(z, x)
        R = np.vstack([x, y, z])
        w, h = int(image_size[0]), int(image_size[1])
        fx = 0.5 * w / math.tan(math.radians(hfov_deg) / 2)
        K = np.array([[fx, 0, (w - 1) / 2], [0, fx, (h - 1) / 2], [0, 0, 1]])
        return cls(name=name, image_size=(w, h), K=K, R=R, t=-R @ c, **kwargs)

    # ---- serialisation (rig-file entry) ---------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        d: dict[str, Any] = {
            "name": self.name, "image_size": list(self.image_size),
            "K": self.K.tolist(), "dist": self.dist.tolist(),
            "R": self.R.tolist(), "t": self.t.tolist(), "fps": self.fps,
            "exposure": self.exposure, "time_offset": self.time_offset,
        }
        if self.video is not None:
            d["video"] = self.video
        return d

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> Camera:
        if not isinstance(d, dict):
            raise ValueError("each camera must be a JSON object")
        name = d.get("name", "<unnamed>")
        required = ("name", "image_size", "K", "dist", "R", "t", "fps")
        missing = [k for k in required if k not in d]
        if missing:
            raise ValueError(f"camera {name!r}: missing field(s) {', '.join(missing)}")
        known = set(required) | {"exposure", "time_offset", "video"}
        unknown = sorted(set(d) - known)
        if unknown:
            raise ValueError(f"camera {name!r}: unknown field(s) {', '.join(unknown)}")
        return cls(
            name=d["name"], image_size=tuple(d["image_size"]), K=d["K"], dist=d["dist"],
            R=d["R"], t=d["t"], fps=d["fps"], exposure=d.get("exposure", 0.0),
            time_offset=d.get("time_offset", 0.0), video=d.get("video"),
        )
