"""Writing a fit's output folder: ``posterior.json``, ``chain.npz`` (atomically, via a temp folder)."""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np

from dynamics.cliutil import atomic_output_dir

from .result import Posterior

POSTERIOR_JSON = "posterior.json"
CHAIN_NPZ = "chain.npz"
CORNER_PNG = "corner.png"
PREDICTIVE_PNG = "predictive.png"
FIT_RRD = "fit.rrd"


def write_posterior_json(post: Posterior, path: str | os.PathLike) -> None:
    """``posterior.json``: per-parameter statistics, correlation matrix, diagnostics, settings."""
    Path(path).write_text(json.dumps(post.to_dict(), indent=2, allow_nan=False) + "\n")


def write_chain(post: Posterior, path: str | os.PathLike) -> None:
    """``chain.npz``: ``chain (steps, walkers, ndim)``, ``log_prob (steps, walkers)``, ``names``,
    ``acceptance (walkers,)``, ``tau (ndim,)``, ``burn``, ``thin``."""
    c = post.chain
    np.savez_compressed(path, chain=c.chain, log_prob=c.log_prob, names=np.array(post.names),
                        acceptance=c.acceptance, tau=c.tau, burn=c.burn, thin=c.thin)


def load_chain(path: str | os.PathLike) -> dict[str, np.ndarray]:
    """Read a ``chain.npz`` written by :func:`write_chain`."""
    with np.load(path, allow_pickle=False) as z:
        return {k: z[k] for k in z.files}


def staging_dir(out_dir: str | os.PathLike, *, overwrite: bool = False):
    """A temporary folder beside ``out_dir``, renamed to ``out_dir`` only on success.

    The shared :func:`dynamics.cliutil.atomic_output_dir`: ValueError if ``out_dir`` exists
    (non-empty) and ``overwrite`` is False; on error nothing is left behind.
    """
    return atomic_output_dir(out_dir, overwrite=overwrite)
