"""Figures of a fit: the corner plot and the posterior-predictive check (matplotlib Agg)."""

from __future__ import annotations

import os

import matplotlib

matplotlib.use("Agg")

import corner  # noqa: E402
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from .result import Posterior  # noqa: E402

#: Colour and style of the prior-bound lines in the corner plot.
BOUND_STYLE = {"color": "C3", "ls": "--", "lw": 1.5}


def corner_figure(post: Posterior, *, truths: np.ndarray | None = None, max_params: int = 10
                  ) -> tuple[plt.Figure, list[tuple[str, float]]]:
    """Corner plot of the free parameters (at most ``max_params``: coefficients first), with
    every prior bound inside a parameter's plotted range, or within 10 % of its width from it
    (the range then widened to show it), drawn as a dashed red line.

    Returns ``(figure, [(parameter, bound), ...] of the bounds drawn)``.
    """
    k = min(len(post.names), max_params)
    fig = corner.corner(post.samples[:, :k], labels=list(post.names[:k]),
                        truths=None if truths is None else np.asarray(truths)[:k],
                        quantiles=[0.16, 0.5, 0.84], show_titles=True, title_fmt=".4f")
    axes = np.asarray(fig.axes).reshape(k, k)
    priors = post.logpost.priors
    drawn = []
    for i in range(k):
        lo, hi = axes[i, i].get_xlim()
        pad = 0.1 * (hi - lo)
        for bound in (priors.low[i], priors.high[i]):
            if not (np.isfinite(bound) and lo - pad <= bound <= hi + pad):
                continue
            drawn.append((post.names[i], float(bound)))
            lo, hi = min(lo, bound - 0.5 * pad), max(hi, bound + 0.5 * pad)   # the line in view
            for r in range(i, k):            # column i: the histogram and the panels below it
                axes[r, i].axvline(bound, **BOUND_STYLE)
                axes[r, i].set_xlim(lo, hi)
            for c in range(i):               # row i: the panels left of the histogram
                axes[i, c].axhline(bound, **BOUND_STYLE)
                axes[i, c].set_ylim(lo, hi)
    if drawn:
        fig.text(0.98, 0.98, "dashed red: prior bound", ha="right", va="top", color="C3")
    return fig, drawn


def corner_plot(post: Posterior, path: str | os.PathLike, *, truths: np.ndarray | None = None,
                max_params: int = 10) -> None:
    """Write :func:`corner_figure` to ``path`` (PNG)."""
    fig, _ = corner_figure(post, truths=truths, max_params=max_params)
    fig.savefig(path, dpi=90)
    plt.close(fig)


def predictive_plot(post: Posterior, path: str | os.PathLike, *, n_paths: int = 50, seed: int = 0
                    ) -> None:
    """Data with 1-sigma bars against posterior-predictive paths: x, y, z over time, a top view,
    and the residuals (data minus the median predictive path at the data times, mm) with the
    data's 1-sigma band, where a misfit far smaller than the flight shows."""
    like = post.logpost.likelihood
    times, paths = post.predictive(n_paths, seed=seed)
    fig = plt.figure(figsize=(11, 11))
    grid = fig.add_gridspec(3, 2, height_ratios=[1, 1, 0.8])
    axes = np.array([[fig.add_subplot(grid[r, c]) for c in range(2)] for r in range(2)])
    labels = ("x (m)", "y (m)", "z (m)")
    for ax_i, ax in enumerate(axes.flat[:3]):
        for p in paths:
            ax.plot(times, p[:, ax_i], color="C1", alpha=0.15, lw=0.8)
        ax.errorbar(like.t, like.y[:, ax_i], yerr=like.sigma[:, ax_i], fmt=".", ms=2, color="C0",
                    elinewidth=0.5, alpha=0.7, label="data (1 sigma)")
        ax.set_xlabel("t (s)")
        ax.set_ylabel(labels[ax_i])
    axes.flat[0].plot([], [], color="C1", label=f"posterior predictive ({len(paths)} paths)")
    axes.flat[0].legend(loc="best", fontsize=8)
    top = axes.flat[3]
    for p in paths:
        top.plot(p[:, 0], p[:, 1], color="C1", alpha=0.15, lw=0.8)
    top.errorbar(like.y[:, 0], like.y[:, 1], xerr=like.sigma[:, 0], yerr=like.sigma[:, 1], fmt=".",
                 ms=2, color="C0", elinewidth=0.5, alpha=0.7)
    top.set_xlabel("x (m)")
    top.set_ylabel("y (m)")
    top.set_title("top view")
    top.set_aspect("equal", adjustable="datalim")
    res_ax = fig.add_subplot(grid[2, :])
    _, at_data = post.predictive(n_paths, times=like.t, seed=seed)
    if at_data.shape[0]:
        resid_mm = 1e3 * (like.y - np.median(at_data, axis=0))
        for ax_i, name in enumerate("xyz"):
            color = f"C{ax_i + 2}"
            res_ax.fill_between(like.t, -1e3 * like.sigma[:, ax_i], 1e3 * like.sigma[:, ax_i],
                                color=color, alpha=0.12, lw=0)
            res_ax.plot(like.t, resid_mm[:, ax_i], ".", ms=2, color=color,
                        label=f"{name}: rms {np.sqrt(np.mean(resid_mm[:, ax_i] ** 2)):.2f} mm")
        res_ax.axhline(0.0, color="k", lw=0.6)
        res_ax.legend(loc="best", fontsize=8, ncol=3)
    res_ax.set_xlabel("t (s)")
    res_ax.set_ylabel("data - model (mm)")
    res_ax.set_title("residuals against the median predictive path (bands: data 1 sigma)")
    fig.suptitle(f"posterior predictive ({post.settings.get('likelihood', '')} likelihood)")
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
