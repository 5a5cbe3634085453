"""Priors on the fitted parameters: flat (bounded) or Gaussian, one per parameter.

The default flat bounds (:data:`DEFAULT_BOUNDS`, prior set ``"default"``) cover every shipped
coefficient set (:data:`dynamics.LITERATURE`) with margin and keep the model physical: drag
positive at every angle of attack, lift growing with it, damping moments that damp. Each bound
and its reason is in ``docs/priors.md``. The seed thesis's box (section 3.2: flat with |CL0|,
|CD0|, |CDa| < 1 and |CLa| < 10) is the prior set ``"thesis"`` (:data:`PRIOR_SETS`).
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from dynamics import canonical_name

#: Flat default bounds (low, high) per coefficient (the reasons: ``docs/priors.md``). The
#: drag ``CD = CD0 + CDa (alpha - alpha0)^2`` is positive at every angle of attack exactly when
#: ``CD0 > 0`` and ``CDa >= 0``; lift grows with alpha (``CLa > 0``); pitch and roll damping
#: and the spin-down moment oppose their rates (``CMq, CRp, CNr < 0``).
DEFAULT_BOUNDS: dict[str, tuple[float, float]] = {
    "CL0": (-1.0, 1.0), "CLa": (0.0, 10.0), "CD0": (0.0, 1.0), "CDa": (0.0, 5.0),
    "CM0": (-1.0, 1.0), "CMa": (-10.0, 10.0), "CMq": (-1.0, 0.0),
    "CRr": (-1.0, 1.0), "CRp": (-1.0, 0.0), "CNr": (-1.0, 0.0),
}
#: The seed thesis's box (section 3.2) for the lift/drag four, and (-1, 1) or (-10, 10) of
#: either sign for the moments. It excludes ``potts_crowther``, ``yasuda`` and
#: ``stilley_carstens`` (CDa > 1) and allows negative drag.
THESIS_BOUNDS: dict[str, tuple[float, float]] = {
    "CL0": (-1.0, 1.0), "CLa": (-10.0, 10.0), "CD0": (-1.0, 1.0), "CDa": (-1.0, 1.0),
    "CM0": (-1.0, 1.0), "CMa": (-10.0, 10.0), "CMq": (-1.0, 1.0),
    "CRr": (-1.0, 1.0), "CRp": (-1.0, 1.0), "CNr": (-1.0, 1.0),
}
#: Named flat prior sets for the coefficients (``fit(prior_set=...)``, ``--prior NAME``).
PRIOR_SETS: dict[str, dict[str, tuple[float, float]]] = {
    "default": DEFAULT_BOUNDS, "thesis": THESIS_BOUNDS,
}


@dataclass(frozen=True)
class Prior:
    """A one-dimensional prior.

    Parameters
    ----------
    kind : {"flat", "gaussian"}
    low, high : float
        Support (flat: the bounds; gaussian: an optional truncation, default unbounded).
    mean, sigma : float
        Gaussian centre and width (ignored for flat).
    """

    kind: str
    low: float = -math.inf
    high: float = math.inf
    mean: float = 0.0
    sigma: float = 1.0

    def __post_init__(self) -> None:
        if self.kind not in ("flat", "gaussian"):
            raise ValueError(f"prior kind must be 'flat' or 'gaussian', got {self.kind!r}")
        if not self.low < self.high:
            raise ValueError(f"prior needs low < high, got low={self.low}, high={self.high}")
        if self.kind == "flat" and not (math.isfinite(self.low) and math.isfinite(self.high)):
            raise ValueError("a flat prior needs finite low and high bounds")
        if self.kind == "gaussian" and not (math.isfinite(self.mean) and self.sigma > 0):
            raise ValueError(f"a gaussian prior needs a finite mean and sigma > 0, got "
                             f"mean={self.mean}, sigma={self.sigma}")

    @classmethod
    def flat(cls, low: float, high: float) -> Prior:
        return cls("flat", low=float(low), high=float(high))

    @classmethod
    def gaussian(cls, mean: float, sigma: float, *, low: float = -math.inf, high: float = math.inf
                 ) -> Prior:
        return cls("gaussian", low=float(low), high=float(high), mean=float(mean), sigma=float(sigma))

    def to_dict(self) -> dict[str, Any]:
        if self.kind == "flat":
            return {"kind": "flat", "low": self.low, "high": self.high}
        d: dict[str, Any] = {"kind": "gaussian", "mean": self.mean, "sigma": self.sigma}
        if math.isfinite(self.low):
            d["low"] = self.low
        if math.isfinite(self.high):
            d["high"] = self.high
        return d


class PriorSet:
    """Independent priors over a named parameter vector, evaluated for many walkers at once."""

    def __init__(self, names: list[str] | tuple[str, ...], priors: dict[str, Prior]) -> None:
        self.names = tuple(names)
        missing = [n for n in self.names if n not in priors]
        if missing:
            raise ValueError(f"no prior for parameter(s) {', '.join(missing)}")
        self.priors = {n: priors[n] for n in self.names}
        p = [self.priors[n] for n in self.names]
        self.low = np.array([q.low for q in p])
        self.high = np.array([q.high for q in p])
        self.gauss = np.array([q.kind == "gaussian" for q in p])
        self.mean = np.array([q.mean for q in p])
        self.sigma = np.array([q.sigma for q in p])

    def log_prob(self, theta: np.ndarray) -> np.ndarray:
        """ln prior of each row of ``theta`` (n, ndim): -inf outside the support.

        Flat priors contribute 0 inside their bounds (unnormalised); Gaussian ones
        ``-0.5 ((x - mean) / sigma)^2``.
        """
        theta = np.atleast_2d(theta)
        inside = np.all((theta > self.low) & (theta < self.high), axis=1)
        z = np.where(self.gauss, (theta - self.mean) / self.sigma, 0.0)
        lp = -0.5 * np.sum(z * z, axis=1)
        return np.where(inside & np.all(np.isfinite(theta), axis=1), lp, -np.inf)

    def residuals(self, theta: np.ndarray) -> np.ndarray:
        """Gaussian-prior terms as least-squares residuals ``(x - mean) / sigma``."""
        return ((theta - self.mean) / self.sigma)[self.gauss]

    def check_inside(self, theta: np.ndarray, what: str = "starting point") -> None:
        """Raise ValueError naming the parameters whose prior excludes ``theta``."""
        bad = [f"{n}={v:g} outside ({lo:g}, {hi:g})"
               for n, v, lo, hi in zip(self.names, theta, self.low, self.high, strict=True)
               if not lo < v < hi]
        if bad:
            raise ValueError(f"the prior excludes the {what}: {'; '.join(bad)}; widen the prior")

    def to_dict(self) -> dict[str, dict[str, Any]]:
        return {n: p.to_dict() for n, p in self.priors.items()}


def default_prior(name: str, *, prior_set: str = "default") -> Prior:
    """The flat prior of a coefficient in a named prior set (:data:`PRIOR_SETS`)."""
    low, high = PRIOR_SETS[check_prior_set(prior_set)][canonical_name(name)]
    return Prior.flat(low, high)


def check_prior_set(prior_set: str) -> str:
    """``prior_set`` if it names a set of :data:`PRIOR_SETS`, else ValueError listing them."""
    if prior_set not in PRIOR_SETS:
        raise ValueError(f"unknown prior set {prior_set!r}; known sets: {', '.join(PRIOR_SETS)}")
    return prior_set


def parse_prior(spec: Any, *, name: str = "prior") -> Prior:
    """A :class:`Prior` from a JSON value or a flag string.

    Accepted forms: ``{"kind": "flat", "low": a, "high": b}``,
    ``{"kind": "gaussian", "mean": m, "sigma": s[, "low": a, "high": b]}``, ``[a, b]`` (flat),
    and strings ``"flat:a:b"`` or ``"gaussian:m:s"`` (``gauss`` / ``normal`` also accepted).
    """
    try:
        if isinstance(spec, str):
            kind, *vals = spec.split(":")
            kind = kind.strip().lower()
            nums = [float(v) for v in vals]
            if kind == "flat" and len(nums) == 2:
                return Prior.flat(*nums)
            if kind in ("gaussian", "gauss", "normal") and len(nums) in (2, 4):
                return (Prior.gaussian(*nums[:2]) if len(nums) == 2
                        else Prior.gaussian(nums[0], nums[1], low=nums[2], high=nums[3]))
            raise ValueError("use 'flat:LOW:HIGH' or 'gaussian:MEAN:SIGMA'")
        if isinstance(spec, (list, tuple)) and len(spec) == 2:
            return Prior.flat(float(spec[0]), float(spec[1]))
        if isinstance(spec, dict):
            kind = str(spec.get("kind", spec.get("type", ""))).lower()
            unknown = set(spec) - {"kind", "type", "low", "high", "mean", "sigma"}
            if unknown:
                raise ValueError(f"unknown key(s) {', '.join(sorted(unknown))}")
            if kind == "flat":
                return Prior.flat(float(spec["low"]), float(spec["high"]))
            if kind in ("gaussian", "gauss", "normal"):
                return Prior.gaussian(float(spec["mean"]), float(spec["sigma"]),
                                      low=float(spec.get("low", -math.inf)),
                                      high=float(spec.get("high", math.inf)))
            raise ValueError("kind must be 'flat' or 'gaussian'")
    except (KeyError, TypeError, ValueError) as exc:
        detail = f"missing key {exc}" if isinstance(exc, KeyError) else str(exc)
        raise ValueError(f"bad prior for {name}: {detail}") from None
    raise ValueError(f"bad prior for {name}: expected an object, a [low, high] pair or a string")


def load_priors(source: str | os.PathLike | dict[str, Any]) -> dict[str, Prior]:
    """Priors from a JSON file (or an already-parsed mapping) ``{name: spec, ...}``.

    Coefficient names may use the seed's spellings (PL0 PLa PD0 PDa); initial-state nuisance
    parameters use the names ``x0 y0 z0 vx0 ... dgamma0``.
    """
    if isinstance(source, dict):
        data = source
    else:
        path = Path(source)
        if not path.is_file():
            raise ValueError(f"priors file {path} does not exist")
        try:
            data = json.loads(path.read_text())
        except json.JSONDecodeError as exc:
            raise ValueError(f"priors file {path} is not valid JSON: {exc.msg} (line {exc.lineno})"
                             ) from None
    if not isinstance(data, dict):
        raise ValueError("priors must be a JSON object {name: prior, ...}")
    out: dict[str, Prior] = {}
    for key, spec in data.items():
        out[normalize_name(key)] = spec if isinstance(spec, Prior) else parse_prior(spec, name=key)
    return out


def normalize_name(name: str) -> str:
    """Canonical parameter name: Hummel's coefficient names or ``<state>0`` nuisance names."""
    from .parameters import INITIAL_NAMES

    name = name.strip()
    if name in INITIAL_NAMES:
        return name
    try:
        return canonical_name(name)
    except ValueError:
        raise ValueError(f"unknown parameter {name!r}; expected coefficients "
                         f"CL0 CLa CD0 CDa CM0 CMa CMq CRr CRp CNr or initial-state names "
                         f"{' '.join(INITIAL_NAMES)}") from None
