"""Standard camera rigs that frame the default throw (:data:`dynamics.REFERENCE_THROW`).

The reference throw flies from (0, 0, 1) m to about (14, -1.7, 0) m and lands at t ~ 2.16 s,
with heights 0-1.5 m (the rigs leave room up to ~3 m). World frame: z up, ground z = 0,
x downrange, y to the left. Cameras stand on the left (+y) sideline at eye height, about
10 m from the flight line.
"""

from __future__ import annotations

import numpy as np

from tracking.camera import Camera
from tracking.rig import Rig

#: Names accepted by :func:`standard_rig`.
RIG_NAMES: tuple[str, ...] = ("single", "stereo")

#: Default shutter time, s (a bright day; shortened to 1/fps at high frame rates).
DEFAULT_EXPOSURE = 0.002
_HEIGHT = 3.0  # camera height above the ground, m (on a stand: it sees the disc from above)
_LINE_Y = -0.85  # y of the flight's middle, m


def _resolution(resolution: tuple[int, int]) -> tuple[int, int]:
    try:
        w, h = (int(v) for v in resolution)
    except (TypeError, ValueError):
        raise ValueError(f"resolution must be (width, height) in pixels, got {resolution!r}") from None
    if w < 16 or h < 16 or w % 2 or h % 2:
        raise ValueError(f"resolution must be even and >= 16 px per side (H.264 yuv420p), got {w}x{h}")
    return w, h


def _height(height: float) -> float:
    h = float(height)
    if not (np.isfinite(h) and 0.1 <= h <= 50.0):
        raise ValueError(f"camera height must be in [0.1, 50] m, got {height}")
    return h


def _exposure(exposure: float | None, fps: float) -> float:
    fps = float(fps)
    if not fps > 0:
        raise ValueError(f"fps must be > 0, got {fps}")
    return min(DEFAULT_EXPOSURE, 1.0 / fps) if exposure is None else float(exposure)


def single_rig(
    *,
    fps: float = 120.0,
    resolution: tuple[int, int] = (1920, 1080),
    exposure: float | None = None,
    time_offset: float = 0.0,
    height: float = _HEIGHT,
) -> Rig:
    """One sideline camera ``cam0`` 10 m from the flight's middle, seeing the whole flight.

    Parameters
    ----------
    fps : float
        Frame rate, frames/s (> 0).
    resolution : (int, int)
        Image width, height in pixels (even).
    exposure : float, optional
        Shutter time per frame, s (<= 1/fps); default ``min(0.002, 1/fps)``.
    time_offset : float
        Flight time of frame 0, s.
    height : float
        Camera height above the ground, m (default 3, on a stand: the disc is seen against
        the grass; at ~1.2 m, a phone on a tripod, it crosses the horizon into the sky). At 3 m
        the reference throw's disc is 1-5 deg open to it, at 7 m 16-25 deg, at 12 m 32-41 deg.

    Returns
    -------
    Rig
        Camera at (7, 9.15, ``height``) m looking at (7, -0.85, 0.9) m with an 80 deg horizontal
        field of view (range ~10 m; the disc is ~1/40 of the image width at 1920 px).
    """
    size = _resolution(resolution)
    cam = Camera.look_at(
        "cam0", position=(7.0, _LINE_Y + 10.0, _height(height)), target=(7.0, _LINE_Y, 0.9),
        hfov_deg=80.0, image_size=size, fps=fps, exposure=_exposure(exposure, fps),
        time_offset=time_offset,
    )
    return Rig((cam,))


def stereo_rig(
    *,
    fps: float = 120.0,
    resolution: tuple[int, int] = (1920, 1080),
    exposure: float | None = None,
    time_offset: float = 0.0,
    height: float = _HEIGHT,
) -> Rig:
    """Two sideline cameras ``cam0`` (near the thrower) and ``cam1`` (near the landing point).

    The cameras stand 14 m apart on the +y sideline ~8.9 m off the flight line, so their lines
    of sight to the middle of the flight meet at ~75 deg (good triangulation); each sees
    the whole flight at 9-17 m range. Parameters as in :func:`single_rig` (the reference
    throw's disc is 12-17 deg open to cam0 and 5-7 deg to cam1 at the default height 3 m,
    31-38 / 7-13 deg at 7 m, 45-54 / 22-30 deg at 12 m).

    Returns
    -------
    Rig
        ``cam0`` at (0, 8, ``height``) m and ``cam1`` at (14, 8, ``height``) m, 75 deg
        horizontal FOV.
    """
    size = _resolution(resolution)
    exposure = _exposure(exposure, fps)
    z = _height(height)
    cams = []
    for name, x, aim in (("cam0", 0.0, 4.5), ("cam1", 14.0, 9.5)):
        cams.append(Camera.look_at(
            name, position=(x, 8.0, z), target=(aim, _LINE_Y, 0.9), hfov_deg=75.0,
            image_size=size, fps=fps, exposure=exposure, time_offset=time_offset,
        ))
    return Rig(tuple(cams))


def standard_rig(
    name: str,
    *,
    fps: float = 120.0,
    resolution: tuple[int, int] = (1920, 1080),
    exposure: float | None = None,
    time_offset: float = 0.0,
    height: float = _HEIGHT,
) -> Rig:
    """A standard rig by name: ``"single"`` (:func:`single_rig`) or ``"stereo"`` (:func:`stereo_rig`).

    Raises
    ------
    ValueError
        For an unknown name (the message lists the known names).
    """
    builders = {"single": single_rig, "stereo": stereo_rig}
    if name not in builders:
        raise ValueError(f"unknown rig {name!r}; standard rigs are: {', '.join(RIG_NAMES)} "
                         "(or give a rig JSON file)")
    return builders[name](fps=fps, resolution=resolution, exposure=exposure, time_offset=time_offset,
                          height=height)


def rig_angle_deg(rig: Rig, point: np.ndarray | tuple[float, float, float]) -> float:
    """Largest angle between two cameras' lines of sight to ``point`` (world, m), degrees."""
    p = np.asarray(point, dtype=np.float64)
    dirs = [(c.center - p) / np.linalg.norm(c.center - p) for c in rig]
    best = 0.0
    for i in range(len(dirs)):
        for j in range(i + 1, len(dirs)):
            best = max(best, float(np.degrees(np.arccos(np.clip(dirs[i] @ dirs[j], -1, 1)))))
    return best
