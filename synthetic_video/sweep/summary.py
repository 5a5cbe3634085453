"""The answer of a sweep: per grid point statistics and the minimum frame rate per parameter.

Per grid point (condition x fps), over the replicas whose fit ran (status ``ok``):

- ``sigma``      mean posterior standard deviation
- ``rel_sigma``  ``sigma / |truth|``
- ``bias``       mean posterior mean minus truth; ``bias_sigma = bias / sigma``
- ``coverage68`` / ``coverage95``  fraction of replicas whose 68 % / 95 % interval holds the truth

A parameter is *recovered* at a point when ``rel_sigma <= target`` and ``|bias| <= 2 sigma``.
The *required fps* of a parameter in a condition is the lowest grid frame rate at and above
which every grid frame rate recovers it ("not reached" when even the highest does not).
Points with too few frames in flight are ``not_identifiable``: never recovered, and reported.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from typing import Any

import numpy as np

from .grid import SweepConfig, condition_label, point_key

NOT_REACHED = "not reached"


def _f(value: str) -> float:
    try:
        return float(value)
    except (TypeError, ValueError):
        return float("nan")


def _clean(x: float) -> float | None:
    return None if x is None or not math.isfinite(x) else float(x)


def point_stats(rows: list[Mapping[str, str]], free: Iterable[str], targets: Mapping[str, float]
                ) -> dict[str, Any]:
    """Statistics of one grid point from its rows (see the module docstring)."""
    ok = [r for r in rows if r["status"] == "ok"]
    statuses = sorted({r["status"] for r in rows})
    out: dict[str, Any] = {
        "n_runs": len(rows), "n_ok": len(ok),
        "status": "ok" if ok else (statuses[0] if len(statuses) == 1 else "+".join(statuses)),
        "n_frames": int(_f(rows[0]["n_frames"])) if rows and math.isfinite(_f(rows[0]["n_frames"])) else None,
        "messages": sorted({r["message"] for r in rows if r["message"]}),
        "converged_fraction": _clean(np.mean([_f(r["converged"]) for r in ok])) if ok else None,
        "track_rmse_m": _clean(np.nanmean([_f(r["track_rmse_m"]) for r in rows])) if any(
            math.isfinite(_f(r["track_rmse_m"])) for r in rows) else None,
        "track_sigma_m": _clean(np.nanmean([_f(r["track_sigma_m"]) for r in rows])) if any(
            math.isfinite(_f(r["track_sigma_m"])) for r in rows) else None,
        "parameters": {},
    }
    for p in free:
        truth = _f(rows[0][f"{p}_true"]) if rows else float("nan")
        entry: dict[str, Any] = {"truth": _clean(truth), "recovered": False}
        if ok:
            means = np.array([_f(r[f"{p}_mean"]) for r in ok])
            stds = np.array([_f(r[f"{p}_std"]) for r in ok])
            sigma = float(np.mean(stds))
            bias = float(np.mean(means) - truth)
            rel = sigma / abs(truth)
            entry.update(
                mean=_clean(float(np.mean(means))), sigma=_clean(sigma), rel_sigma=_clean(rel),
                bias=_clean(bias), bias_sigma=_clean(bias / sigma if sigma > 0 else float("nan")),
                coverage68=_clean(float(np.mean([_f(r[f"{p}_in68"]) for r in ok]))),
                coverage95=_clean(float(np.mean([_f(r[f"{p}_in95"]) for r in ok]))),
                mu_over_var=_clean(float(np.mean(means)) / sigma**2 if sigma > 0 else float("nan")),
                recovered=bool(math.isfinite(rel) and rel <= targets[p] and abs(bias) <= 2 * sigma),
            )
        out["parameters"][p] = entry
    return out


def required_fps(points: list[dict[str, Any]], param: str) -> float | str:
    """Lowest fps at and above which every point of one condition recovers ``param``."""
    ordered = sorted(points, key=lambda q: -q["fps"])
    best: float | str = NOT_REACHED
    for q in ordered:
        if not q["parameters"][param]["recovered"]:
            break
        best = q["fps"]
    return best


def sigma_fps_exponent(points: list[dict[str, Any]], param: str, *, fps_min: float = 0.0,
                       fps_max: float = math.inf) -> float | None:
    """Slope of ``log sigma`` against ``log fps`` over fitted points in ``[fps_min, fps_max]``
    (white noise predicts -1/2)."""
    xs, ys = [], []
    for q in points:
        s = q["parameters"][param].get("sigma")
        if s and fps_min <= q["fps"] <= fps_max:
            xs.append(math.log(q["fps"]))
            ys.append(math.log(s))
    if len(xs) < 2:
        return None
    return float(np.polyfit(xs, ys, 1)[0])


def summarize(rows: Iterable[Mapping[str, str]], config: SweepConfig, targets: Mapping[str, float]
              ) -> dict[str, Any]:
    """The ``summary.json`` content of a sweep from its (latest) rows.

    Returns
    -------
    dict
        ``targets``, ``points`` (one per grid point, in grid order), ``required_fps``
        (condition -> parameter -> fps or ``"not reached"``), ``sigma_fps_exponent``
        (condition -> parameter -> slope over 30-300 fps when present, else all fitted points),
        ``not_identifiable`` and ``failed`` (the point ids reported as such).
    """
    by_point: dict[str, list[Mapping[str, str]]] = {}
    for r in rows:
        by_point.setdefault(r["point_id"], []).append(r)
    points, required, exponents = [], {}, {}
    for sigma, setup in config.conditions():
        cond = condition_label(sigma, setup)
        cond_points = []
        for fps in config.fps:
            pid = point_key(fps, sigma, setup)
            prow = by_point.get(pid, [])
            if not prow:
                continue
            q = {"point_id": pid, "condition": cond, "fps": float(fps),
                 "sigma_cm": sigma, "setup": None if setup is None else setup.name,
                 **point_stats(prow, config.free, targets)}
            cond_points.append(q)
        points += cond_points
        required[cond] = {p: required_fps(cond_points, p) for p in config.free}
        in_band = [q for q in cond_points if 30 <= q["fps"] <= 300]
        band = (30.0, 300.0) if len(in_band) >= 2 else (0.0, math.inf)
        exponents[cond] = {p: sigma_fps_exponent(cond_points, p, fps_min=band[0], fps_max=band[1])
                           for p in config.free}
    return {
        "targets": dict(targets),
        "rule": "recovered: rel_sigma <= target and |bias| <= 2 sigma; required fps: lowest grid "
                "fps at and above which every grid fps recovers the parameter",
        "points": points,
        "required_fps": required,
        "sigma_fps_exponent": exponents,
        "not_identifiable": [q["point_id"] for q in points if q["status"] == "not_identifiable"],
        "failed": [q["point_id"] for q in points if q["n_ok"] == 0 and "failed" in q["status"]],
    }


def format_table(summary: Mapping[str, Any]) -> str:
    """The printed required-fps table (one row per condition, one column per parameter)."""
    targets = summary["targets"]
    params = list(targets)
    head = ["condition", *[f"{p} (<={100 * targets[p]:g}%)" for p in params]]
    body = []
    for cond, req in summary["required_fps"].items():
        body.append([cond, *[v if isinstance(v, str) else f"{v:g} fps" for v in (req[p] for p in params)]])
    widths = [max(len(r[i]) for r in [head, *body]) for i in range(len(head))]
    lines = ["minimum frame rate recovering each parameter "
             "(relative sigma <= target, bias within 2 sigma)"]
    for r in [head, *body]:
        lines.append("  ".join(c.ljust(w) for c, w in zip(r, widths, strict=True)).rstrip())
    if summary["not_identifiable"]:
        lines.append("not identifiable (too few frames in flight): " + ", ".join(summary["not_identifiable"]))
    if summary.get("failed"):
        lines.append("failed (see runs.csv messages; retried on resume): " + ", ".join(summary["failed"]))
    return "\n".join(lines)
