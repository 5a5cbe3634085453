"""Observed 3D track data for a fit: smoothed samples and (optionally) the raw measurements.

Positions are lab-frame metres (z up, ground z = 0), times seconds, sigmas metres.
"""

from __future__ import annotations

import csv
import dataclasses
import json
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .attitude import AttitudeData, landing_time
from .common_scale import CommonScale
from .correlated import ErrorCorrelation

TRACK_COLUMNS: tuple[str, ...] = ("t", "x", "y", "z", "sigma_x", "sigma_y", "sigma_z")
MEASUREMENT_COLUMNS: tuple[str, ...] = ("t", "X", "Y", "Z", "sigma_X", "sigma_Y", "sigma_Z")
#: The smoothed attitude in ``track.csv`` (rad; optional) and the raw one in ``attitude.csv``
#: beside it (``tracking.Track.attitude_to_csv``; then ``common<i>_phi, common<i>_theta`` pairs).
TRACK_ATTITUDE_COLUMNS: tuple[str, ...] = ("phi", "theta", "sigma_phi", "sigma_theta")
RAW_ATTITUDE_COLUMNS: tuple[str, ...] = ("t", "phi", "theta", "sigma_phi", "sigma_theta",
                                         "rho_phi_theta")
ATTITUDE_CSV = "attitude.csv"


def _as_series(t: Any, positions: Any, sigma: Any, cov: Any, what: str
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray | None]:
    """Validate one (t, positions, sigma, cov) set; raise ValueError with one clear line."""
    t = np.asarray(t, dtype=np.float64).reshape(-1)
    p = np.asarray(positions, dtype=np.float64)
    s = np.asarray(sigma, dtype=np.float64)
    n = t.shape[0]
    if p.shape != (n, 3):
        raise ValueError(f"{what}: positions must have shape ({n}, 3) to match t, got {p.shape}")
    if s.shape != (n, 3):
        raise ValueError(f"{what}: sigma must have shape ({n}, 3) to match t, got {s.shape}")
    if not np.all(np.isfinite(t)) or (n > 1 and not np.all(np.diff(t) > 0)):
        raise ValueError(f"{what}: times must be finite and strictly increasing")
    bad_p = np.flatnonzero(~np.all(np.isfinite(p), axis=1))
    if bad_p.size:
        raise ValueError(f"{what}: non-finite position in row(s) {_rows(bad_p)}; remove those samples")
    bad_s = np.flatnonzero(~np.all(np.isfinite(s) & (s > 0), axis=1))
    if bad_s.size:
        raise ValueError(f"{what}: NaN or non-positive sigma in row(s) {_rows(bad_s)}; "
                         "every sigma must be a positive number of metres")
    c = None
    if cov is not None:
        c = np.asarray(cov, dtype=np.float64)
        if c.shape != (n, 3, 3):
            raise ValueError(f"{what}: cov must have shape ({n}, 3, 3), got {c.shape}")
        if not np.all(np.isfinite(c)):
            raise ValueError(f"{what}: cov contains non-finite values")
        c = 0.5 * (c + np.transpose(c, (0, 2, 1)))
        try:
            np.linalg.cholesky(c)
        except np.linalg.LinAlgError:
            raise ValueError(f"{what}: every cov matrix must be positive definite") from None
    return np.ascontiguousarray(t), np.ascontiguousarray(p), np.ascontiguousarray(s), c


def _rows(idx: np.ndarray) -> str:
    shown = ", ".join(str(int(i) + 1) for i in idx[:5])
    return shown + (f" and {idx.size - 5} more" if idx.size > 5 else "")


