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


#: Half-width of the accepted coverage band of :func:`calibration_bands`, in binomial standard
#: deviations of the pooled coverage.
COVERAGE_SIGMAS = 3.0
#: Half-width of the accepted band of the pooled z RMS, in its standard deviations (the RMS of
#: ``n`` unit normals has a standard deviation of ~``1 / sqrt(2 n)``). Wider than 3 because the
#: z-scores of one run's parameters are correlated.
Z_RMS_SIGMAS = 3.5


def calibration_bands(n: int, *, levels: tuple[float, ...] = LEVELS) -> dict[str, tuple[float, float]]:
    """Accepted ranges of pooled coverage and z RMS for ``n`` (run, parameter) cases.

    Coverage of the central interval of level ``L``: within :data:`COVERAGE_SIGMAS` binomial
    standard deviations ``sqrt(L (1 - L) / n)`` of ``L`` (keys ``"68%"``, ``"95%"``). The RMS of
    the z-scores ``(mean - truth) / std``: within ``Z_RMS_SIGMAS / sqrt(2 n)`` of 1 (key
    ``"z_rms"``). Each z carries its full size where a coverage hit is one bit, so the z RMS of a
    few runs tests the stated widths about as sharply as the coverage of many: with sigma stated
    30 % too small, 48 z-scores fall outside their band in ~66 % of trials (40 % too small: 96 %),
    where the 68 % coverage of 80 intervals leaves 55-80 % in ~73 %.
    """
    if n < 1:
        raise ValueError(f"calibration bands need at least one case, got n={n}")
    bands = {}
    for lvl in levels:
        half = COVERAGE_SIGMAS * np.sqrt(lvl * (1 - lvl) / n)
        bands[f"{round(100 * lvl)}%"] = (max(0.0, lvl - half), min(1.0, lvl + half))
    half = Z_RMS_SIGMAS / np.sqrt(2 * n)
    bands["z_rms"] = (1 - half, 1 + half)
    return bands
