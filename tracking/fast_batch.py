"""Several likelihood-only forward passes in one compiled call, for the noise search.

A forward-difference gradient of the innovation log-likelihood over the ``p`` log noise
parameters needs ``p`` passes of :func:`tracking.fast_filter.forward` at nearby parameter sets
(``theta + h_i e_i``); one call runs them all (one dispatch instead of ``p``) and also returns
each pass's per-time log-likelihood terms (for the outer-product curvature of
:mod:`tracking.noise_search`). Each row is exactly one ``forward(..., mode=2, store=False)`` call
(the same compiled code; ``tests/test_tracking_compiled.py`` checks it). The rows are
independent, so they run in parallel (``prange``: on 2 cores the noise search takes ~30 %
less time; the results do not depend on the thread count).
"""

from __future__ import annotations

import numba as nb
import numpy as np

from .fast_filter import forward


@nb.njit(cache=True, error_model="numpy", parallel=True)
def forward_many(params, x0, P0, Fs, Qs1, dts, gstart, obs_cam, obs_z, obs_dir, obs_size, diameter,
                 R, t, intr, dist, Rown, centre, Wm, Wc, spread, fixed, chi2_table, end_after):
    """Log-likelihoods (k,) and per-time terms (k, groups) of the fixed-kept-set pass for each
    row ``(q, tau, sigma_bias, sigma_px, sigma_size, scales)`` of ``params`` (units of
    :class:`tracking.smoother.NoiseModel`; ``scales``: :meth:`NoiseModel.scales`);
    ``-inf`` where an innovation covariance is not positive definite."""
    n = params.shape[0]
    out = np.empty(n)
    terms = np.zeros((n, gstart.shape[0] - 1))
    # run-time (not literal) mode and store flags: one compiled forward() serves every caller
    mode, store = np.int64(2), n < 0
    for i in nb.prange(n):
        ll, _, _, _, _ = forward(x0, P0, Fs, Qs1, dts, params[i, 0], params[i, 1], params[i, 2],
                                 params[i, 3], params[i, 4], params[i, 5:], gstart, obs_cam,
                                 obs_z, obs_dir, obs_size, diameter, R, t, intr, dist, Rown,
                                 centre, Wm, Wc, spread, mode, fixed, chi2_table, 0.0, end_after,
                                 store, terms[i])
        out[i] = ll
    return out, terms