@dataclass(frozen=True)
class TrackData:
    """A 3D track to fit: smoothed samples with sigma, and optionally the raw measurements.

    Parameters
    ----------
    t : ndarray, shape (n,)
        Sample times of the (smoothed) track, s, strictly increasing.
    positions : ndarray, shape (n, 3)
        Lab-frame positions x y z, m.
    sigma : ndarray, shape (n, 3)
        Per-axis standard deviations of ``positions``, m (positive).
    cov : ndarray, shape (n, 3, 3), optional
        Full per-sample covariance, m^2; used instead of ``sigma`` when given.
    raw_t, raw_positions, raw_sigma, raw_cov : optional
        The raw (triangulated, unsmoothed) measurements with their noise estimate, same
        layout, which the ``raw`` likelihood uses.
    raw_correlation : ErrorCorrelation or mapping, optional
        Temporal correlation of the raw measurements' errors (``{"fraction": f, "tau_s": tau}``
        as in ``track.json``'s ``raw_correlation``); None: independent samples.
    common_scale : CommonScale, optional
        A relative scale error about a point common to every sample (one camera's depth from
        the apparent size: ``track.json``'s ``size_systematic``), included in ``sigma``/``cov``
        and ``raw_sigma``/``raw_cov`` as each sample's share; the fit marginalises it as one
        error for the whole track (:mod:`inference.common_scale`). None: no such error.
    attitude, raw_attitude : AttitudeData, optional
        The disc's measured attitude (smoothed, and raw per time) while in flight
        (:mod:`inference.attitude`); None: not measured.
    warnings : sequence of dict, optional
        The track's warnings (``track.json``'s ``warnings``: ``{"code", "message", ...}``),
        carried into the fit's outputs (:func:`inference.checks.track_warnings`).
    """

    t: np.ndarray
    positions: np.ndarray
    sigma: np.ndarray
    cov: np.ndarray | None = None
    raw_t: np.ndarray | None = None
    raw_positions: np.ndarray | None = None
    raw_sigma: np.ndarray | None = None
    raw_cov: np.ndarray | None = None
    raw_correlation: ErrorCorrelation | None = None
    common_scale: CommonScale | None = None
    attitude: AttitudeData | None = None
    raw_attitude: AttitudeData | None = None
    warnings: tuple[dict[str, Any], ...] = ()

    def __post_init__(self) -> None:
        t, p, s, c = _as_series(self.t, self.positions, self.sigma, self.cov, "track")
        if t.shape[0] == 0:
            raise ValueError("track: no samples")
        for k, v in (("t", t), ("positions", p), ("sigma", s), ("cov", c)):
            object.__setattr__(self, k, v)
        if self.raw_t is not None and np.asarray(self.raw_t).size == 0:
            for k in ("raw_t", "raw_positions", "raw_sigma", "raw_cov"):
                object.__setattr__(self, k, None)
        if self.raw_t is not None or self.raw_positions is not None:
            if self.raw_t is None or self.raw_positions is None or self.raw_sigma is None:
                raise ValueError("raw measurements need raw_t, raw_positions and raw_sigma together")
            rt, rp, rs, rc = _as_series(self.raw_t, self.raw_positions, self.raw_sigma,
                                        self.raw_cov, "raw measurements")
            for k, v in (("raw_t", rt), ("raw_positions", rp), ("raw_sigma", rs), ("raw_cov", rc)):
                object.__setattr__(self, k, v)
        object.__setattr__(self, "raw_correlation", as_correlation(self.raw_correlation))
        if self.common_scale is not None and not isinstance(self.common_scale, CommonScale):
            raise ValueError("common_scale must be a CommonScale or None")
        for k in ("attitude", "raw_attitude"):
            if getattr(self, k) is not None and not isinstance(getattr(self, k), AttitudeData):
                raise ValueError(f"{k} must be an AttitudeData or None")
        object.__setattr__(self, "warnings", as_warnings(self.warnings))

    def __len__(self) -> int:
        return int(self.t.shape[0])

    @property
    def has_raw(self) -> bool:
        """Whether raw (independent) measurements are attached."""
        return self.raw_t is not None and self.raw_t.shape[0] > 0

    def series(self, which: str) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray | None]:
        """``(t, positions, sigma, cov)`` of ``which`` = ``"raw"`` or ``"smoothed"``."""
        if which == "smoothed":
            return self.t, self.positions, self.sigma, self.cov
        if which == "raw":
            if not self.has_raw:
                raise ValueError("likelihood 'raw' needs raw measurements; pass a measurements CSV "
                                 "(--measurements M.csv) or use --likelihood smoothed")
            return self.raw_t, self.raw_positions, self.raw_sigma, self.raw_cov
        raise ValueError(f"unknown likelihood {which!r}; use 'raw' or 'smoothed'")

    def attitude_series(self, which: str) -> AttitudeData | None:
        """The attitude that goes with series ``which``: raw with ``"raw"`` (else None), the
        smoothed one with ``"smoothed"``."""
        return self.raw_attitude if which == "raw" else self.attitude

    def without_attitude(self) -> TrackData:
        """The same track without its attitudes."""
        return dataclasses.replace(self, attitude=None, raw_attitude=None)

    def correlation(self, which: str) -> ErrorCorrelation | None:
        """Temporal error correlation of series ``which`` (only raw measurements carry one)."""
        return self.raw_correlation if which == "raw" else None

    def check_size(self, n_parameters: int, which: str) -> None:
        """Raise ValueError when there are fewer than 3 samples per fitted parameter."""
        t = self.series(which)[0]
        if t.shape[0] < 3 * n_parameters:
            raise ValueError(f"{which} data has {t.shape[0]} samples but fitting {n_parameters} "
                             f"parameters needs at least {3 * n_parameters} (3 per parameter)")

    # ---------------------------------------------------------------- constructors
    @classmethod
    def from_track(cls, track: Any) -> TrackData:
        """Build from a tracking ``Track`` (duck-typed: ``.t .positions .sigma .cov .raw_*``)."""
        if isinstance(track, TrackData):
            return track
        try:
            t, p, s = track.t, track.positions, track.sigma
        except AttributeError:
            raise ValueError(f"track must be TrackData or have .t .positions .sigma, got "
                             f"{type(track).__name__}") from None
        raw = {k: getattr(track, k, None) for k in ("raw_t", "raw_positions", "raw_sigma", "raw_cov")}
        corr = getattr(track, "raw_correlation", None)
        scale = CommonScale.from_summary(getattr(track, "summary", None))
        if raw["raw_t"] is not None and np.asarray(raw["raw_t"]).size:
            # Sort by time and keep one raw point per time.
            rt = np.asarray(raw["raw_t"], dtype=np.float64).reshape(-1)
            _, first = np.unique(rt, return_index=True)
            raw = {k: (None if v is None else np.asarray(v, dtype=np.float64)[first])
                   for k, v in raw.items()}
        summary = getattr(track, "summary", None)
        found = summary.get("warnings", ()) if isinstance(summary, dict) else ()
        return cls(t=t, positions=p, sigma=s, cov=getattr(track, "cov", None), raw_correlation=corr,
                   common_scale=scale, warnings=found,
                   attitude=AttitudeData.from_track(track, "smoothed"),
                   raw_attitude=AttitudeData.from_track(track, "raw"), **raw)

    @classmethod
    def from_csv(cls, track_csv: str | os.PathLike, measurements_csv: str | os.PathLike | None = None
                 ) -> TrackData:
        """Read ``track.csv`` (``t,x,y,z,sigma_x,sigma_y,sigma_z``) and optionally the raw points.

        ``measurements.csv`` has one row per camera detection
        (``t,camera,frame,u,v,major,minor,angle,X,Y,Z,sigma_X,sigma_Y,sigma_Z``); the raw 3D
        point is repeated on each camera's row of a triangulated time and empty otherwise, so
        rows are de-duplicated by ``t`` and rows without a 3D point are dropped. The raw points'
        temporal error correlation is read from the ``raw_correlation`` entry of the
        ``track.json`` beside ``measurements.csv`` when there is one (independent otherwise), and
        the common scale error from its ``size_systematic`` and the track's warnings from its
        ``warnings`` (beside ``track.csv`` without measurements). The attitude: the smoothed
        one from ``track.csv``'s ``phi, theta, sigma_phi, sigma_theta`` where filled, the raw one
        from the ``attitude.csv`` beside it (with ``track.json``'s ``attitude.raw_correlation``),
        both only while in flight (:func:`inference.attitude.landing_time`).
        """
        cols = _read_csv(track_csv, TRACK_COLUMNS)
        pos = np.column_stack([cols["x"], cols["y"], cols["z"]])
        sig = np.column_stack([cols["sigma_x"], cols["sigma_y"], cols["sigma_z"]])
        raw = {}
        if measurements_csv is not None:
            m = _read_csv(measurements_csv, MEASUREMENT_COLUMNS)
            xyz = np.column_stack([m["X"], m["Y"], m["Z"]])
            sxyz = np.column_stack([m["sigma_X"], m["sigma_Y"], m["sigma_Z"]])
            keep = np.all(np.isfinite(xyz), axis=1) & np.isfinite(m["t"])
            tt, xyz, sxyz = m["t"][keep], xyz[keep], sxyz[keep]
            _, first = np.unique(tt, return_index=True)   # sorted unique times, first occurrence
            raw = dict(raw_t=tt[first], raw_positions=xyz[first], raw_sigma=sxyz[first])
            if raw["raw_t"].size == 0:
                raise ValueError(f"{measurements_csv}: no triangulated 3D points (X,Y,Z all empty)")
        beside = measurements_csv if measurements_csv is not None else track_csv
        summary = _read_summary(Path(beside).with_name("track.json"))
        if measurements_csv is not None:
            corr = summary.get("raw_correlation")
            raw["raw_correlation"] = as_correlation(corr) if corr else None
        order = np.argsort(cols["t"], kind="stable")
        landed = landing_time(cols["t"], pos)
        att = None
        if _has_columns(track_csv, TRACK_ATTITUDE_COLUMNS):
            a = _read_csv(track_csv, ("t", *TRACK_ATTITUDE_COLUMNS))
            ok = np.all(np.isfinite(np.column_stack([a[c] for c in TRACK_ATTITUDE_COLUMNS])), axis=1)
            if ok.any():
                o = np.argsort(a["t"][ok], kind="stable")
                sig_a = np.column_stack([a["sigma_phi"], a["sigma_theta"]])[ok][o]
                att = AttitudeData(a["t"][ok][o], np.column_stack([a["phi"], a["theta"]])[ok][o],
                                   np.einsum("ki,ij->kij", sig_a**2, np.eye(2))).before(landed)
        raw_att = None
        if Path(track_csv).with_name(ATTITUDE_CSV).is_file():
            raw_att = _raw_attitude(Path(track_csv).with_name(ATTITUDE_CSV),
                                    _read_summary(Path(track_csv).with_name("track.json")), landed)
        return cls(t=cols["t"][order], positions=pos[order], sigma=sig[order],
                   common_scale=CommonScale.from_summary(summary),
                   warnings=summary.get("warnings", ()), attitude=att, raw_attitude=raw_att, **raw)


