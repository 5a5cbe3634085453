"""The warnings every command writes and prints: one shared form, for ``track.json`` and
``posterior.json`` alike.

Each warning is a dict ``{"code": "<snake_case id>", "message": "<one line a user understands,
saying what to check>", ...optional numbers}``; the commands print each as one line
``warning: <message>`` on stderr (:func:`print_warnings`). Codes are prefixed by what they are
about (``rig_...``, ``noise_...``, ``track_...``, ``camera_...``; the fit's: ``misfit``,
``prior_edge``, ...). It lives in ``dynamics`` (the bottom layer) so tracking and inference share it.
"""

from __future__ import annotations

import math
import re
import sys
from collections.abc import Iterable, Mapping, Sequence
from typing import Any, TextIO

_CODE = re.compile(r"^[a-z][a-z0-9]*(_[a-z0-9]+)*$")


def _plain(v: Any) -> Any:
    """JSON-ready value: numpy scalars and arrays to Python, non-finite floats to None."""
    if isinstance(v, Mapping):
        return {str(k): _plain(x) for k, x in v.items()}
    if isinstance(v, list | tuple):
        return [_plain(x) for x in v]
    if hasattr(v, "tolist"):
        return _plain(v.tolist())
    if isinstance(v, float):
        return v if math.isfinite(v) else None
    return v


def warning(code: str, message: str, **values: Any) -> dict:
    """One warning entry: ``{"code": code, "message": message, **values}``.

    Parameters
    ----------
    code : str
        Snake-case identifier, prefixed by what it is about (e.g. ``rig_disagreement``).
    message : str
        One line (no line breaks) that says what is wrong and what to check.
    **values
        Numbers behind the message (JSON-ready; numpy values are converted).

    Raises
    ------
    ValueError
        If ``code`` is not snake case, ``message`` is empty or spans lines, or a value is named
        ``code`` or ``message``.
    """
    if not isinstance(code, str) or not _CODE.match(code):
        raise ValueError(f"warning code must be snake_case, got {code!r}")
    if not isinstance(message, str) or not message.strip() or "\n" in message:
        raise ValueError(f"warning message must be one non-empty line, got {message!r}")
    return {"code": code, "message": message.strip(), **{k: _plain(v) for k, v in values.items()}}


def print_warnings(entries: Iterable[Mapping[str, Any]], caught: Sequence[Any] = (), *,
                   skip_source: str | None = None, file: TextIO | None = None) -> None:
    """Print ``warning: <message>`` for each entry (except those whose ``source`` is
    ``skip_source``), then for each caught Python warning (``warnings.catch_warnings(record=True)``)
    whose message was not printed yet; stderr by default."""
    file = sys.stderr if file is None else file
    seen = set()
    for entry in entries:
        seen.add(entry["message"])
        if skip_source is None or entry.get("source") != skip_source:
            print(f"warning: {entry['message']}", file=file)
    for w in caught:
        message = str(w.message)
        if message not in seen:
            seen.add(message)
            print(f"warning: {message}", file=file)
