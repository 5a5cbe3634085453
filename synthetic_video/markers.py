"""Surveyed field markers: flat ground targets at known points, painted into the rendered scene.

A marker is a square plate lying on the ground (z = 0), split into four black and white
quadrants (an aerial-survey target); its surveyed point is the plate's centre, where the
quadrants meet -- a saddle corner that :func:`tracking.calibrate.refine_points` finds to a
fraction of a pixel. Markers are static, so they are painted once into each camera's
background (anti-aliased, exact lens geometry: :mod:`synthetic_video.planar`).

``markers.csv`` (written by :func:`synthetic_video.render_throw` with ``markers=``) has one row
per marker and camera that sees it: ``camera,u,v,X,Y,Z,marker`` -- the true pixel of the
centre (distorted, OpenCV convention) and its field coordinates, m; it is a valid ``points.csv``
for ``calibrate pose``.
"""

from __future__ import annotations

import csv
import math
import os
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from tracking.camera import Camera

from .planar import SampleRays, box_of, outline_points, render_plane

MARKER_COLUMNS = ("camera", "u", "v", "X", "Y", "Z", "marker")
_DARK_RGB = (28.0, 28.0, 30.0)
_LIGHT_RGB = (232.0, 232.0, 226.0)


@dataclass(frozen=True)
class FieldMarker:
    """A flat target on the ground.

    Parameters
    ----------
    name : str
    x, y : float
        Surveyed centre on the ground (z = 0), m, field frame.
    size : float
        Side of the square plate, m.
    yaw : float
        Rotation of the plate about z from the x axis, degrees.
    """

    name: str
    x: float
    y: float
    size: float = 0.8
    yaw: float = 0.0

    @property
    def point(self) -> np.ndarray:
        """The surveyed point (3,), m."""
        return np.array([self.x, self.y, 0.0])


#: Markers around the standard rigs' flight area (x 0-14 m downrange, y about -0.85 m): each of
#: the stereo cameras sees at least six, the single camera all of them, spread in depth.
DEFAULT_MARKERS: tuple[FieldMarker, ...] = (
    FieldMarker("m0", 0.0, 1.5, yaw=10.0),
    FieldMarker("m1", 3.0, -3.0, yaw=-15.0),
    FieldMarker("m2", 6.0, 2.0, yaw=30.0),
    FieldMarker("m3", 8.0, -4.5, yaw=5.0),
    FieldMarker("m4", 11.0, 1.0, yaw=-25.0),
    FieldMarker("m5", 14.0, -2.5, yaw=20.0),
    FieldMarker("m6", 4.5, -7.0, yaw=-5.0),
    FieldMarker("m7", 10.0, -7.5, yaw=15.0),
)


def marker_texture(pixels: int = 64) -> tuple[np.ndarray, np.ndarray]:
    """The plate's RGB texture (2p, 2p, 3) float32 and its map from plate metres (unit side) to pixels.

    Quadrants: dark where ``x * y > 0`` in the plate's own axes, light elsewhere. The affine map
    takes plate coordinates in units of the plate side, ``(x, y, 1)`` with ``|x|, |y| <= 1/2``,
    to texture pixels (centres at integers).
    """
    p = int(pixels)
    q = np.zeros((2 * p, 2 * p, 3), dtype=np.float32)
    q[:] = _LIGHT_RGB
    q[:p, :p] = _DARK_RGB
    q[p:, p:] = _DARK_RGB
    scale = 2.0 * p
    return q, np.array([[scale, 0.0, p - 0.5], [0.0, scale, p - 0.5]])


def _plane_to_texture(marker: FieldMarker, unit_map: np.ndarray) -> np.ndarray:
    """Affine (2, 3) from field ``(X, Y, 1)`` to the marker's texture pixels."""
    c, s = math.cos(math.radians(marker.yaw)), math.sin(math.radians(marker.yaw))
    # plate coordinates (units of the side): rotate by -yaw about the centre, divide by the size
    to_plate = np.array([[c, s, -(c * marker.x + s * marker.y)],
                         [-s, c, -(-s * marker.x + c * marker.y)]]) / marker.size
    return unit_map[:, :2] @ to_plate + np.column_stack([np.zeros(2), np.zeros(2), unit_map[:, 2]])


def paint_markers(image: np.ndarray, camera: Camera, markers: Sequence[FieldMarker], *,
                  supersample: int = 4) -> None:
    """Paint ``markers`` into ``image`` (H, W, 3) uint8 RGB seen by ``camera``, in place."""
    texture, unit_map = marker_texture()
    for m in markers:
        half = 0.5 * m.size * math.sqrt(2.0)
        ring = outline_points((m.x - half, m.y - half, m.x + half, m.y + half), n=8)
        uv = camera.project(ring)
        if not np.all(np.isfinite(uv)):
            continue  # partly behind the camera: not drawn
        box = box_of(uv, camera.image_size, pad=2)
        if box is None:
            continue
        rays = SampleRays(camera, supersample=supersample, box=box)
        pre, cov = render_plane(rays, box, [(camera.R, camera.t)], texture, _plane_to_texture(m, unit_map))
        x0, y0, x1, y1 = box
        patch = image[y0:y1, x0:x1].astype(np.float32)
        image[y0:y1, x0:x1] = np.clip(pre + (1.0 - cov)[..., None] * patch + 0.5, 0, 255).astype(np.uint8)


def marker_rows(camera: Camera, markers: Sequence[FieldMarker], *, margin: float = 8.0) -> list[list]:
    """Rows of ``markers.csv`` for the markers ``camera`` sees (centre inside the image by ``margin`` px)."""
    if not markers:
        return []
    pts = np.array([m.point for m in markers])
    uv = camera.project(pts)
    ok = np.all(np.isfinite(uv), axis=1) & camera.in_view(np.nan_to_num(uv, nan=-1e9), margin=margin)
    return [[camera.name, f"{u:.6f}", f"{v:.6f}", f"{m.x:.6f}", f"{m.y:.6f}", "0", m.name]
            for m, (u, v), k in zip(markers, uv, ok, strict=True) if k]


def write_markers_csv(path: str | os.PathLike, cameras: Sequence[Camera],
                      markers: Sequence[FieldMarker]) -> None:
    """Write ``markers.csv`` (columns :data:`MARKER_COLUMNS`) for every camera."""
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(MARKER_COLUMNS)
        for cam in cameras:
            w.writerows(marker_rows(cam, markers))
