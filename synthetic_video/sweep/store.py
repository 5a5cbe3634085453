"""The sweep's on-disk store: ``sweep.json`` (the settings) and ``runs.csv`` (one row per run).

``runs.csv`` is append-only: each finished run is written as one line, flushed and fsynced
the moment it completes, so an interrupted sweep loses at most the runs in flight. On
resume the finished runs (status ``ok`` or ``not_identifiable``) are skipped; ``failed`` runs
are retried and the newer row supersedes the older. A torn last line (a kill mid-write) is cut
off. An output folder holding a sweep with different settings is refused.
"""

from __future__ import annotations

import csv
import io
import json
import os
import time
from collections.abc import Iterable
from pathlib import Path
from typing import Any

from .grid import SweepConfig

FORMAT = "disctrack-camera-sweep/1"
SWEEP_JSON = "sweep.json"
RUNS_CSV = "runs.csv"
#: Statuses of runs that are not recomputed on resume.
FINISHED = ("ok", "not_identifiable")


class SweepMismatchError(ValueError):
    """The output folder holds a sweep with other settings."""


def write_atomic(path: Path, data: bytes | str) -> None:
    """Write ``data`` to a temporary file beside ``path``, fsync, and rename it into place."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    with open(tmp, "wb") as fh:
        fh.write(data.encode() if isinstance(data, str) else data)
        fh.flush()
        os.fsync(fh.fileno())
    os.replace(tmp, path)


def _diff(old: dict[str, Any], new: dict[str, Any]) -> list[str]:
    keys = sorted(set(old) | set(new))
    return [k for k in keys if old.get(k) != new.get(k)]


def read_rows(path: str | os.PathLike) -> list[dict[str, str]]:
    """All complete rows of a ``runs.csv`` (a torn last line is ignored)."""
    text = Path(path).read_text()
    if text and not text.endswith("\n"):
        text = text[: text.rfind("\n") + 1]
    return list(csv.DictReader(io.StringIO(text)))


def latest_rows(rows: Iterable[dict[str, str]]) -> dict[str, dict[str, str]]:
    """``run_id -> row``, the last row of each run winning."""
    out: dict[str, dict[str, str]] = {}
    for r in rows:
        out[r["run_id"]] = r
    return out


class RunStore:
    """An output folder's ``sweep.json`` + ``runs.csv``.

    Parameters
    ----------
    out : path
        The sweep's folder (created if missing).
    config : SweepConfig
    columns : list of str
        The ``runs.csv`` header.
    """

    def __init__(self, out: str | os.PathLike, config: SweepConfig, columns: list[str]) -> None:
        self.out = Path(out)
        self.config = config
        self.columns = list(columns)
        self.runs_path = self.out / RUNS_CSV
        self.meta_path = self.out / SWEEP_JSON
        self._open()

    def _open(self) -> None:
        settings = self.config.to_json()
        if self.out.exists() and not self.out.is_dir():
            raise ValueError(f"--out {self.out} exists and is not a folder")
        if self.meta_path.is_file():
            try:
                meta = json.loads(self.meta_path.read_text())
            except json.JSONDecodeError:
                raise SweepMismatchError(f"{self.meta_path} is not valid JSON; use another --out") from None
            if meta.get("format") != FORMAT:
                raise SweepMismatchError(f"{self.meta_path} is not a camera-sweep file; use another --out")
            changed = _diff(meta.get("settings", {}), settings)
            if changed:
                raise SweepMismatchError(
                    f"{self.out} holds a sweep with different settings ({', '.join(changed)}); "
                    "rerun with the same settings to resume, or choose another --out")
            if meta.get("columns") != self.columns:
                raise SweepMismatchError(f"{self.runs_path} has other columns; choose another --out")
            self._repair()
            return
        if self.runs_path.exists():
            raise SweepMismatchError(f"{self.out} holds a runs.csv without sweep.json; "
                                     "choose another --out")
        self.out.mkdir(parents=True, exist_ok=True)
        meta = {"format": FORMAT, "created": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
                "settings": settings, "columns": self.columns}
        buf = io.StringIO()
        csv.writer(buf, lineterminator="\n").writerow(self.columns)
        write_atomic(self.runs_path, buf.getvalue())
        write_atomic(self.meta_path, json.dumps(meta, indent=2) + "\n")

    def _repair(self) -> None:
        """Cut a torn last line left by a kill mid-write; recreate a missing header."""
        if not self.runs_path.exists():
            buf = io.StringIO()
            csv.writer(buf, lineterminator="\n").writerow(self.columns)
            write_atomic(self.runs_path, buf.getvalue())
            return
        with open(self.runs_path, "rb+") as fh:
            data = fh.read()
            if data and not data.endswith(b"\n"):
                fh.truncate(data.rfind(b"\n") + 1)
                fh.flush()
                os.fsync(fh.fileno())

    def rows(self) -> list[dict[str, str]]:
        """All complete rows, in the order they were written."""
        return read_rows(self.runs_path)

    def finished(self) -> dict[str, dict[str, str]]:
        """``run_id -> row`` of the runs that resume skips."""
        return {k: r for k, r in latest_rows(self.rows()).items() if r["status"] in FINISHED}

    def append(self, row: dict[str, Any]) -> None:
        """Append one row and make it durable (flush + fsync) before returning."""
        missing = [c for c in self.columns if c not in row]
        if missing:
            raise ValueError(f"row lacks column(s) {', '.join(missing)}")
        clean = {k: (str(v).replace("\n", " ") if isinstance(v, str) else v) for k, v in row.items()}
        buf = io.StringIO()
        csv.DictWriter(buf, fieldnames=self.columns, lineterminator="\n",
                       extrasaction="raise").writerow(clean)
        with open(self.runs_path, "a", newline="") as fh:
            fh.write(buf.getvalue())
            fh.flush()
            os.fsync(fh.fileno())
