"""The ``field`` scene: a real-world look for rendered footage, with truth for every effect.

:class:`FieldScene` names the knobs (see ``docs/scenes.md``); this module holds the models that
vary with time and do not depend on the thrower or the people:

* the light: mains flicker of floodlights (light at twice the mains frequency, averaged over
  each row's exposure, so it aliases at the frame rate) times a slow auto-exposure drift;
* camera jitter: a tripod in wind, a smooth random image shift of a few hertz per camera;
* swaying foliage: the tree line's pixels displaced sideways, more towards the tree tops;
* disc colours and their contrast against a background.

Colours are RGB, 0-255 DN; luma is BT.601 ``Y' = 0.299 R + 0.587 G + 0.114 B`` (what a
decoder's Y plane holds, before the limited-range offset).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Any

import cv2
import numpy as np

from .disc_image import BODY_RGB, RIM_RGB
from .scene import BackgroundLook

LIGHTINGS: tuple[str, ...] = ("day", "night")
STYLES: tuple[str, ...] = ("backhand", "forehand")

#: Named disc colours: (body, rim band), RGB DN. ``orange`` has luma ~13 above the field's mean
#: grass and an RGB distance of ~130 from it (the body shaded by 0.96).
DISC_COLOURS: dict[str, tuple[tuple[float, float, float], tuple[float, float, float]]] = {
    "white": (tuple(float(c) for c in BODY_RGB), tuple(float(c) for c in RIM_RGB)),
    "orange": ((205.0, 86.0, 22.0), (190.0, 78.0, 20.0)),
}
LUMA = np.array([0.299, 0.587, 0.114])

_NIGHT_LOOK = dict(grass_rgb=(58.0, 84.0, 40.0), tree_rgb=(9.0, 12.0, 9.0), sky_low_rgb=(16.0, 18.0, 26.0),
                   sky_high_rgb=(5.0, 6.0, 11.0), cloud_rgb=(24.0, 24.0, 28.0), cloud=0.3,
                   haze_rgb=(14.0, 16.0, 18.0), ambient=0.22,
                   pools=((2.0, -1.0, 7.0, 1.0), (11.0, -1.5, 8.0, 0.9), (20.0, 2.0, 9.0, 0.6)))


def luma(rgb: Any) -> np.ndarray:
    """BT.601 luma of RGB values (..., 3), DN."""
    return np.asarray(rgb, dtype=np.float64) @ LUMA


def contrast(rgb: Any, background: Any) -> tuple[float, float]:
    """Luma difference ``Y'(rgb) - Y'(background)`` and RGB distance ``|rgb - background|``, DN."""
    a, b = np.asarray(rgb, dtype=np.float64), np.asarray(background, dtype=np.float64)
    return float(luma(a) - luma(b)), float(np.linalg.norm(a - b))


def _unit_sines(rng: np.random.Generator, n: int, f_lo: float, f_hi: float
                ) -> tuple[np.ndarray, np.ndarray]:
    return rng.uniform(f_lo, f_hi, n), rng.uniform(0.0, 2.0 * np.pi, n)


def _sines(t: np.ndarray, freqs: np.ndarray, phases: np.ndarray) -> np.ndarray:
    """Unit-rms sum of sinusoids: ``sqrt(2/n) sum_k cos(2 pi f_k t + p_k)`` at times ``t``."""
    t = np.asarray(t, dtype=np.float64)
    return math.sqrt(2.0 / len(freqs)) * np.cos(2 * np.pi * t[..., None] * freqs + phases).sum(-1)


@dataclass(frozen=True, kw_only=True)
class FieldScene:
    """A field as phones and tripods film it (``render_throw(..., scene="field", field=...)``).

    Every effect has a knob; 0 turns it off. Deterministic from ``render_throw``'s ``seed``.

    Attributes
    ----------
    lighting : {"day", "night"}
        ``day``: sunlit grass, sky and tree line. ``night``: dark sky, grass lit in pools by
        floodlights (use :meth:`night` for the matching flicker and disc).
    stripe_contrast : float
        Mowing-stripe brightness amplitude, fraction of the grass level (clean scene 0.05).
    stripe_width : float
        Mowing-stripe width, m (stripes run along x).
    grass_texture : float
        Scale of the grass's multi-scale brightness texture (clean scene 1).
    tree_cover : float
        Fraction of the horizon behind a tree line, 0-1 (elsewhere the sky meets the grass).
    foliage_sway : float
        Sway amplitude of the tree tops, degrees of view angle (0.1 deg ~ 2 px at 1080p).
    sway_hz : float
        Main sway frequency, Hz.
    flicker : float
        Modulation depth of the light, 0-1 (0 off; floodlights ~0.2-0.5): the light is
        ``1 + flicker cos(2 pi (2 mains_hz) t + phase)``.
    mains_hz : float
        Mains frequency, Hz (50 or 60; the light flickers at twice it).
    exposure_drift : float
        Auto-exposure drift, rms of the log gain (0.03 = 3 %).
    drift_time : float
        Typical period of the drift, s.
    thrower : bool
        A thrower holds the disc before release and follows through after; the clip then
        starts ``hold`` s before release (negative flight times).
    hold : float
        Time in the clip before release, s (>= 0).
    style : {"backhand", "forehand"}
        Throw of a right-handed thrower. Seen from the standard rigs (cameras at +y) a
        backhand thrower faces the camera with the disc in front of the body; a forehand
        thrower's body is between the camera and the wind-up.
    people : int or array (n, 4)
        People walking across: a count (random lines ``people_y``, 1.0-1.8 m/s) or explicit
        paths, rows ``(x0, y0, vx, vy)`` (m at t = 0, m/s).
    people_y : (float, float)
        Range of walking lines y for a count of people, m (default: between the standard
        rigs' cameras at y = 8-9 m and the flight near y = 0, so they pass in front of it).
    jitter : float
        Camera shake, rms image shift per axis, px (smooth, 1-8 Hz; 0 off).
    disc : str or (3,) floats
        Disc colour: a name in :data:`DISC_COLOURS` or an RGB body colour (rim 7 % darker).
    """

    lighting: str = "day"
    stripe_contrast: float = 0.12
    stripe_width: float = 3.0
    grass_texture: float = 1.0
    tree_cover: float = 0.6
    foliage_sway: float = 0.1
    sway_hz: float = 0.7
    flicker: float = 0.0
    mains_hz: float = 50.0
    exposure_drift: float = 0.06
    drift_time: float = 3.0
    thrower: bool = True
    hold: float = 0.5
    style: str = "backhand"
    people: Any = 2
    people_y: tuple[float, float] = (1.5, 5.5)
    jitter: float = 0.4
    disc: Any = "orange"

    def __post_init__(self) -> None:
        if self.lighting not in LIGHTINGS:
            raise ValueError(f"lighting must be one of {', '.join(LIGHTINGS)}, got {self.lighting!r}")
        if self.style not in STYLES:
            raise ValueError(f"style must be one of {', '.join(STYLES)}, got {self.style!r}")
        for name, lo, hi in (("stripe_contrast", 0, 0.5), ("grass_texture", 0, 4), ("tree_cover", 0, 1),
                             ("flicker", 0, 1),
                             ("foliage_sway", 0, 5), ("exposure_drift", 0, 1), ("jitter", 0, 50),
                             ("hold", 0, 10)):
            v = float(getattr(self, name))
            if not (math.isfinite(v) and lo <= v <= hi):
                raise ValueError(f"{name} must be in [{lo}, {hi}], got {getattr(self, name)}")
        for name in ("stripe_width", "sway_hz", "mains_hz", "drift_time"):
            v = float(getattr(self, name))
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"{name} must be > 0, got {getattr(self, name)}")
        self.people_paths()
        lo, hi = (float(v) for v in self.people_y)
        if not lo <= hi:
            raise ValueError(f"people_y must be (low, high) in m, got {self.people_y}")
        self.disc_colours()

    @classmethod
    def night(cls, **changes: Any) -> FieldScene:
        """Floodlit grass at night: a white disc, 30 % flicker, no foliage sway (still air)."""
        return cls(**{"lighting": "night", "flicker": 0.3, "disc": "white", "foliage_sway": 0.0,
                      "tree_cover": 1.0, **changes})

    def with_(self, **changes: Any) -> FieldScene:
        """A copy with knobs changed (validated again)."""
        return replace(self, **changes)

    # ---- what the knobs mean -------------------------------------------------------------
    def look(self) -> BackgroundLook:
        """The static field (:func:`synthetic_video.scene.background_layers`)."""
        night = _NIGHT_LOOK if self.lighting == "night" else {}
        return BackgroundLook(stripe_contrast=self.stripe_contrast, stripe_width=self.stripe_width,
                              texture=self.grass_texture, tree_cover=self.tree_cover, haze=0.15, **night)

    def disc_colours(self) -> tuple[np.ndarray, np.ndarray]:
        """Body and rim colours (3,) of the disc, RGB DN."""
        if isinstance(self.disc, str):
            if self.disc not in DISC_COLOURS:
                raise ValueError(f"disc colour must be one of {', '.join(DISC_COLOURS)} or R,G,B, "
                                 f"got {self.disc!r}")
            body, rim = DISC_COLOURS[self.disc]
            return np.array(body), np.array(rim)
        try:
            body = np.asarray(self.disc, dtype=np.float64).reshape(3)
        except (TypeError, ValueError):
            raise ValueError(f"disc colour must be a name or 3 values R,G,B in 0-255, "
                             f"got {self.disc!r}") from None
        if not np.all((body >= 0) & (body <= 255)):
            raise ValueError(f"disc colour values must be in 0-255, got {self.disc!r}")
        return body, 0.93 * body

    def people_paths(self) -> np.ndarray | int:
        """The explicit paths (n, 4) of ``people``, or their count."""
        if isinstance(self.people, (int, np.integer)) and not isinstance(self.people, bool):
            if self.people < 0:
                raise ValueError(f"people must be >= 0, got {self.people}")
            return int(self.people)
        try:
            p = np.asarray(self.people, dtype=np.float64)
        except (TypeError, ValueError):
            p = np.empty(0)
        if p.ndim != 2 or p.shape[1] != 4 or not np.all(np.isfinite(p)):
            raise ValueError("people must be a count or rows (x0, y0, vx, vy) in m and m/s")
        return p

    def gain(self, times: Any, *, exposure: float, seed: int = 0, camera: int = 0) -> np.ndarray:
        """Brightness gain (1 = nominal) of what a camera captures at ``times`` (s of flight).

        ``gain = flicker(t) * drift(t)`` with the light averaged over the exposure window
        ``[t - e/2, t + e/2]``::

            flicker(t) = 1 + m sinc(2 f e) cos(2 pi (2 f) t + phase)     (sinc(x) = sin(pi x)/(pi x))
            drift(t)   = exp(sigma n(t)),  n: unit-rms sum of 4 sinusoids, periods ~drift_time

        with ``m = flicker``, ``f = mains_hz``, ``e = exposure``, ``sigma = exposure_drift``. The
        flicker phase is the scene's (all cameras see the same lamps); the drift is per camera.
        """
        t = np.asarray(times, dtype=np.float64)
        g = np.ones_like(t)
        if self.flicker > 0:
            phase = np.random.default_rng([seed, 50, 60]).uniform(0, 2 * np.pi)
            f = 2.0 * self.mains_hz
            g = g * (1.0 + self.flicker * np.sinc(f * exposure) * np.cos(2 * np.pi * f * t + phase))
        if self.exposure_drift > 0:
            rng = np.random.default_rng([seed, camera, 777])
            freqs, phases = _unit_sines(rng, 4, 0.5 / self.drift_time, 1.5 / self.drift_time)
            g = g * np.exp(self.exposure_drift * _sines(t, freqs, phases))
        return g

    def shake(self, times: Any, *, seed: int = 0, camera: int = 0) -> np.ndarray:
        """Camera-jitter image shift (n, 2), px, at ``times`` (s): ``jitter`` rms per axis.

        Each axis is a unit-rms sum of 5 sinusoids of 1-8 Hz (a tripod in wind), per camera,
        quantised to 1/32 px (the sub-pixel grid of OpenCV's bilinear warp, so the shift the
        frame shows is exactly this one).
        """
        t = np.asarray(times, dtype=np.float64).reshape(-1)
        if self.jitter <= 0:
            return np.zeros((len(t), 2))
        rng = np.random.default_rng([seed, camera, 4242])
        out = np.column_stack([self.jitter * _sines(t, *_unit_sines(rng, 5, 1.0, 8.0)) for _ in range(2)])
        return np.round(out * 32.0) / 32.0

    def jitter_margin(self) -> int:
        """Canvas margin, px, that any shift of :meth:`shake` stays inside (peak <= 3.17 rms)."""
        return int(math.ceil(3.2 * self.jitter)) + 1 if self.jitter > 0 else 0


class Foliage:
    """Sways the tree line of a background: pixels move sideways, more towards the tree tops.

    The displacement of a pixel at elevation fraction ``h`` (0 at the horizon, 1 at its
    tree top, above it 1) is ``A h^2 w(x, t)``, ``A = foliage_sway`` (deg) in px, with
    ``w = 0.75 sin(2 pi f t + p1(x)) + 0.25 sin(2 pi 2.3 f t + p2(x))``, ``p1, p2`` phases that
    vary smoothly along the image rows (trees sway out of step).

    Parameters
    ----------
    trees, tree_frac : ndarray (H, W)
        From :func:`synthetic_video.scene.background_layers`.
    scene : FieldScene
    fx : float
        Focal length, px (converts degrees to pixels).
    seed : int
    """

    def __init__(self, trees: np.ndarray, tree_frac: np.ndarray, scene: FieldScene, fx: float, *,
                 seed: int = 0) -> None:
        amp = math.radians(scene.foliage_sway) * fx
        rows = np.flatnonzero(trees.any(axis=1))
        self.rows = (0, 0)
        if amp <= 0 or len(rows) == 0:
            return
        h, w = trees.shape
        pad = int(math.ceil(amp)) + 2
        y0, y1 = max(int(rows[0]) - pad, 0), min(int(rows[-1]) + 1 + pad, h)
        self.rows = (y0, y1)
        self.amp = (amp * tree_frac[y0:y1] ** 2).astype(np.float32)
        self.x = np.tile(np.arange(w, dtype=np.float32), (y1 - y0, 1))
        self.y = np.tile(np.arange(y0, y1, dtype=np.float32)[:, None], (1, w))
        rng = np.random.default_rng([seed, 31337])
        knots = rng.uniform(0, 2 * np.pi, (2, w // 40 + 3))
        xs = np.arange(w) / 40.0
        self.phases = [np.interp(xs, np.arange(knots.shape[1]), k) for k in knots]
        self.freq = scene.sway_hz

    def apply(self, image: np.ndarray, background: np.ndarray, t: float) -> None:
        """Write the swayed tree band of ``background`` at time ``t`` (s) into ``image``."""
        y0, y1 = self.rows
        if y1 <= y0:
            return
        wave = (0.75 * np.sin(2 * np.pi * self.freq * t + self.phases[0])
                + 0.25 * np.sin(2 * np.pi * 2.3 * self.freq * t + self.phases[1])).astype(np.float32)
        cv2.remap(background, self.x - self.amp * wave[None, :], self.y, cv2.INTER_LINEAR,
                  dst=image[y0:y1], borderMode=cv2.BORDER_REPLICATE)
