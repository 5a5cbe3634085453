"""A camera's pose in the field frame from four or more surveyed points seen in one frame.

Field frame: x downrange, y to the left, z up, ground z = 0, metres (the world frame of the rig).
``points.csv`` has one row per point and camera: ``camera,u,v,X,Y,Z`` -- the point's pixel in that
camera's image (distorted, OpenCV convention: pixel centres at integers, u right, v down) and
its surveyed field coordinates, m. Cones' tips, line corners or flat targets all do; with a frame
of the video the clicked pixels can be refined to the nearest saddle corner
(:func:`refine_points`). A ChArUco board lying on the ground gives such points too
(:func:`board_on_ground`).

:func:`solve_pose` runs :func:`cv2.solvePnPGeneric` (SQPnP; for coplanar points also IPPE, with
six or more also EPnP), refines every candidate by Levenberg-Marquardt
(:func:`cv2.solvePnPRefineLM`) and keeps the one with the smallest residual that puts every
point in front of the camera; the pose's covariance is ``sigma^2 (J^T J)^-1`` over the 6 pose
parameters, with ``sigma`` the larger of the residuals' RMS (``2n - 6`` degrees of freedom) and
``min_sigma_px`` (with four points the residuals alone say little).
"""

from __future__ import annotations

import csv
import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from ..camera import Camera

POINT_COLUMNS = ("camera", "u", "v", "X", "Y", "Z")
MIN_POINTS = 4


@dataclass(frozen=True)
class PointSet:
    """Surveyed points seen by one camera: pixels ``uv`` (n, 2) and field coordinates ``xyz`` (n, 3), m."""

    camera: str
    uv: np.ndarray
    xyz: np.ndarray
    lines: tuple[int, ...] = ()


def read_points(path: str | os.PathLike) -> dict[str, PointSet]:
    """Read ``points.csv`` (columns :data:`POINT_COLUMNS`); returns the points per camera name."""
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"points file {path} does not exist")
    try:
        with path.open(newline="") as fh:
            reader = csv.DictReader(fh)
            cols = [c.strip() for c in (reader.fieldnames or [])]
            missing = [c for c in POINT_COLUMNS if c not in cols]
            if missing:
                raise ValueError(f"{path}: missing column(s) {', '.join(missing)} "
                                 f"(need {','.join(POINT_COLUMNS)})")
            rows: dict[str, list[tuple[int, list[float]]]] = {}
            for n, raw in enumerate(reader, start=2):
                row = {k.strip(): (v or "").strip() for k, v in raw.items() if k is not None}
                if not any(row.values()):
                    continue
                try:
                    vals = [float(row[c]) for c in POINT_COLUMNS[1:]]
                except ValueError:
                    raise ValueError(f"{path} line {n}: u,v,X,Y,Z must be numbers") from None
                if not all(math.isfinite(v) for v in vals):
                    raise ValueError(f"{path} line {n}: u,v,X,Y,Z must be finite")
                if not row["camera"]:
                    raise ValueError(f"{path} line {n}: empty camera name")
                rows.setdefault(row["camera"], []).append((n, vals))
    except UnicodeDecodeError:
        raise ValueError(f"points file {path} is not a text CSV") from None
    if not rows:
        raise ValueError(f"{path} contains no points")
    return {cam: PointSet(cam, np.array([v[:2] for _, v in r]), np.array([v[2:] for _, v in r]),
                          tuple(n for n, _ in r)) for cam, r in rows.items()}


def board_on_ground(board: Any, ids: np.ndarray, uv: np.ndarray, *, camera: str, origin: Any,
                    yaw_deg: float = 0.0) -> PointSet:
    """Detected corners of a board lying face up on the ground as surveyed points.

    The board's origin (its frame's ``(0, 0)``, see :mod:`tracking.calibrate.boards`) is at
    ``origin`` (field, m) and its x axis points ``yaw_deg`` from the field's x towards y; face up,
    its z axis (into the print) points down, so its y axis is ``(sin yaw, -cos yaw, 0)``.
    """
    c, s = np.cos(np.radians(yaw_deg)), np.sin(np.radians(yaw_deg))
    axes = np.array([[c, s, 0.0], [s, -c, 0.0]])
    xyz = np.asarray(origin, dtype=np.float64).reshape(1, 3) + board.corners[ids, :2] @ axes
    return PointSet(camera, np.asarray(uv, dtype=np.float64), xyz)


