"""The sweep grid: settings, validation, the sweep file, and the expansion into seeded runs.

A sweep is the Cartesian product

    fps  x  condition  x  replica

where a *condition* is a tracking accuracy ``sigma_cm`` (direct mode: Gaussian position noise
of that standard deviation, cm, per lab axis) or a camera setup (video mode: rig kind,
resolution, exposure, sensor noise). Every run gets its own seed, derived deterministically
from the master seed and the run's grid values (not its index) through
:class:`numpy.random.SeedSequence`, so a run's data do not depend on which other runs exist,
on the executor, or on the order runs finish in.
"""

from __future__ import annotations

import json
import math
import tomllib
import zlib
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path
from typing import Any

import numpy as np

from dynamics import FITTABLE_NAMES, LITERATURE, REFERENCE_THROW, STATE_NAMES, canonical_name

#: The seed thesis's frame-rate list (Sec. 5; its "600" and "7" read as 60 and 7.5), fps.
THESIS_FPS: tuple[float, ...] = (300.0, 150.0, 100.0, 60.0, 30.0, 20.0, 12.0, 7.5, 6.0, 4.0, 3.0)
#: The thesis's assumed tracking error, cm.
THESIS_SIGMA_CM: tuple[float, ...] = (5.0,)
#: Default free parameters (the thesis's four).
DEFAULT_FREE: tuple[str, ...] = ("CL0", "CLa", "CD0", "CDa")
#: Default recovery target: relative posterior sigma (sigma / |truth|) for every free parameter.
DEFAULT_TARGET = 0.05
MODES = ("direct", "video")
RIG_KINDS = ("single", "stereo")

#: Keys a sweep file (TOML or JSON) may hold; anything else is rejected.
SWEEP_FILE_KEYS = (
    "mode", "fps", "sigma_cm", "rig", "resolution", "exposure", "sensor_noise", "replicas",
    "free", "coefficients", "throw", "duration", "seed", "walkers", "steps", "target",
    "attitude", "attitude_sigma_deg",
)
#: Direct mode's default accuracy of the measured attitude (deg per angle, with ``attitude``):
#: the raw attitudes of rendered stereo footage at 120 fps (``docs/attitude.md``).
ATTITUDE_SIGMA_DEG = 0.3


@dataclass(frozen=True)
class CameraSetup:
    """One camera setup of a video-mode sweep.

    Parameters
    ----------
    rig : {"single", "stereo"}
        Rig kind, built by ``synthetic_video.rigs``.
    resolution : (int, int) or None
        Image width, height in pixels (None: the rig's default).
    exposure : float or None
        Shutter-open time per frame, s (None: the rig's default; motion blur grows with it).
    sensor_noise : float or None
        Sensor noise standard deviation, 8-bit grey levels (None: the renderer's default).
    """

    rig: str = "stereo"
    resolution: tuple[int, int] | None = None
    exposure: float | None = None
    sensor_noise: float | None = None

    @property
    def name(self) -> str:
        """A short stable label, e.g. ``stereo`` or ``single_1280x720_exp0.002_noise2``."""
        parts = [self.rig]
        if self.resolution is not None:
            parts.append(f"{self.resolution[0]}x{self.resolution[1]}")
        if self.exposure is not None:
            parts.append(f"exp{self.exposure:g}")
        if self.sensor_noise is not None:
            parts.append(f"noise{self.sensor_noise:g}")
        return "_".join(parts)


