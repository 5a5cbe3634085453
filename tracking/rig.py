"""Camera rigs and the rig JSON file (OpenCV conventions, see ``DESIGN.md``).

::

    {"cameras": [{"name": "cam0", "image_size": [1920, 1080],
      "K": [[fx, 0, cx], [0, fy, cy], [0, 0, 1]], "dist": [k1, k2, p1, p2, k3],
      "R": [[...], [...], [...]], "t": [tx, ty, tz],
      "fps": 120.0, "exposure": 0.002, "time_offset": 0.0, "video": "cam0.mp4"}]}

``video`` is relative to the rig file; ``exposure``, ``time_offset`` and ``video`` optional.
``rig_error_px`` (optional, default 0) is the calibration's stated 1-sigma error of the
camera's projection, px per image coordinate (written by ``calibrate pose``); ``track`` takes
:func:`stated_rig_error` of it as the least rig error in sigma.

:func:`check_rig` looks for rigs that cannot be right before anything is tracked.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from dynamics.userwarnings import warning

from .camera import Camera

#: camera centres closer than this (m) are "at the same place"
MIN_BASELINE_M = 1e-3
#: depths (m) along each camera's rays searched for a point another camera sees
_OVERLAP_DEPTHS = np.geomspace(0.3, 300.0, 40)


@dataclass(frozen=True)
class Rig:
    """One or more calibrated cameras.

    ``base_dir`` is the folder the rig file was read from (videos are relative to it).
    """

    cameras: tuple[Camera, ...]
    base_dir: Path | None = None

    def __post_init__(self) -> None:
        cams = tuple(self.cameras)
        if not cams:
            raise ValueError("a rig needs at least one camera")
        names = [c.name for c in cams]
        dup = sorted({n for n in names if names.count(n) > 1})
        if dup:
            raise ValueError(f"rig camera names must be unique; repeated: {', '.join(dup)}")
        object.__setattr__(self, "cameras", cams)

    def __len__(self) -> int:
        return len(self.cameras)

    def __iter__(self):
        return iter(self.cameras)

    def __getitem__(self, key: int | str) -> Camera:
        if isinstance(key, str):
            for c in self.cameras:
                if c.name == key:
                    return c
            raise KeyError(f"no camera named {key!r} in the rig ({', '.join(self.names)})")
        return self.cameras[key]

    @property
    def names(self) -> list[str]:
        return [c.name for c in self.cameras]

    def video_path(self, camera: Camera | str) -> Path | None:
        """Absolute path of a camera's video, resolved against the rig's folder."""
        cam = self[camera] if isinstance(camera, str) else camera
        if cam.video is None:
            return None
        p = Path(cam.video)
        return p if p.is_absolute() or self.base_dir is None else self.base_dir / p

    @property
    def stated_rig_error(self) -> float:
        """The rig error its cameras' calibrations state, px per camera coordinate: the RMS of
        every camera's ``rig_error_px`` (0 where absent).

        The tracker's rig error model has one ``sigma_rig`` for every camera coordinate; the
        RMS over the cameras keeps the sum of their variances, which is what a triangulated
        point's error adds up (for cameras that see it alike).
        """
        return float(np.sqrt(np.mean([c.rig_error_px**2 for c in self.cameras])))

    def to_dict(self) -> dict[str, Any]:
        return {"cameras": [c.to_dict() for c in self.cameras]}

    @classmethod
    def from_dict(cls, d: Any, *, base_dir: Path | None = None) -> Rig:
        if not isinstance(d, dict) or "cameras" not in d:
            raise ValueError('rig must be a JSON object with a "cameras" list')
        unknown = sorted(set(d) - {"cameras"})
        if unknown:
            raise ValueError(f"rig: unknown top-level field(s) {', '.join(unknown)}")
        if not isinstance(d["cameras"], list):
            raise ValueError('rig: "cameras" must be a list')
        return cls(tuple(Camera.from_dict(c) for c in d["cameras"]), base_dir=base_dir)


def load_rig(path: str | os.PathLike) -> Rig:
    """Read and validate a rig JSON file; errors are ``ValueError`` naming the problem."""
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"rig file {path} does not exist")
    try:
        data = json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise ValueError(f"rig file {path} is not valid JSON: {exc}") from None
    try:
        return Rig.from_dict(data, base_dir=path.resolve().parent)
    except ValueError as exc:
        raise ValueError(f"rig file {path}: {exc}") from None


def save_rig(rig: Rig, path: str | os.PathLike) -> None:
    """Write a rig JSON file (pretty-printed)."""
    Path(path).write_text(json.dumps(rig.to_dict(), indent=2) + "\n")


def distortion_fold_px(camera: Camera) -> float:
    """Distance from the principal point (px, along x) at which the radial distortion folds
    over, or inf if it never does.

    The distorted radius of a ray at normalised radius ``r`` is ``r (1 + k1 r^2 + k2 r^4 +
    k3 r^6)``; it stops growing where ``1 + 3 k1 r^2 + 5 k2 r^4 + 7 k3 r^6 = 0``. Beyond that
    radius two rays image to one pixel and :meth:`Camera.normalised` gives one of them (tangential
    terms are left out: they are small where a calibration is sane).
    """
    k1, k2, _, _, k3 = (float(v) for v in camera.dist)
    roots = np.roots([7 * k3, 5 * k2, 3 * k1, 1.0]) if (k1 or k2 or k3) else np.empty(0)
    s = [float(z.real) for z in np.atleast_1d(roots) if abs(z.imag) < 1e-12 and z.real > 0]
    if not s:
        return float("inf")
    r = np.sqrt(min(s))
    return float(r * (1 + k1 * r**2 + k2 * r**4 + k3 * r**6) * camera.K[0, 0])


def _corner_px(camera: Camera) -> float:
    """Largest distance (px, in x-focal units) from the principal point to an image corner."""
    K = camera.K
    du = np.array([0.0, camera.width - 1.0]) - K[0, 2]
    dv = (np.array([0.0, camera.height - 1.0]) - K[1, 2]) * K[0, 0] / K[1, 1]
    return float(np.sqrt(np.max(du**2) + np.max(dv**2)))


def _sees_common_point(a: Camera, b: Camera) -> bool:
    """True if some point in front of ``a`` within its image (a grid of pixels, 0.3-300 m deep)
    is in front of ``b`` and within its image."""
    uu, vv = np.meshgrid(np.linspace(0, a.width - 1, 9), np.linspace(0, a.height - 1, 9))
    rays = a.rays(np.column_stack([uu.ravel(), vv.ravel()]))
    pts = (a.center + rays[:, None, :] * _OVERLAP_DEPTHS[None, :, None]).reshape(-1, 3)
    uv = b.project(pts)
    ok = np.isfinite(uv).all(axis=1)
    return bool(np.any(b.in_view(uv[ok])))


def check_rig(rig: Rig) -> list[dict]:
    """Sanity of a rig before tracking with it.

    Raises ValueError (one line saying what to fix) where tracking cannot work: two cameras at
    the same place (no baseline to triangulate over), or two cameras that see no common point
    (one faces away from the other's view, as a camera-to-world pose given for the
    world-to-camera ``R, t`` does). Returns warnings (:func:`dynamics.userwarnings.warning`) for what
    is doubtful: a principal point outside the image (K for another resolution), a distortion
    that folds over inside the image (:func:`distortion_fold_px`), a camera below the ground.
    """
    cams = list(rig)
    for i, a in enumerate(cams):
        for b in cams[i + 1:]:
            base = float(np.linalg.norm(a.center - b.center))
            if base < MIN_BASELINE_M:
                raise ValueError(
                    f"rig cameras {a.name} and {b.name} are at the same place (baseline {base:.4f} m), "
                    "so nothing can be triangulated: check their t (world to camera, x_cam = R x_world "
                    "+ t; the centre is -R^T t)")
            if not (_sees_common_point(a, b) or _sees_common_point(b, a)):
                raise ValueError(
                    f"rig cameras {a.name} and {b.name} see no common point within 300 m: one faces "
                    "away; check R and t (world to camera, x_cam = R x_world + t, not camera to world)")
    out = []
    for c in cams:
        cx, cy = c.K[0, 2], c.K[1, 2]
        if not (0 <= cx <= c.width - 1 and 0 <= cy <= c.height - 1):
            out.append(warning(
                "rig_principal_point",
                f"camera {c.name}'s principal point ({cx:.0f}, {cy:.0f}) px lies outside its "
                f"{c.width}x{c.height} image: K may belong to another resolution; check K and image_size",
                camera=c.name, cx=cx, cy=cy))
        fold, corner = distortion_fold_px(c), _corner_px(c)
        if fold < corner:
            out.append(warning(
                "rig_distortion_fold",
                f"camera {c.name}'s distortion (k1 k2 k3 = {c.dist[0]:.3g} {c.dist[1]:.3g} "
                f"{c.dist[4]:.3g}) folds over {fold:.0f} px from the principal point, inside the "
                f"image (corners at {corner:.0f} px): beyond it pixels have no unique ray and "
                "detections there are wrong; check the calibration",
                camera=c.name, fold_px=fold, corner_px=corner))
        if c.center[2] < 0:
            out.append(warning(
                "rig_below_ground",
                f"camera {c.name} is {-c.center[2]:.2f} m below the ground (world z up, ground "
                "z = 0): check its R and t (world to camera) and the world frame",
                camera=c.name, z_m=float(c.center[2])))
    return out