def check_points(points: PointSet) -> None:
    """Refuse fewer than 4 points, repeated points, or points on one line (in the field or image)."""
    n = len(points.xyz)
    where = f"camera {points.camera!r}"
    if n < MIN_POINTS:
        raise ValueError(f"{where}: {n} point(s) given; a pose needs at least {MIN_POINTS} surveyed "
                         "points (not all on one line)")
    for what, pts, scale in (("field", points.xyz, 1.0), ("image", points.uv, 1.0)):
        c = pts - pts.mean(axis=0)
        sv = np.linalg.svd(c, compute_uv=False)
        if sv[0] < 1e-9 * scale:
            raise ValueError(f"{where}: all points coincide in the {what}")
        if sv[1] < 1e-3 * sv[0]:
            raise ValueError(f"{where}: the points lie on one line in the {what}; survey points "
                             "spread over the ground (not all on one line)")
    d = np.linalg.norm(points.xyz[:, None] - points.xyz[None], axis=2) + np.eye(n)
    if np.any(d < 1e-6):
        i, j = np.argwhere(d < 1e-6)[0]
        raise ValueError(f"{where}: points on lines {points.lines[i] if points.lines else i} and "
                         f"{points.lines[j] if points.lines else j} have the same field coordinates")


def refine_points(gray: np.ndarray, uv: np.ndarray, *, search: int = 4, sigma: float = 0.8
                  ) -> tuple[np.ndarray, np.ndarray]:
    """Move clicked pixels onto the nearest saddle corner (where dark and light quadrants meet).

    The image is smoothed by a Gaussian of ``sigma`` px. Within ``search`` px of each click the
    pixel with the most negative Hessian determinant (the strongest saddle) is taken, then the
    saddle point of a quadratic fitted to the smoothed image over 5 x 5 px around it (Newton
    steps until the step is < 0.001 px). Flat, tilted targets seen only a few pixels high are
    handled (the fit needs ~2 px of each quadrant); the result does not depend on where inside
    the search window the click fell.

    Parameters
    ----------
    gray : (H, W) uint8
        The frame.
    uv : (n, 2)
        Clicked pixels (OpenCV convention).
    search : int
        Search radius around each click, px.
    sigma : float
        Smoothing, px.

    Returns
    -------
    refined : (n, 2)
        Refined pixels (the click where refinement failed).
    ok : (n,) bool
        A saddle was found within ``search + 2`` px of the click.
    """
    uv = np.asarray(uv, dtype=np.float64).reshape(-1, 2)
    g = cv2.GaussianBlur(gray.astype(np.float32), (0, 0), float(sigma))
    # second derivatives (central differences): det H < 0 at a saddle
    gxx = cv2.Sobel(g, cv2.CV_32F, 2, 0, ksize=3) / 4
    gyy = cv2.Sobel(g, cv2.CV_32F, 0, 2, ksize=3) / 4
    gxy = cv2.Sobel(g, cv2.CV_32F, 1, 1, ksize=3) / 4
    det = gxx * gyy - gxy * gxy
    h, w = g.shape
    half = 2
    yy, xx = np.mgrid[-half:half + 1, -half:half + 1].astype(np.float64)
    x, y = xx.ravel(), yy.ravel()
    design = np.column_stack([x * x, x * y, y * y, x, y, np.ones(x.size)])
    out = uv.copy()
    ok = np.zeros(len(uv), dtype=bool)
    for k, (u, v) in enumerate(uv):
        iu, iv = int(round(u)), int(round(v))
        lo_u, lo_v = max(iu - search, half + 1), max(iv - search, half + 1)
        hi_u, hi_v = min(iu + search + 1, w - half - 1), min(iv + search + 1, h - half - 1)
        if hi_u <= lo_u or hi_v <= lo_v:
            continue
        win = det[lo_v:hi_v, lo_u:hi_u]
        j, i = np.unravel_index(int(np.argmin(win)), win.shape)
        if win[j, i] >= 0:
            continue
        p = np.array([lo_u + i, lo_v + j], dtype=np.float64)
        good = False
        for _ in range(10):
            z = cv2.remap(g, (p[0] + xx).astype(np.float32), (p[1] + yy).astype(np.float32),
                          cv2.INTER_LINEAR).ravel()
            a, b, c, d, e, _ = np.linalg.lstsq(design, z, rcond=None)[0]
            hess = np.array([[2 * a, b], [b, 2 * c]])
            if np.linalg.det(hess) >= 0:  # not a saddle
                good = False
                break
            step = np.linalg.solve(hess, -np.array([d, e]))
            n = float(np.linalg.norm(step))
            p = p + (step if n <= half else step * half / n)
            good = True
            if n < 1e-3:
                break
        if good and np.linalg.norm(p - uv[k]) <= search + half:
            out[k], ok[k] = p, True
    return out, ok