@dataclass(frozen=True)
class SweepConfig:
    """Everything that decides a sweep's runs (the identity stored in ``sweep.json``).

    Parameters
    ----------
    mode : {"direct", "video"}
    fps : tuple of float
        Camera frame rates, frames/s; frame k is taken at ``k / fps`` s after release.
    sigma_cm : tuple of float
        Direct mode: tracking accuracies, cm (Gaussian noise per lab axis). Empty in video mode.
    setups : tuple of CameraSetup
        Video mode: camera setups. Empty in direct mode.
    replicas : int
        Independent noise realisations per grid point.
    free : tuple of str
        Fitted coefficients (Hummel names).
    coefficients : str
        Literature set that generates the data and fixes the non-free coefficients.
    throw : dict
        Initial state (twelve named fields, lab frame, SI); known in direct mode.
    duration : float
        Observation window, s (the reference throw lands at about 2.16 s).
    seed : int
        Master seed.
    walkers, steps : int
        emcee walkers and fixed chain length per run.
    attitude : bool
        Fit the disc's measured attitude (roll, pitch) too: in video mode the track's
        (:mod:`tracking.attitude`), in direct mode the true attitude at the camera's timestamps
        with Gaussian noise of ``attitude_sigma_deg`` per angle. False: positions only.
    attitude_sigma_deg : float
        Direct mode with ``attitude``: that noise, deg.
    """

    mode: str = "direct"
    fps: tuple[float, ...] = THESIS_FPS
    sigma_cm: tuple[float, ...] = THESIS_SIGMA_CM
    setups: tuple[CameraSetup, ...] = ()
    replicas: int = 1
    free: tuple[str, ...] = DEFAULT_FREE
    coefficients: str = "seed"
    throw: dict[str, float] = field(default_factory=REFERENCE_THROW.as_dict)
    duration: float = 3.0
    seed: int = 0
    walkers: int = 32
    steps: int = 2000
    attitude: bool = False
    attitude_sigma_deg: float = ATTITUDE_SIGMA_DEG

    def __post_init__(self) -> None:
        validate_config(self)

    def conditions(self) -> list[tuple[float | None, CameraSetup | None]]:
        """The ``(sigma_cm, setup)`` pairs of the grid (one axis is always ``None``)."""
        if self.mode == "direct":
            return [(s, None) for s in self.sigma_cm]
        return [(None, s) for s in self.setups]

    def to_json(self) -> dict[str, Any]:
        """A JSON-ready dict (the form stored in ``sweep.json`` and compared on resume)."""
        d = asdict(self)
        d["fps"] = list(self.fps)
        d["sigma_cm"] = list(self.sigma_cm)
        d["free"] = list(self.free)
        d["setups"] = [
            {**asdict(s), "resolution": None if s.resolution is None else list(s.resolution)}
            for s in self.setups
        ]
        return json.loads(json.dumps(d))


@dataclass(frozen=True)
class RunSpec:
    """One seeded task of a sweep: everything a worker needs to produce one row.

    Attributes
    ----------
    run_id : str
        Stable key of the run (grid values and replica), the resume key in ``runs.csv``.
    point_id : str
        Key of the grid point (``run_id`` without the replica).
    fps : float
    sigma_cm : float or None
    setup : CameraSetup or None
    replica : int
    seed : int
        The run's own seed (reproduces this run alone).
    config : SweepConfig
    """

    run_id: str
    point_id: str
    fps: float
    sigma_cm: float | None
    setup: CameraSetup | None
    replica: int
    seed: int
    config: SweepConfig

    @property
    def condition(self) -> str:
        """Label of the accuracy / camera condition, e.g. ``sigma=5cm`` or ``stereo``."""
        return condition_label(self.sigma_cm, self.setup)


def condition_label(sigma_cm: float | None, setup: CameraSetup | None) -> str:
    """``sigma=<s>cm`` in direct mode, the setup's name in video mode."""
    return setup.name if setup is not None else f"sigma={sigma_cm:g}cm"


def _positive_finite(values: Sequence[float], what: str, *, allow_zero: bool = False) -> None:
    for v in values:
        if not math.isfinite(v) or v < 0 or (v == 0 and not allow_zero):
            bound = ">= 0" if allow_zero else "> 0"
            raise ValueError(f"{what} must be finite and {bound}, got {v:g}")


