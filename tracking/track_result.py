"""The :class:`Track` result: smoothed 3D track with covariances, raw 3D points, summary."""

from __future__ import annotations

import csv
import json
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

#: ``track.csv``: time (s), smoothed position and its sigma (m), smoothed attitude and its sigma
#: (rad; ``nan`` where the attitude is unknown).
TRACK_HEADER = ("t", "x", "y", "z", "sigma_x", "sigma_y", "sigma_z",
                "phi", "theta", "sigma_phi", "sigma_theta")
#: The positions-only ``track.csv`` of earlier versions (still read).
POSITION_HEADER = TRACK_HEADER[:7]
MEASUREMENT_HEADER = ("t", "camera", "frame", "u", "v", "major", "minor", "angle", "size",
                      "X", "Y", "Z", "sigma_X", "sigma_Y", "sigma_Z", "used")
#: ``attitude.csv`` beside ``track.csv``: the raw attitudes (:mod:`tracking.attitude`), time (s),
#: ``phi, theta`` and their sigmas (rad), the correlation of their errors; with one camera also
#: ``common<i>_phi, common<i>_theta`` (i = 1, 2, ...): its error directions common to the clip
#: (:attr:`tracking.attitude.AttitudeResult.common`, rad), which the sigmas include.
ATTITUDE_CSV = "attitude.csv"
ATTITUDE_HEADER = ("t", "phi", "theta", "sigma_phi", "sigma_theta", "rho_phi_theta")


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
    attitude : (n, 2) array, optional
        RTS-smoothed disc attitude ``(phi, theta)`` at ``t``, rad (the model's convention,
        :mod:`tracking.attitude`); None: not measured.
    attitude_cov : (n, 2, 2) array, optional
        Its covariance, rad^2.
    raw_attitude_t, raw_attitude, raw_attitude_cov : arrays
        The raw (per-time) attitudes (m,), (m, 2) rad, (m, 2, 2) rad^2.
    raw_attitude_correlation : dict, optional
        Temporal correlation of the raw attitudes' errors, ``{"fraction", "tau_s"}`` as
        ``raw_correlation``.
    raw_attitude_common : (m, 2, r) array, optional
        One camera: ``r`` error directions of the raw attitudes common to the clip (rad,
        :attr:`tracking.attitude.AttitudeResult.common`), which ``raw_attitude_cov`` includes.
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
    attitude: np.ndarray | None = None
    attitude_cov: np.ndarray | None = None
    raw_attitude_t: np.ndarray = field(default_factory=lambda: np.empty(0))
    raw_attitude: np.ndarray = field(default_factory=lambda: np.empty((0, 2)))
    raw_attitude_cov: np.ndarray = field(default_factory=lambda: np.empty((0, 2, 2)))
    raw_attitude_correlation: dict[str, float] | None = None
    raw_attitude_common: np.ndarray | None = None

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

    @property
    def attitude_sigma(self) -> np.ndarray:
        """1-sigma of the smoothed attitude (n, 2), rad (``nan`` without an attitude)."""
        if self.attitude_cov is None:
            return np.full((len(self), 2), np.nan)
        return np.sqrt(np.einsum("kii->ki", self.attitude_cov))

    @property
    def raw_attitude_sigma(self) -> np.ndarray:
        """1-sigma of the raw attitudes (m, 2), rad."""
        return np.sqrt(np.einsum("kii->ki", self.raw_attitude_cov)) if len(self.raw_attitude_cov) \
            else np.empty((0, 2))

    @classmethod
    def empty(cls, summary: dict) -> Track:
        """A track with no samples (the disc was not found, or only pixels were tracked)."""
        return cls(t=np.empty(0), positions=np.empty((0, 3)), velocities=np.empty((0, 3)),
                   cov=np.empty((0, 3, 3)), summary=summary)

    def to_csv(self, path: str | os.PathLike) -> None:
        """Write :data:`TRACK_HEADER`: ``t,x,y,z,sigma_x,sigma_y,sigma_z`` (s, m) and
        ``phi,theta,sigma_phi,sigma_theta`` (rad, ``nan`` without an attitude)."""
        att = self.attitude if self.attitude is not None else np.full((len(self), 2), np.nan)
        data = (np.column_stack([self.t, self.positions, self.sigma, att, self.attitude_sigma])
                if len(self) else np.empty((0, len(TRACK_HEADER))))
        np.savetxt(path, data, delimiter=",", header=",".join(TRACK_HEADER), comments="", fmt="%.9g")

    @classmethod
    def from_csv(cls, track_csv: str | os.PathLike, measurements_csv: str | os.PathLike | None = None
                 ) -> Track:
        """Read ``track.csv`` (and optionally the raw points of ``measurements.csv``).

        The CSV keeps only the diagonal of the position covariance, so ``cov`` is diagonal (the
        attitude's too); velocities are central differences of the positions (the full values
        live in the Python object). A positions-only ``track.csv`` (:data:`POSITION_HEADER`)
        reads without attitude. The raw attitudes come from the ``attitude.csv`` beside
        ``track_csv`` with their full 2 x 2 covariance (:meth:`attitude_to_csv`). ``summary`` (with
        its ``warnings``), ``raw_correlation`` and ``raw_attitude_correlation`` come from
        ``track.json`` beside
        ``track_csv`` when it is there (``raw_correlation`` only with the raw points).
        """
        path = Path(track_csv)
        if not path.is_file():
            raise ValueError(f"track CSV {path} does not exist")
        with path.open() as fh:
            header = tuple(fh.readline().strip().split(","))
        if header not in (TRACK_HEADER, POSITION_HEADER):
            raise ValueError(f"{path}: header must be {','.join(TRACK_HEADER)}, got {','.join(header)}")
        data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2).reshape(-1, len(header))
        t, pos, sig = data[:, 0], data[:, 1:4], data[:, 4:7]
        vel = np.gradient(pos, t, axis=0) if len(t) >= 2 else np.zeros_like(pos)
        cov = np.einsum("ki,ij->kij", sig**2, np.eye(3))
        tr = cls(t=t, positions=pos, velocities=vel, cov=cov)
        if len(header) == len(TRACK_HEADER) and np.any(np.isfinite(data[:, 7:9])):
            tr.attitude = data[:, 7:9].copy()
            tr.attitude_cov = np.einsum("ki,ij->kij", data[:, 9:11] ** 2, np.eye(2))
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
        if path.with_name(ATTITUDE_CSV).is_file():
            tr._read_attitude_csv(path.with_name(ATTITUDE_CSV))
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
                if len(tr.raw_attitude_t) and isinstance(summary.get("attitude"), dict):
                    tr.raw_attitude_correlation = summary["attitude"].get("raw_correlation")
        return tr

    def attitude_to_csv(self, path: str | os.PathLike) -> None:
        """Write the raw attitudes: :data:`ATTITUDE_HEADER` and, with one camera, the common
        error directions ``common<i>_phi, common<i>_theta``."""
        sig = self.raw_attitude_sigma
        rho = self.raw_attitude_cov[:, 0, 1] / np.maximum(sig[:, 0] * sig[:, 1], 1e-300)
        cols = [self.raw_attitude_t, self.raw_attitude, sig, rho]
        header = list(ATTITUDE_HEADER)
        if self.raw_attitude_common is not None:
            cols.append(np.transpose(self.raw_attitude_common, (0, 2, 1)).reshape(len(sig), -1))
            for i in range(self.raw_attitude_common.shape[2]):
                header += [f"common{i + 1}_phi", f"common{i + 1}_theta"]
        np.savetxt(path, np.column_stack(cols), delimiter=",", header=",".join(header),
                   comments="", fmt="%.9g")

    def _read_attitude_csv(self, path: Path) -> None:
        """Read :meth:`attitude_to_csv`'s file into the raw attitude fields."""
        with path.open() as fh:
            header = tuple(fh.readline().strip().split(","))
        if header[:len(ATTITUDE_HEADER)] != ATTITUDE_HEADER:
            raise ValueError(f"{path}: header must start with {','.join(ATTITUDE_HEADER)}")
        a = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2).reshape(-1, len(header))
        sp, st, rho = a[:, 3], a[:, 4], a[:, 5]
        off = rho * sp * st
        self.raw_attitude_t, self.raw_attitude = a[:, 0], a[:, 1:3]
        self.raw_attitude_cov = np.stack([np.stack([sp**2, off], 1), np.stack([off, st**2], 1)], 1)
        if len(header) > len(ATTITUDE_HEADER):
            self.raw_attitude_common = a[:, len(ATTITUDE_HEADER):].reshape(len(a), -1, 2).transpose(0, 2, 1)
