"""Warnings for the user, as ``track.json`` and ``posterior.json`` carry them."""

from __future__ import annotations

from typing import Any


def warning(code: str, message: str, **values: Any) -> dict[str, Any]:
    """One warning: ``{"code": code, "message": message, **values}``.

    ``code`` is a snake_case id prefixed by what it is about (e.g. ``camera_motion``);
    ``message`` is one line that says what to check; ``values`` are optional numbers.
    """
    return {"code": code, "message": message, **values}