def validate_config(cfg: SweepConfig) -> None:
    """Raise ``ValueError`` with a message that says what to fix."""
    if cfg.mode not in MODES:
        raise ValueError(f"mode must be one of {', '.join(MODES)}, got {cfg.mode!r}")
    if not cfg.fps:
        raise ValueError("the fps grid is empty; give at least one frame rate (--fps)")
    _positive_finite(cfg.fps, "fps")
    if len(set(cfg.fps)) != len(cfg.fps):
        raise ValueError(f"fps values repeat: {' '.join(f'{f:g}' for f in cfg.fps)}")
    if cfg.mode == "direct":
        if not cfg.sigma_cm:
            raise ValueError("the sigma grid is empty; give at least one accuracy (--sigma-cm)")
        for s in cfg.sigma_cm:
            if not math.isfinite(s) or s <= 0:
                raise ValueError(f"sigma_cm must be finite and > 0 (the likelihood needs it), got {s:g}")
        if len(set(cfg.sigma_cm)) != len(cfg.sigma_cm):
            raise ValueError("sigma_cm values repeat")
        if cfg.setups:
            raise ValueError("camera setups (--rig/--resolution/--exposure/--sensor-noise) "
                             "apply to --mode video only")
    else:
        if cfg.sigma_cm:
            raise ValueError("--sigma-cm applies to --mode direct only; in video mode the "
                             "accuracy is measured from the footage")
        if not cfg.setups:
            raise ValueError("the camera-setup grid is empty; give at least one --rig")
        for s in cfg.setups:
            if s.rig not in RIG_KINDS:
                raise ValueError(f"rig must be one of {', '.join(RIG_KINDS)}, got {s.rig!r}")
            if s.resolution is not None and (len(s.resolution) != 2 or min(s.resolution) <= 0):
                raise ValueError(f"resolution must be WIDTHxHEIGHT with positive sizes, got {s.resolution}")
            if s.exposure is not None:
                _positive_finite([s.exposure], "exposure", allow_zero=True)
            if s.sensor_noise is not None:
                _positive_finite([s.sensor_noise], "sensor_noise", allow_zero=True)
        if len({s.name for s in cfg.setups}) != len(cfg.setups):
            raise ValueError("camera setups repeat")
    if int(cfg.replicas) != cfg.replicas or cfg.replicas < 1:
        raise ValueError(f"replicas must be an integer >= 1, got {cfg.replicas}")
    if not cfg.free:
        raise ValueError("no free parameters; give at least one (--free CL0,CLa,...)")
    bad = [p for p in cfg.free if p not in FITTABLE_NAMES]
    if bad:
        raise ValueError(f"unknown free parameter(s) {', '.join(bad)}; choose from "
                         f"{', '.join(FITTABLE_NAMES)}")
    if len(set(cfg.free)) != len(cfg.free):
        raise ValueError("free parameters repeat")
    if cfg.coefficients not in LITERATURE:
        raise ValueError(f"unknown coefficient set {cfg.coefficients!r}; known: {', '.join(LITERATURE)}")
    truth = LITERATURE[cfg.coefficients]
    zero = [p for p in cfg.free if getattr(truth, p) == 0.0]
    if zero:
        raise ValueError(f"free parameter(s) {', '.join(zero)} are 0 in set {cfg.coefficients!r}: "
                         "a relative sigma is undefined")
    unknown = sorted(set(cfg.throw) - set(STATE_NAMES))
    if unknown:
        raise ValueError(f"unknown throw field(s) {', '.join(unknown)}; expected {' '.join(STATE_NAMES)}")
    if not math.isfinite(cfg.duration) or cfg.duration <= 0:
        raise ValueError(f"duration must be > 0 s, got {cfg.duration:g}")
    if int(cfg.seed) != cfg.seed or cfg.seed < 0:
        raise ValueError(f"seed must be an integer >= 0, got {cfg.seed}")
    if int(cfg.steps) != cfg.steps or cfg.steps < 10:
        raise ValueError(f"steps must be an integer >= 10, got {cfg.steps}")
    if int(cfg.walkers) != cfg.walkers or cfg.walkers < 2 * len(cfg.free):
        raise ValueError(f"walkers must be an integer >= 2 x {len(cfg.free)} free parameters, "
                         f"got {cfg.walkers}")
    if cfg.walkers % 2:
        raise ValueError(f"walkers must be even (emcee's stretch move), got {cfg.walkers}")
    if not isinstance(cfg.attitude, bool):
        raise ValueError(f"attitude must be true or false, got {cfg.attitude!r}")
    if not (math.isfinite(cfg.attitude_sigma_deg) and cfg.attitude_sigma_deg > 0):
        raise ValueError(f"attitude_sigma_deg must be a positive number of degrees, got "
                         f"{cfg.attitude_sigma_deg!r}")


