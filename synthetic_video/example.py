"""The built-in example footage (package data, made by ``scripts/make_example.py``)."""

from __future__ import annotations

from pathlib import Path

EXAMPLE_DIR = Path(__file__).resolve().parent / "example"


def example_dir() -> Path:
    """Folder of the built-in example render (``cam0.mp4``, ``cam1.mp4``, ``rig.json``, ...).

    Holds ``cam0.mp4``, ``cam1.mp4``, ``rig.json``, ``truth.csv`` and ``render.rrd``: a 2.5 s
    stereo render of :data:`dynamics.REFERENCE_THROW` at 1280x720, 120 fps (see
    ``scripts/make_example.py`` for every setting). Raises ``FileNotFoundError`` if missing.
    """
    if not (EXAMPLE_DIR / "rig.json").is_file():
        raise FileNotFoundError(f"example footage missing from {EXAMPLE_DIR}; run scripts/make_example.py")
    return EXAMPLE_DIR
