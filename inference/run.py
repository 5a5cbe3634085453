"""``run_fit``: a fit plus its output folder (JSON, chain, figures, rerun recording)."""

from __future__ import annotations

import os
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import rerun as rr

from dynamics import Coefficients
from dynamics.cliutil import check_output_dir

from .fitting import fit
from .plots import corner_plot, predictive_plot
from .report import (
    CHAIN_NPZ,
    CORNER_PNG,
    FIT_RRD,
    POSTERIOR_JSON,
    PREDICTIVE_PNG,
    staging_dir,
    write_chain,
    write_posterior_json,
)
from .result import Posterior
from .rrlog import log_fit, write_rrd


def run_fit(track: Any, *, out_dir: str | os.PathLike, initial_state: Any = None,
            free: str | Iterable[str] | None = None, coefficients: Coefficients | str = "seed",
            walkers: int = 32, steps: int | None = None, likelihood: str | None = None,
            seed: int = 0, recording: rr.RecordingStream | None = None, progress: bool = True,
            overwrite: bool = False, **options: Any) -> Posterior:
    """Fit a track and write ``out_dir`` (built in a temporary folder, renamed when complete).

    Parameters
    ----------
    track : TrackData or tracking Track
        The observed track (duck-typed ``.t .positions .sigma [.cov .raw_*]``).
    out_dir : path
        Output folder: ``posterior.json``, ``chain.npz``, ``corner.png``, ``predictive.png``
        and ``fit.rrd`` (the latter only when ``recording`` is None).
    initial_state, free, coefficients, walkers, steps, likelihood, seed, progress
        As :func:`inference.fit`.
    recording : rerun.RecordingStream, optional
        An open stream to log the traces and predictive paths into instead of writing
        ``fit.rrd`` (the caller owns the stream, its blueprint and the data it logged).
    overwrite : bool
        Replace an existing ``out_dir``.
    **options
        Further keyword options of :func:`inference.fit` (``priors``, ``t0``, ``max_steps``,
        ``start``, ``disc``, ``ground``, ...).

    Returns
    -------
    Posterior
    """
    out = Path(out_dir)
    check_output_dir(out, overwrite=overwrite)          # fail before the (long) fit
    if progress:
        from dynamics.integrator import BATCH_KERNELS
        from dynamics.jitcache import announce_compile

        announce_compile(BATCH_KERNELS, "the flight integrator", seconds="30 s")
    post = fit(track, initial_state=initial_state, free=free, coefficients=coefficients,
               walkers=walkers, steps=steps, likelihood=likelihood, seed=seed, progress=progress,
               **options)
    with staging_dir(out, overwrite=overwrite) as tmp:
        write_posterior_json(post, tmp / POSTERIOR_JSON)
        write_chain(post, tmp / CHAIN_NPZ)
        corner_plot(post, tmp / CORNER_PNG)
        predictive_plot(post, tmp / PREDICTIVE_PNG, seed=seed)
        if recording is None:
            write_rrd(post, tmp / FIT_RRD, seed=seed)
        else:
            log_fit(recording, post, data=False, seed=seed)
    return post