def parse_targets(items: Mapping[str, Any] | Sequence[str] | None, free: Sequence[str]
                  ) -> dict[str, float]:
    """Relative-sigma targets per free parameter, defaults :data:`DEFAULT_TARGET`.

    ``items`` is a mapping or ``"P=V"`` strings (``V`` a fraction, e.g. ``CL0=0.05``).
    """
    out = {p: DEFAULT_TARGET for p in free}
    if items is None:
        return out
    pairs = items.items() if isinstance(items, Mapping) else [_split_pair(s) for s in items]
    for key, value in pairs:
        name = canonical_name(str(key))
        if name not in free:
            raise ValueError(f"target for {key!r}, which is not a free parameter ({', '.join(free)})")
        try:
            v = float(value)
        except (TypeError, ValueError):
            raise ValueError(f"target {key}={value!r} must be a number (a relative sigma)") from None
        if not math.isfinite(v) or v <= 0:
            raise ValueError(f"target {key}={value} must be a relative sigma > 0")
        out[name] = v
    return out


def _split_pair(text: str) -> tuple[str, str]:
    if "=" not in text:
        raise ValueError(f"target {text!r} must look like P=V, e.g. CL0=0.05")
    k, v = text.split("=", 1)
    return k.strip(), v.strip()


def parse_resolution(text: str | Sequence[int]) -> tuple[int, int]:
    """``"1280x720"`` or ``[1280, 720]`` -> ``(1280, 720)``."""
    if isinstance(text, str):
        try:
            w, h = (int(v) for v in text.lower().split("x"))
        except ValueError:
            raise ValueError(f"resolution {text!r} must look like 1280x720") from None
        return (w, h)
    vals = tuple(int(v) for v in text)
    if len(vals) != 2:
        raise ValueError(f"resolution {text!r} must be [width, height]")
    return vals  # type: ignore[return-value]


def load_sweep_file(path: str | Path) -> dict[str, Any]:
    """Read a TOML (``.toml``) or JSON sweep file; unknown keys raise ``ValueError``."""
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"sweep file {path} does not exist")
    try:
        if path.suffix.lower() == ".toml":
            data = tomllib.loads(path.read_text())
        else:
            data = json.loads(path.read_text())
    except (tomllib.TOMLDecodeError, json.JSONDecodeError) as exc:
        raise ValueError(f"sweep file {path}: {exc}") from None
    if not isinstance(data, dict):
        raise ValueError(f"sweep file {path} must hold a table/object of settings")
    unknown = sorted(set(data) - set(SWEEP_FILE_KEYS))
    if unknown:
        raise ValueError(f"sweep file {path}: unknown key(s) {', '.join(unknown)}; "
                         f"allowed: {', '.join(SWEEP_FILE_KEYS)}")
    return data


def _as_list(value: Any) -> list[Any]:
    if value is None:
        return []
    if isinstance(value, (list, tuple)):
        return list(value)
    return [value]


def build_config(settings: Mapping[str, Any]) -> tuple[SweepConfig, dict[str, float]]:
    """A validated :class:`SweepConfig` and the targets from sweep-file-style settings.

    Keys as in :data:`SWEEP_FILE_KEYS`; absent keys take the defaults (the thesis setup).
    Camera-setup keys (``rig``, ``resolution``, ``exposure``, ``sensor_noise``) are lists whose
    Cartesian product forms the setup grid.
    """
    unknown = sorted(set(settings) - set(SWEEP_FILE_KEYS))
    if unknown:
        raise ValueError(f"unknown setting(s) {', '.join(unknown)}")
    s = {k: v for k, v in settings.items() if v is not None}
    mode = str(s.get("mode", "direct"))
    kw: dict[str, Any] = {"mode": mode}
    if "fps" in s:
        kw["fps"] = tuple(float(v) for v in _as_list(s["fps"]))
    video_keys = [k for k in ("rig", "resolution", "exposure", "sensor_noise") if k in s]
    if mode == "video":
        kw["sigma_cm"] = tuple(float(v) for v in _as_list(s["sigma_cm"])) if "sigma_cm" in s else ()
        rigs = [str(r) for r in _as_list(s.get("rig", ["stereo"]))]
        res = [parse_resolution(r) for r in _as_list(s.get("resolution"))] or [None]
        exp = [float(v) for v in _as_list(s.get("exposure"))] or [None]
        noi = [float(v) for v in _as_list(s.get("sensor_noise"))] or [None]
        kw["setups"] = tuple(CameraSetup(rig=r, resolution=w, exposure=e, sensor_noise=n)
                             for r in rigs for w in res for e in exp for n in noi)
    else:
        if "sigma_cm" in s:
            kw["sigma_cm"] = tuple(float(v) for v in _as_list(s["sigma_cm"]))
        if video_keys:
            raise ValueError(f"{', '.join(video_keys)} apply to mode video only")
    if "free" in s:
        free = s["free"]
        items = free.split(",") if isinstance(free, str) else _as_list(free)
        kw["free"] = tuple(canonical_name(str(p).strip()) for p in items if str(p).strip())
        if not kw["free"]:
            raise ValueError("no free parameters; give at least one (--free CL0,CLa,...)")
    if "attitude" in s:
        if not isinstance(s["attitude"], bool):
            raise ValueError(f"attitude must be true or false, got {s['attitude']!r}")
        kw["attitude"] = s["attitude"]
    for key, conv in (("replicas", int), ("seed", int), ("walkers", int), ("steps", int),
                      ("duration", float), ("coefficients", str), ("attitude_sigma_deg", float)):
        if key in s:
            try:
                kw[key] = conv(s[key])
            except (TypeError, ValueError):
                raise ValueError(f"{key} must be a {conv.__name__}, got {s[key]!r}") from None
    if "throw" in s:
        throw = s["throw"]
        if not isinstance(throw, Mapping):
            raise ValueError("throw must be a table of named initial-state fields (x ... dgamma)")
        unknown = sorted(set(throw) - set(STATE_NAMES))
        if unknown:
            raise ValueError(f"unknown throw field(s) {', '.join(unknown)}; "
                             f"expected {' '.join(STATE_NAMES)}")
        kw["throw"] = {**REFERENCE_THROW.as_dict(), **{k: float(v) for k, v in throw.items()}}
    cfg = SweepConfig(**kw)
    targets = parse_targets(s.get("target"), cfg.free)
    return cfg, targets


