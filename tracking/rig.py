"""Camera rigs and the rig JSON file (OpenCV conventions, see ``DESIGN.md``).

::

    {"cameras": [{"name": "cam0", "image_size": [1920, 1080],
      "K": [[fx, 0, cx], [0, fy, cy], [0, 0, 1]], "dist": [k1, k2, p1, p2, k3],
      "R": [[...], [...], [...]], "t": [tx, ty, tz],
      "fps": 120.0, "exposure": 0.002, "time_offset": 0.0, "video": "cam0.mp4"}]}

``video`` is relative to the rig file; ``exposure``, ``time_offset`` and ``video`` optional.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from .camera import Camera


@dataclass(frozen=True)
class Rig:
    """One or more calibrated cameras.

    ``base_dir`` is the folder the rig file was read from (videos are relative to it).
    """

    cameras: tuple[Camera, ...]
    base_dir: Path | None = None

    def __post_init__(self) -> None:
        cams = tuple(self.cameras)
        if not cams:
            raise ValueError("a rig needs at least one camera")
        names = [c.name for c in cams]
        dup = sorted({n for n in names if names.count(n) > 1})
        if dup:
            raise ValueError(f"rig camera names must be unique; repeated: {', '.join(dup)}")
        object.__setattr__(self, "cameras", cams)

    def __len__(self) -> int:
        return len(self.cameras)

    def __iter__(self):
        return iter(self.cameras)

    def __getitem__(self, key: int | str) -> Camera:
        if isinstance(key, str):
            for c in self.cameras:
                if c.name == key:
                    return c
            raise KeyError(f"no camera named {key!r} in the rig ({', '.join(self.names)})")
        return self.cameras[key]

    @property
    def names(self) -> list[str]:
        return [c.name for c in self.cameras]

    def video_path(self, camera: Camera | str) -> Path | None:
        """Absolute path of a camera's video, resolved against the rig's folder."""
        cam = self[camera] if isinstance(camera, str) else camera
        if cam.video is None:
            return None
        p = Path(cam.video)
        return p if p.is_absolute() or self.base_dir is None else self.base_dir / p

    def to_dict(self) -> dict[str, Any]:
        return {"cameras": [c.to_dict() for c in self.cameras]}

    @classmethod
    def from_dict(cls, d: Any, *, base_dir: Path | None = None) -> Rig:
        if not isinstance(d, dict) or "cameras" not in d:
            raise ValueError('rig must be a JSON object with a "cameras" list')
        unknown = sorted(set(d) - {"cameras"})
        if unknown:
            raise ValueError(f"rig: unknown top-level field(s) {', '.join(unknown)}")
        if not isinstance(d["cameras"], list):
            raise ValueError('rig: "cameras" must be a list')
        return cls(tuple(Camera.from_dict(c) for c in d["cameras"]), base_dir=base_dir)


def load_rig(path: str | os.PathLike) -> Rig:
    """Read and validate a rig JSON file; errors are ``ValueError`` naming the problem."""
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"rig file {path} does not exist")
    try:
        data = json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise ValueError(f"rig file {path} is not valid JSON: {exc}") from None
    try:
        return Rig.from_dict(data, base_dir=path.resolve().parent)
    except ValueError as exc:
        raise ValueError(f"rig file {path}: {exc}") from None


def save_rig(rig: Rig, path: str | os.PathLike) -> None:
    """Write a rig JSON file (pretty-printed)."""
    Path(path).write_text(json.dumps(rig.to_dict(), indent=2) + "\n")
