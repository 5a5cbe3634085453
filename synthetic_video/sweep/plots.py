"""PNG figures of a sweep (matplotlib, Agg backend), from its ``summary.json`` content.

- ``fig6_mean_sigma_vs_fps.png``  posterior mean +- sigma against fps, one panel per
  parameter, the truth as a line (the thesis's Fig. 6)
- ``fig7_mu_over_var_vs_fps.png``  mu / sigma^2 against fps (the thesis's Fig. 7)
- ``heatmap_rel_sigma.png``       relative sigma over fps x accuracy (direct) or fps x camera
  setup (video), log colour scale, the target drawn as a contour; blank cells are not identifiable
"""

from __future__ import annotations

import io
import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.colors import LogNorm  # noqa: E402

from .store import write_atomic  # noqa: E402

FIG6 = "fig6_mean_sigma_vs_fps.png"
FIG7 = "fig7_mu_over_var_vs_fps.png"
HEATMAP = "heatmap_rel_sigma.png"


def _save(fig: Any, path: Path) -> None:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    plt.close(fig)
    write_atomic(path, buf.getvalue())


def _by_condition(summary: Mapping[str, Any]) -> dict[str, list[dict[str, Any]]]:
    out: dict[str, list[dict[str, Any]]] = {}
    for q in summary["points"]:
        out.setdefault(q["condition"], []).append(q)
    for pts in out.values():
        pts.sort(key=lambda q: q["fps"])
    return out


def _panels(n: int) -> tuple[Any, np.ndarray]:
    cols = min(n, 2)
    rows = math.ceil(n / cols)
    fig, axes = plt.subplots(rows, cols, figsize=(5.2 * cols, 3.6 * rows), squeeze=False)
    for ax in axes.ravel()[n:]:
        ax.set_visible(False)
    return fig, axes.ravel()


def plot_mean_sigma(summary: Mapping[str, Any], path: Path) -> None:
    """Posterior mean +- sigma against fps per parameter (Fig. 6)."""
    params = list(summary["targets"])
    fig, axes = _panels(len(params))
    for ax, p in zip(axes, params, strict=False):
        truth = None
        for cond, pts in _by_condition(summary).items():
            fit = [q for q in pts if q["parameters"][p].get("sigma") is not None]
            truth = truth if truth is not None else pts[0]["parameters"][p]["truth"]
            if fit:
                ax.errorbar([q["fps"] for q in fit], [q["parameters"][p]["mean"] for q in fit],
                            yerr=[q["parameters"][p]["sigma"] for q in fit], marker="o", ms=3,
                            capsize=3, label=cond)
            bad = [q["fps"] for q in pts if q["status"] == "not_identifiable"]
            if bad and truth is not None:
                ax.plot(bad, [truth] * len(bad), "x", color="grey", label=f"{cond}: not identifiable")
        if truth is not None:
            ax.axhline(truth, color="k", lw=0.8, ls="--", label="truth")
        ax.set_xscale("log")
        ax.set_xlabel("camera frame rate (fps)")
        ax.set_ylabel(f"{p} posterior mean ± σ")
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=7)
    fig.suptitle("Posterior mean ± σ against frame rate (cf. thesis Fig. 6)")
    fig.tight_layout()
    _save(fig, path)


def plot_mu_over_var(summary: Mapping[str, Any], path: Path) -> None:
    """mu / sigma^2 against fps per parameter (Fig. 7)."""
    params = list(summary["targets"])
    fig, axes = _panels(len(params))
    for ax, p in zip(axes, params, strict=False):
        for cond, pts in _by_condition(summary).items():
            fit = [q for q in pts if q["parameters"][p].get("mu_over_var") is not None]
            if fit:
                ax.plot([q["fps"] for q in fit], [q["parameters"][p]["mu_over_var"] for q in fit],
                        "o-", ms=3, label=cond)
        ax.set_xscale("log")
        ax.set_yscale("symlog")
        ax.set_xlabel("camera frame rate (fps)")
        ax.set_ylabel(f"{p}: μ / σ²")
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=7)
    fig.suptitle("μ / σ² against frame rate (cf. thesis Fig. 7)")
    fig.tight_layout()
    _save(fig, path)


def heatmap_grid(summary: Mapping[str, Any], param: str) -> tuple[list[float], list[str], np.ndarray]:
    """``(fps ascending, conditions, rel_sigma[condition, fps])`` with ``nan`` where not fitted."""
    fps = sorted({q["fps"] for q in summary["points"]})
    conds = list(dict.fromkeys(q["condition"] for q in summary["points"]))
    grid = np.full((len(conds), len(fps)), np.nan)
    for q in summary["points"]:
        v = q["parameters"][param].get("rel_sigma")
        if v is not None:
            grid[conds.index(q["condition"]), fps.index(q["fps"])] = v
    return fps, conds, grid


def plot_heatmap(summary: Mapping[str, Any], path: Path) -> None:
    """Relative sigma over fps x condition per parameter, the target as a contour."""
    params = list(summary["targets"])
    fig, axes = _panels(len(params))
    for ax, p in zip(axes, params, strict=False):
        fps, conds, grid = heatmap_grid(summary, p)
        finite = grid[np.isfinite(grid)]
        if finite.size:
            norm = LogNorm(vmin=finite.min(), vmax=max(finite.max(), finite.min() * 1.01))
            im = ax.imshow(np.ma.masked_invalid(grid), origin="lower", aspect="auto", cmap="viridis_r",
                           norm=norm)
            fig.colorbar(im, ax=ax, label="relative posterior σ")
            target = summary["targets"][p]
            if grid.shape[0] >= 2 and grid.shape[1] >= 2 and finite.min() < target < finite.max():
                cs = ax.contour(np.arange(len(fps)), np.arange(len(conds)), np.nan_to_num(grid, nan=1e9),
                                levels=[target], colors="red", linewidths=1.5)
                ax.clabel(cs, fmt={target: f"target {100 * target:g}%"}, fontsize=7)
            for (i, j), v in np.ndenumerate(grid):
                # "n/i": not identifiable; values above the target are marked with ">"
                label = "n/i" if not np.isfinite(v) else f"{'>' if v > target else ''}{100 * v:.1f}%"
                dark = np.isfinite(v) and norm(v) > 0.5
                ax.text(j, i, label, ha="center", va="center", fontsize=6,
                        color="white" if dark else "black")
        ax.set_xticks(range(len(fps)), [f"{f:g}" for f in fps], fontsize=7)
        ax.set_yticks(range(len(conds)), conds, fontsize=7)
        ax.set_xlabel("camera frame rate (fps)")
        ax.set_title(f"{p}: relative σ (target {100 * summary['targets'][p]:g}%)", fontsize=9)
    fig.tight_layout()
    _save(fig, path)


def write_plots(summary: Mapping[str, Any], out: str | Path) -> list[Path]:
    """Write the three figures into ``out``; returns their paths."""
    out = Path(out)
    paths = [out / FIG6, out / FIG7, out / HEATMAP]
    plot_mean_sigma(summary, paths[0])
    plot_mu_over_var(summary, paths[1])
    plot_heatmap(summary, paths[2])
    return paths