def config_from_json(data: Mapping[str, Any]) -> SweepConfig:
    """Inverse of :meth:`SweepConfig.to_json`."""
    names = {f.name for f in fields(SweepConfig)}
    kw = {k: v for k, v in data.items() if k in names}
    kw["fps"] = tuple(kw.get("fps", ()))
    kw["sigma_cm"] = tuple(kw.get("sigma_cm", ()))
    kw["free"] = tuple(kw.get("free", ()))
    kw["setups"] = tuple(
        CameraSetup(rig=s["rig"], resolution=None if s["resolution"] is None else tuple(s["resolution"]),
                    exposure=s["exposure"], sensor_noise=s["sensor_noise"])
        for s in kw.get("setups", ())
    )
    return SweepConfig(**kw)


def run_seed(master_seed: int, point_id: str, replica: int) -> int:
    """The seed of one run: ``SeedSequence(master, spawn_key=(crc32(point_id), replica))``.

    Depends on the grid values (through ``point_id``) and the replica only.
    """
    ss = np.random.SeedSequence(int(master_seed), spawn_key=(zlib.crc32(point_id.encode()), int(replica)))
    return int(ss.generate_state(1, dtype=np.uint32)[0])


def point_key(fps: float, sigma_cm: float | None, setup: CameraSetup | None) -> str:
    """Stable key of a grid point, e.g. ``fps=100|sigma=5cm``."""
    return f"fps={fps:g}|{condition_label(sigma_cm, setup)}"


def expand(cfg: SweepConfig) -> list[RunSpec]:
    """All runs of the sweep, in grid order (condition, then fps as given, then replica)."""
    specs = []
    for sigma, setup in cfg.conditions():
        for fps in cfg.fps:
            pid = point_key(fps, sigma, setup)
            for r in range(cfg.replicas):
                specs.append(RunSpec(run_id=f"{pid}|rep={r}", point_id=pid, fps=float(fps),
                                     sigma_cm=sigma, setup=setup, replica=r,
                                     seed=run_seed(cfg.seed, pid, r), config=cfg))
    return specs


#: The ``--quick`` grids (sweep-file keys): a few thesis frame rates spanning "recovered" to
#: "not identifiable", one replica, a short chain -- about a minute on two cores.
QUICK_SETTINGS: dict[str, dict[str, Any]] = {
    "direct": {"fps": [300.0, 100.0, 30.0, 12.0, 6.0, 3.0], "sigma_cm": [5.0, 20.0], "steps": 400},
    "video": {"fps": [30.0, 12.0], "rig": ["stereo"], "resolution": ["960x540"], "free": ["CL0", "CD0"],
              "duration": 2.5, "walkers": 28, "steps": 200},
}