def _raw_attitude(path: Path, summary: dict, landed: float) -> AttitudeData | None:
    """The raw attitudes of ``attitude.csv`` with the correlation of ``track.json``'s
    ``attitude.raw_correlation`` and its clip-common directions (``common<i>_*`` pairs);
    samples from ``landed`` (s) on are dropped."""
    with path.open(newline="") as fh:
        header = [h.strip() for h in next(csv.reader(fh), [])]
    pairs = [c[:-4] for c in header if c.startswith("common") and c.endswith("_phi")]
    cols = RAW_ATTITUDE_COLUMNS + tuple(c for p in pairs for c in (f"{p}_phi", f"{p}_theta"))
    m = _read_csv(path, cols)
    arr = np.column_stack([m[c] for c in cols])
    if not len(arr) or not np.all(np.isfinite(arr)):
        raise ValueError(f"{path}: every raw attitude value must be a finite number")
    sp, st, rho = arr[:, 3], arr[:, 4], arr[:, 5]
    off = rho * sp * st
    cov = np.stack([np.stack([sp**2, off], 1), np.stack([off, st**2], 1)], 1)
    common = arr[:, 6:].reshape(len(arr), -1, 2).transpose(0, 2, 1) if pairs else None
    entry = summary.get("attitude") if isinstance(summary.get("attitude"), dict) else {}
    corr = entry.get("raw_correlation")
    return AttitudeData(arr[:, 0], arr[:, 1:3], cov, as_correlation(corr) if corr else None,
                        common).before(landed)


