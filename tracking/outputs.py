"""Output folder of ``track`` (written atomically) and the external-detections reader.

Files: ``track.csv`` (``t,x,y,z,sigma_x,sigma_y,sigma_z,phi,theta,sigma_phi,sigma_theta``),
``measurements.csv`` (:data:`tracking.track_result.MEASUREMENT_HEADER`: ``t,camera,frame,u,v,
major,minor,angle,size,X,Y,Z,sigma_X,sigma_Y,sigma_Z,used``;
the raw 3D point of that time where one was recovered, empty otherwise; ``used`` 0 for dropped
outliers), ``attitude.csv`` (the raw attitudes, :meth:`tracking.Track.attitude_to_csv`),
``track.json`` (summary) and ``track.rrd`` (rerun recording).
"""

from __future__ import annotations

import csv
import json
import math
import os
from pathlib import Path
from typing import Any

import numpy as np

from dynamics.cliutil import atomic_output_dir

from .back_end import Measurement
from .rig import Rig
from .track_result import ATTITUDE_CSV, MEASUREMENT_HEADER


def check_target(out: str | os.PathLike, *, overwrite: bool) -> None:
    """Fail early if ``out`` exists and may not be replaced."""
    out = Path(out)
    if out.exists() and not overwrite:
        raise ValueError(f"output folder {out} exists; pass --overwrite to replace it")
    if out.exists() and not out.is_dir():
        raise ValueError(f"output path {out} exists and is not a folder")