@dataclass(frozen=True)
class PoseResult:
    """Outcome of :func:`solve_pose`.

    Attributes
    ----------
    camera : Camera
        The camera with ``R``, ``t`` (field -> camera).
    residuals : (n, 2) ndarray
        Given minus reprojected pixels, px.
    rms_px : float
    covariance : (6, 6) ndarray
        Of ``(rvec, t)`` (rad, m).
    std_rotation_deg : float
        RMS rotation error, degrees (``sqrt(trace)`` of the rvec block).
    std_centre_m : (3,) ndarray
        Standard deviation of the camera centre ``C = -R^T t`` in the field frame, m.
    points : PointSet
    """

    camera: Camera
    residuals: np.ndarray
    rms_px: float
    covariance: np.ndarray
    std_rotation_deg: float
    std_centre_m: np.ndarray
    points: PointSet


def _reproj(camera: Camera, xyz: np.ndarray, rvec: np.ndarray, tvec: np.ndarray) -> np.ndarray:
    uv, _ = cv2.projectPoints(xyz, rvec, tvec, camera.K, camera.dist)
    return uv.reshape(-1, 2)


def solve_pose(camera: Camera, points: PointSet, *, min_sigma_px: float = 0.1) -> PoseResult:
    """Pose of ``camera`` (its ``K``, ``dist``) from surveyed points (see the module docstring).

    Raises
    ------
    ValueError
        Fewer than 4 points, collinear or repeated points, or no pose puts the points in front
        of the camera.
    """
    check_points(points)
    xyz = np.ascontiguousarray(points.xyz, dtype=np.float64)
    uv = np.ascontiguousarray(points.uv, dtype=np.float64)
    sv = np.linalg.svd(xyz - xyz.mean(axis=0), compute_uv=False)
    methods = [cv2.SOLVEPNP_SQPNP] + ([cv2.SOLVEPNP_IPPE] if sv[2] < 1e-6 * sv[0] else [])
    if len(xyz) >= 6:
        methods.append(cv2.SOLVEPNP_EPNP)
    best = None
    for method in methods:
        try:
            n, rvecs, tvecs, _ = cv2.solvePnPGeneric(xyz, uv, camera.K, camera.dist, flags=method)
        except cv2.error:
            continue
        for r, t in zip(rvecs[:n], tvecs[:n], strict=True):
            r, t = cv2.solvePnPRefineLM(xyz, uv, camera.K, camera.dist, r.copy(), t.copy())
            R = cv2.Rodrigues(r)[0]
            if np.any((xyz @ R.T + t.reshape(3))[:, 2] <= 0):
                continue
            err = float(np.sum((_reproj(camera, xyz, r, t) - uv) ** 2))
            if best is None or err < best[0]:
                best = (err, r.reshape(3), t.reshape(3))
    if best is None:
        raise ValueError(f"camera {points.camera!r}: no pose puts the surveyed points in front of the "
                         "camera; check that u,v and X,Y,Z rows match")
    _, rvec, tvec = best
    proj, jac = cv2.projectPoints(xyz, rvec, tvec, camera.K, camera.dist)
    res = uv - proj.reshape(-1, 2)
    J = np.asarray(jac, dtype=np.float64)[:, :6]
    rms = float(np.sqrt(np.mean(np.sum(res**2, axis=1))))
    dof = max(2 * len(xyz) - 6, 1)
    sigma = max(math.sqrt(float(np.sum(res**2)) / dof), float(min_sigma_px))
    cov = sigma**2 * np.linalg.pinv(J.T @ J)
    posed = camera.with_(R=cv2.Rodrigues(rvec)[0], t=tvec)
    # camera centre C(rvec, t) = -R^T t: its Jacobian by central differences
    jc = np.zeros((3, 6))
    p0 = np.concatenate([rvec, tvec])
    for i in range(6):
        h = 1e-7
        up, dn = p0.copy(), p0.copy()
        up[i] += h
        dn[i] -= h
        jc[:, i] = (_centre(up) - _centre(dn)) / (2 * h)
    std_c = np.sqrt(np.maximum(np.diag(jc @ cov @ jc.T), 0.0))
    return PoseResult(camera=posed, residuals=res, rms_px=rms, covariance=cov,
                      std_rotation_deg=float(np.degrees(math.sqrt(max(np.trace(cov[:3, :3]), 0.0)))),
                      std_centre_m=std_c, points=points)


def _centre(p: np.ndarray) -> np.ndarray:
    return -cv2.Rodrigues(p[:3])[0].T @ p[3:]


def rotation_error_deg(R_a: Any, R_b: Any) -> float:
    """Angle of the rotation between two rotation matrices, degrees."""
    d = np.asarray(R_a) @ np.asarray(R_b).T
    return float(np.degrees(np.arccos(np.clip((np.trace(d) - 1) / 2, -1.0, 1.0))))