def _has_columns(path: str | os.PathLike, columns: tuple[str, ...]) -> bool:
    """Whether the CSV at ``path`` has every one of ``columns`` in its header."""
    with Path(path).open(newline="") as fh:
        header = {h.strip() for h in next(csv.reader(fh), [])}
    return set(columns) <= header


def as_correlation(value: Any) -> ErrorCorrelation | None:
    """``ErrorCorrelation`` from itself, a ``{"fraction", "tau_s"[, "slow_fraction",
    "slow_tau_s"]}`` mapping, or None."""
    if value is None or isinstance(value, ErrorCorrelation):
        return value
    try:
        return ErrorCorrelation.from_dict(value)
    except (KeyError, TypeError):
        raise ValueError(f"raw_correlation must be an ErrorCorrelation or a mapping with 'fraction' "
                         f"and 'tau_s', got {value!r}") from None


def as_warnings(value: Any) -> tuple[dict[str, Any], ...]:
    """A track's warnings as a tuple of dicts, each with a string ``code`` and ``message``."""
    items = tuple(value or ())
    for w in items:
        if not (isinstance(w, dict) and isinstance(w.get("code"), str)
                and isinstance(w.get("message"), str)):
            raise ValueError(f"track warnings must be objects with a 'code' and a 'message' "
                             f"string, got {w!r}")
    return tuple(dict(w) for w in items)


