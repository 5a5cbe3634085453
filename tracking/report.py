"""Warnings of a command's outputs, in the project's shared form.

Each warning is a dict ``{"code": "<snake_case id>", "message": "<one line that says what to
check>", ...numbers}``; commands print each as ``warning: <message>`` on stderr and store the
list under ``"warnings"`` in their JSON output.
"""

from __future__ import annotations

from typing import Any


def warning(code: str, message: str, **values: Any) -> dict[str, Any]:
    """One warning entry: ``{"code": code, "message": message, **values}``."""
    if not code or not code.replace("_", "").isalnum() or code.lower() != code:
        raise ValueError(f"warning code must be a snake_case id, got {code!r}")
    return {"code": code, "message": " ".join(str(message).split()), **values}
