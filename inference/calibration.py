"""Calibration of posteriors: do the central credible intervals cover the truth as often as claimed?"""

from __future__ import annotations

import numpy as np

#: Central credible levels checked (fractions).
LEVELS: tuple[float, ...] = (0.68, 0.95)


def covers(samples: np.ndarray, truth: np.ndarray, *, levels: tuple[float, ...] = LEVELS
           ) -> np.ndarray:
    """Whether each parameter's central interval contains the truth: bool (len(levels), ndim).

    The interval of level ``L`` runs from the ``(1 - L) / 2`` to the ``(1 + L) / 2`` quantile of
    the posterior samples (k, ndim).
    """
    samples = np.atleast_2d(samples)
    truth = np.asarray(truth, dtype=np.float64)
    out = np.empty((len(levels), samples.shape[1]), dtype=bool)
    for i, lvl in enumerate(levels):
        lo, hi = np.quantile(samples, [(1 - lvl) / 2, (1 + lvl) / 2], axis=0)
        out[i] = (lo <= truth) & (truth <= hi)
    return out


def coverage_summary(hits: np.ndarray, names: tuple[str, ...], *, levels: tuple[float, ...] = LEVELS
                     ) -> dict[str, dict[str, float]]:
    """Coverage fractions from stacked :func:`covers` results (runs, levels, ndim).

    Returns ``{"68%": {"all": f, "CL0": f, ...}, "95%": {...}}`` (``all`` pools parameters).
    """
    hits = np.asarray(hits, dtype=bool)
    out: dict[str, dict[str, float]] = {}
    for i, lvl in enumerate(levels):
        row = {"all": float(hits[:, i, :].mean())}
        row.update({n: float(hits[:, i, j].mean()) for j, n in enumerate(names)})
        out[f"{round(100 * lvl)}%"] = row
    return out
