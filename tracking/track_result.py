"""The :class:`Track` result: smoothed 3D track with covariances, raw 3D points, summary."""

from __future__ import annotations

import csv
import json
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

TRACK_HEADER = ("t", "x", "y", "z", "sigma_x", "sigma_y", "sigma_z")
MEASUREMENT_HEADER = ("t", "camera", "frame", "u", "v", "major", "minor", "angle", "size",
                      "X", "Y", "Z", "sigma_X", "sigma_Y", "sigma_Z", "used")


def _sigma(cov: np.ndarray) -> np.ndarray:
    return np.sqrt(np.einsum("kii->ki", cov)) if len(cov) else np.empty((0, 3))


@dataclass
class Track:
    """A tracked flight (world frame, z up, metres, seconds).

    Attributes
    ----------
    t : (n,) array
        Measurement times, s (one per time any camera measured the disc).
    positions, velocities : (n, 3) arrays
        RTS-smoothed position (m) and velocity (m/s).
    cov : (n, 3, 3) array
        Smoothed position covariance, m^2.
    raw_t : (m,) array
        Times of the raw (unsmoothed) 3D measurements, s.
    raw_positions : (m, 3) array
        Raw 3D points (triangulated, or from size with one camera), m.
    raw_cov : (m, 3, 3) array
        Their covariance, propagated from the estimated pixel noise, m^2.
    raw_correlation : dict, optional
        Temporal correlation of the raw points' errors, ``{"fraction": f, "tau_s": tau}``: each
        component of ``raw_cov^-1/2 (raw - true)`` has correlation ``(1 - f) delta + f
        exp(-|dt| / tau)`` between raw times (from the fitted noise model; see
        :meth:`tracking.smoother.NoiseModel.raw_correlation`); None: not known.
    summary : dict
        What ``track.json`` holds (frames read, detections, gaps, noise, reprojection error,
        ``warnings``...).
    """

    t: np.ndarray
    positions: np.ndarray
    velocities: np.ndarray
    cov: np.ndarray
    raw_t: np.ndarray = field(default_factory=lambda: np.empty(0))
    raw_positions: np.ndarray = field(default_factory=lambda: np.empty((0, 3)))
    raw_cov: np.ndarray = field(default_factory=lambda: np.empty((0, 3, 3)))
    raw_correlation: dict[str, float] | None = None
    summary: dict[str, Any] = field(default_factory=dict)

    def __len__(self) -> int:
        return len(self.t)

    @property
    def sigma(self) -> np.ndarray:
        """Empirical 1-sigma of the smoothed positions, ``sqrt(diag(cov))`` (n, 3), m."""
        return _sigma(self.cov)

    @property
    def warnings(self) -> list[dict[str, Any]]:
        """The summary's warnings (``track.json``'s ``warnings``: ``{"code", "message", ...}``
        each, :func:`dynamics.userwarnings.warning`); empty if none."""
        return list(self.summary.get("warnings") or [])

    @property
    def raw_sigma(self) -> np.ndarray:
        """1-sigma of the raw 3D points (m, 3), m."""
        return _sigma(self.raw_cov)

    @classmethod
    def empty(cls, summary: dict) -> Track:
        """A track with no samples (the disc was not found, or only pixels were tracked)."""
        return cls(t=np.empty(0), positions=np.empty((0, 3)), velocities=np.empty((0, 3)),
                   cov=np.empty((0, 3, 3)), summary=summary)

    def to_csv(self, path: str | os.PathLike) -> None:
        """Write ``t,x,y,z,sigma_x,sigma_y,sigma_z`` (s, m)."""
        data = np.column_stack([self.t, self.positions, self.sigma]) if len(self) else np.empty((0, 7))
        np.savetxt(path, data, delimiter=",", header=",".join(TRACK_HEADER), comments="", fmt="%.9g")

    @classmethod
    def from_csv(cls, track_csv: str | os.PathLike, measurements_csv: str | os.PathLike | None = None
                 ) -> Track:
        """Read ``track.csv`` (and optionally the raw points of ``measurements.csv``).

        The CSV keeps only the diagonal of the covariance, so ``cov`` is diagonal; velocities
        are central differences of the positions (the full values live in the Python object).
        ``summary`` (with its ``warnings``) and ``raw_correlation`` come from ``track.json`` beside
        ``track_csv`` when it is there (``raw_correlation`` only with the raw points).
        """
        path = Path(track_csv)
        if not path.is_file():
            raise ValueError(f"track CSV {path} does not exist")
        with path.open() as fh:
            header = tuple(fh.readline().strip().split(","))
        if header != TRACK_HEADER:
            raise ValueError(f"{path}: header must be {','.join(TRACK_HEADER)}, got {','.join(header)}")
        data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2).reshape(-1, 7)
        t, pos, sig = data[:, 0], data[:, 1:4], data[:, 4:7]
        vel = np.gradient(pos, t, axis=0) if len(t) >= 2 else np.zeros_like(pos)
        cov = np.einsum("ki,ij->kij", sig**2, np.eye(3))
        tr = cls(t=t, positions=pos, velocities=vel, cov=cov)
        if measurements_csv is not None:
            rt, rp, rs = [], [], []
            seen: set[float] = set()
            with Path(measurements_csv).open(newline="") as fh:
                for row in csv.DictReader(fh):
                    if row.get("X", "") in ("", None) or row.get("used", "1") == "0":
                        continue
                    ti = float(row["t"])
                    if ti in seen:
                        continue
                    seen.add(ti)
                    rt.append(ti)
                    rp.append([float(row[k]) for k in ("X", "Y", "Z")])
                    rs.append([float(row[k]) for k in ("sigma_X", "sigma_Y", "sigma_Z")])
            if rt:
                order = np.argsort(rt)
                tr.raw_t = np.asarray(rt)[order]
                tr.raw_positions = np.asarray(rp)[order]
                tr.raw_cov = np.einsum("ki,ij->kij", np.asarray(rs)[order] ** 2, np.eye(3))
        summary_path = path.with_name("track.json")
        if summary_path.is_file():
            try:
                summary = json.loads(summary_path.read_text())
            except ValueError:
                raise ValueError(f"{summary_path} is not a readable JSON track summary") from None
            if isinstance(summary, dict):
                tr.summary = summary
                if len(tr.raw_t):
                    tr.raw_correlation = summary.get("raw_correlation")
        return tr