def _jsonable(x: Any) -> Any:
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items() if not str(k).startswith("_")}
    if isinstance(x, list | tuple):
        return [_jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return _jsonable(x.tolist())
    if isinstance(x, np.integer):
        return int(x)
    if isinstance(x, float | np.floating):
        return float(x) if math.isfinite(float(x)) else None
    return x


def _fmt(x: float) -> str:
    return "" if x is None or not np.isfinite(x) else f"{x:.9g}"


def write_measurements(path: Path, meas: list, sm: dict | None, rig: Rig | None) -> None:
    """One row per 2D measurement, with the raw 3D point of its time where recovered."""
    raw: dict[int, tuple[np.ndarray, np.ndarray]] = {}
    key_to_group: dict[tuple[float, str], tuple[int, bool]] = {}
    if sm is not None and rig is not None:
        res = sm["result"]
        for j, k in enumerate(res.raw_group):
            raw[int(k)] = (res.raw_positions[j], np.sqrt(np.diag(res.raw_cov[j])))
        for k, (g, used) in enumerate(zip(sm["groups"], res.used, strict=True)):
            for o, u in zip(g, used, strict=True):
                key_to_group[(round(o.t, 9), rig[o.camera].name)] = (k, u)
    with path.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(MEASUREMENT_HEADER)
        for m in sorted(meas, key=lambda m: (m.t, m.camera)):
            # a measurement in no group was not smoothed (a camera the track does not use)
            k, used = key_to_group.get((round(m.t, 9), m.camera), (-1, not key_to_group))
            X, s = raw.get(k, (np.full(3, np.nan), np.full(3, np.nan))) if used else \
                (np.full(3, np.nan), np.full(3, np.nan))
            w.writerow([_fmt(m.t), m.camera, m.frame, _fmt(m.u), _fmt(m.v), _fmt(m.major),
                        _fmt(m.minor), _fmt(m.angle), _fmt(m.size), *map(_fmt, X), *map(_fmt, s),
                        int(bool(used))])


def write_outputs(out: str | os.PathLike, track, meas: list, sm: dict | None, rig: Rig | None,
                  videos: list[Path], *, overwrite: bool, recording: bool = True,
                  extra=None) -> Path:
    """Write every output into a temporary folder beside ``out`` and rename it into place.

    ``extra(track, folder, rec)``, if given, runs last inside the temporary folder with the
    open ``track.rrd`` stream (``None`` without a recording); ``track --fit`` uses it so the fit
    lands in the same folder and recording.
    """
    out = Path(out)
    check_target(out, overwrite=overwrite)
    with atomic_output_dir(out, overwrite=overwrite) as tmp:
        if len(track):
            track.to_csv(tmp / "track.csv")
        if len(track.raw_attitude_t):
            track.attitude_to_csv(tmp / ATTITUDE_CSV)
        if meas:
            write_measurements(tmp / "measurements.csv", meas, sm, rig)
        (tmp / "track.json").write_text(json.dumps(_jsonable(track.summary), indent=2) + "\n")
        if recording and meas:
            from .track_rrd import write_recording

            write_recording(tmp / "track.rrd", track, meas, rig, videos,
                            extra=None if extra is None else (lambda rec: extra(track, tmp, rec)))
        elif extra is not None:
            extra(track, tmp, None)
    return out


def read_detections(path: str | os.PathLike, *, rig: Rig, fps: float | None) -> list:
    """Read external 2D detections (``measurements.csv`` layout).

    Required columns: ``camera, u, v`` and ``t`` (s of flight) or ``frame`` (with ``fps``;
    ``t = time_offset + frame / fps``). Optional: ``major, minor, angle`` and ``size`` (the
    apparent diameter for a single camera's depth; ``major`` where the file has no ``size``
    column, none where its cell is empty). ``camera`` is a rig
    camera name or a 0-based index. Rows with empty ``u``/``v`` are skipped.
    """
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"detections file {path} does not exist")
    try:
        fh = path.open(newline="")
        reader = csv.DictReader(fh)
        cols = set(reader.fieldnames or [])
    except UnicodeDecodeError:
        raise ValueError(f"detections file {path} is not a text CSV") from None
    with fh:
        missing = {"camera", "u", "v"} - cols
        if missing:
            raise ValueError(f"{path}: missing column(s) {', '.join(sorted(missing))} "
                             "(need t,camera,u,v or frame,camera,u,v with --fps)")
        if "t" not in cols and "frame" not in cols:
            raise ValueError(f"{path}: needs a 't' column, or 'frame' with --fps")
        if "t" not in cols and fps is None:
            raise ValueError(f"{path} has frame numbers but no 't' column: give --fps")
        if fps is not None and not (fps > 0 and math.isfinite(fps)):
            raise ValueError(f"--fps must be > 0, got {fps}")
        out = []
        for n, row in enumerate(reader, start=2):
            try:
                if row["u"] in ("", None) or row["v"] in ("", None):
                    continue
                cam = row["camera"]
                if cam not in rig.names:
                    if cam.isdigit() and int(cam) < len(rig):
                        cam = rig.names[int(cam)]
                    else:
                        raise ValueError(f"camera {cam!r} is not in the rig ({', '.join(rig.names)})")
                frame = int(float(row["frame"])) if row.get("frame") not in (None, "") else -1
                if "t" in cols and row["t"] not in ("", None):
                    t = float(row["t"])
                elif frame >= 0 and fps is not None:
                    t = rig[cam].time_offset + frame / fps
                else:
                    raise ValueError("no time: empty 't' and no frame/--fps")

                def opt(k: str, row=row) -> float:
                    return float(row[k]) if row.get(k) not in (None, "") else float("nan")

                vals = [t, float(row["u"]), float(row["v"]), opt("major"), opt("minor"), opt("angle"),
                        opt("size" if "size" in cols else "major")]
                if not all(math.isfinite(x) for x in vals[:3]):
                    raise ValueError("t, u, v must be finite numbers")
            except (ValueError, KeyError) as exc:
                raise ValueError(f"{path} line {n}: {exc}") from None
            out.append(Measurement(t=vals[0], camera=cam, frame=frame, u=vals[1], v=vals[2],
                                   major=vals[3], minor=vals[4], angle=vals[5], size=vals[6]))
    if not out:
        raise ValueError(f"{path} contains no detections")
    return out