def _read_summary(path: Path) -> dict:
    """A ``track.json`` summary as a dict ({} if the file does not exist)."""
    if not path.is_file():
        return {}
    try:
        summary = json.loads(path.read_text())
    except (OSError, ValueError):
        raise ValueError(f"{path} is not a readable JSON track summary") from None
    return summary if isinstance(summary, dict) else {}


def _read_csv(path: str | os.PathLike, required: tuple[str, ...]) -> dict[str, np.ndarray]:
    """Columns of a CSV as float arrays (empty cells -> nan); check required columns."""
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"{path} does not exist")
    with path.open(newline="") as fh:
        reader = csv.reader(fh)
        try:
            header = [h.strip() for h in next(reader)]
        except StopIteration:
            raise ValueError(f"{path} is empty; expected header {','.join(required)}") from None
        missing = [c for c in required if c not in header]
        if missing:
            raise ValueError(f"{path} is missing column(s) {', '.join(missing)} "
                             f"(needs {','.join(required)})")
        idx = [header.index(c) for c in required]
        rows = []
        for lineno, row in enumerate(reader, start=2):
            if not row or all(not c.strip() for c in row):
                continue
            try:
                rows.append([float(row[i]) if i < len(row) and row[i].strip() else np.nan
                             for i in idx])
            except ValueError:
                raise ValueError(f"{path} line {lineno}: non-numeric value in {','.join(required)}"
                                 ) from None
    arr = np.array(rows, dtype=np.float64).reshape(-1, len(required))
    return {c: arr[:, k] for k, c in enumerate(required)}
