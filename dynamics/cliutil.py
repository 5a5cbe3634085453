"""Shared plumbing of every disctrack command: one-line errors and atomic output folders.

It lives in ``dynamics`` (the bottom layer) so every command can import it.

* :class:`Parser` turns argparse usage errors into :class:`UsageError` (no usage dump).
* :func:`run_main` runs a command body and maps bad input to ``error: <one line>`` on stderr
  with exit status 2 — never a traceback.
* :func:`atomic_output_dir` writes into a temporary folder beside the target and renames it
  into place only when the body finished, so a failure leaves nothing half-written;
  :func:`atomic_output_files` does the same for a set of files.
"""

from __future__ import annotations

import argparse
import os
import shutil
import sys
import tempfile
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path

EXIT_BAD_INPUT = 2
EXIT_INTERRUPTED = 130


class UsageError(ValueError):
    """Bad command-line usage (reported as one line, exit 2)."""


class Parser(argparse.ArgumentParser):
    """An ``ArgumentParser`` whose errors raise :class:`UsageError` instead of exiting."""

    def error(self, message: str):  # type: ignore[override]
        raise UsageError(message)


def run_main(body: Callable[[], int | None]) -> int:
    """Run a command body; bad input (``ValueError``, ``OSError``) → ``error: ...``, exit 2.

    ``--help`` (``SystemExit(0)``) passes through as exit 0.
    """
    try:
        status = body()
    except (ValueError, OSError) as exc:
        message = " ".join(str(exc).split()) or type(exc).__name__
        print(f"error: {message}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print("error: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except SystemExit as exc:  # argparse --help / --version
        return int(exc.code or 0)
    return int(status or 0)


def check_output_dir(out: Path, *, overwrite: bool) -> None:
    """Refuse an existing non-empty ``out`` unless ``overwrite``; refuse a non-folder."""
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise ValueError(f"output {out} exists and is not a folder")
    if out.is_dir() and any(out.iterdir()) and not overwrite:
        raise ValueError(f"output folder {out} exists and is not empty (use --overwrite to replace it)")


@contextmanager
def atomic_output_dir(out: str | Path, *, overwrite: bool = False) -> Iterator[Path]:
    """Yield a temporary folder beside ``out``; on success it replaces ``out``.

    On any exception the temporary folder is removed and ``out`` is left as it was.
    """
    out = Path(out)
    check_output_dir(out, overwrite=overwrite)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.", suffix=".tmp", dir=out.parent))
    try:
        tmp.chmod(0o755)  # mkdtemp makes it private; the result is an ordinary folder
        yield tmp
        if out.exists():
            old = Path(tempfile.mkdtemp(prefix=f".{out.name}.", suffix=".old", dir=out.parent))
            old.rmdir()
            out.rename(old)
            tmp.rename(out)
            shutil.rmtree(old, ignore_errors=True)
        else:
            tmp.rename(out)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise


@contextmanager
def atomic_output_files(*targets: str | Path) -> Iterator[list[Path]]:
    """Yield a temporary path beside each target; on success each replaces its target.

    On any exception the temporary files are removed and the targets are left as they were.
    Existing targets are replaced (the caller decides whether that is allowed).
    """
    outs = [Path(t) for t in targets]
    for out in outs:
        if out.exists() and not out.is_file():
            raise ValueError(f"output {out} exists and is not a file")
        out.parent.mkdir(parents=True, exist_ok=True)
    tmps = []
    try:
        for out in outs:
            fd, name = tempfile.mkstemp(prefix=f".{out.name}.", suffix=".tmp", dir=out.parent)
            os.close(fd)
            tmps.append(Path(name))
        yield tmps
        for tmp, out in zip(tmps, outs, strict=True):
            if tmp.exists():
                tmp.chmod(0o644)  # mkstemp makes it private; the result is an ordinary file
                os.replace(tmp, out)
    finally:
        for tmp in tmps:
            tmp.unlink(missing_ok=True)
