"""The Cramer-Rao bound of a known throw's free coefficients, independent of the inference code.

Central differences of the positions from ``dynamics.simulate_batch`` (after landing: the
landing point, as a landed disc lies where it fell), then the Fisher information
``F = sum_axes J_a^T C^-1 J_a / sigma^2`` for iid (``correlation=None``) or temporally
correlated per-axis errors of standard deviation ``sigma``.
"""

from __future__ import annotations

import numpy as np

from dynamics import COEFFICIENT_NAMES, REFERENCE_THROW, resolve_coefficients, simulate_batch

FREE = ("CL0", "CLa", "CD0", "CDa")


def cramer_rao(t: np.ndarray, sigma: float, *, coefficients: str = "seed", free=FREE,
               initial_state=REFERENCE_THROW, correlation=None, rel: float = 1e-5
               ) -> tuple[np.ndarray, np.ndarray]:
    """Cramer-Rao sigma (k,) and correlation (k, k) of the ``free`` coefficients at the truth.

    Parameters
    ----------
    t : ndarray
        Observation times, s (the initial state is at ``t[0]``).
    sigma : float
        Per-axis error standard deviation, m.
    coefficients : str
        The true coefficient set.
    correlation : inference.ErrorCorrelation or a tuple of three, optional
        Temporal correlation of each axis' errors (one for all, or one per axis x, y, z);
        None: independent samples.
    """
    base = resolve_coefficients(coefficients).to_array()
    idx = [COEFFICIENT_NAMES.index(n) for n in free]
    k = len(idx)
    h = rel * np.abs(base[idx])
    coefs = np.repeat(base[None, :], 2 * k, axis=0)
    for j, i in enumerate(idx):
        coefs[2 * j, i] += h[j]
        coefs[2 * j + 1, i] -= h[j]
    res = simulate_batch(np.asarray(initial_state.to_array()), t, coefficients=coefs)
    assert res.ok.all()
    pos = res.states[:, :, :3]
    after = np.arange(t.size)[None, :] >= res.n_valid[:, None]
    pos = np.where(after[:, :, None], res.landing_state[:, None, :3], pos)
    J = np.stack([(pos[2 * j] - pos[2 * j + 1]) / (2 * h[j]) for j in range(k)], axis=-1)  # (m,3,k)
    per_axis = correlation if isinstance(correlation, tuple) else (correlation,) * 3
    cinv = [np.eye(t.size) if c is None else np.linalg.inv(c.matrix(t)) for c in per_axis]
    fisher = sum(J[:, a, :].T @ cinv[a] @ J[:, a, :] for a in range(3)) / sigma**2
    cov = np.linalg.inv(fisher)
    s = np.sqrt(np.diag(cov))
    return s, cov / np.outer(s, s)
