"""Footage mode: the initial state is unknown (12 nuisance parameters with weak priors).

The footage posterior is a thin curved ridge in 16 dimensions: the stretch move's
autocorrelation time is ~2000 steps (measured: 32 walkers x 30,000 steps on this track, not yet
converged), so a suite-sized chain cannot converge. This test therefore checks recovery with
the least-squares optimum and its Laplace width (which matched the 30,000-step posterior width,
e.g. CL0 0.038 vs 0.038), and that a short chain is honestly reported as not converged.
"""

from __future__ import annotations

import numpy as np
import pytest

from dynamics import LITERATURE, REFERENCE_THROW
from inference import INITIAL_NAMES, build_posterior, fit, jacobian
from inference.synthetic import synthetic_track

NAMES = ("CL0", "CLa", "CD0", "CDa")
TRUTH = np.array([LITERATURE["seed"].as_dict()[n] for n in NAMES])


def test_footage_mode_recovers_coefficients_within_three_sigma():
    data = synthetic_track(seed=31)
    with pytest.warns(RuntimeWarning, match="not converged"):
        post = fit(data, seed=31, steps=1000, threads=1, progress=False)
    assert post.names == NAMES + INITIAL_NAMES
    assert post.settings["mode"] == "footage" and not post.converged
    assert np.all(np.isfinite(post.samples)) and np.all(np.isfinite(post.chain.log_prob[-1]))
    laplace = np.sqrt(np.diag(post.optimum.cov))
    z_map = (post.optimum.x[:4] - TRUTH) / laplace[:4]
    z_mean = (post.mean[:4] - TRUTH) / laplace[:4]
    assert np.all(np.abs(z_map) < 3.0), z_map
    assert np.all(np.abs(z_mean) < 3.0), z_mean
    # the throw itself: position and velocity at release, and the spin's sign
    s = REFERENCE_THROW.to_array()
    zs = (post.optimum.x[4:10] - s[:6]) / laplace[4:10]
    assert np.all(np.abs(zs) < 3.0), zs
    assert post.optimum.x[4 + 11] > 0
    # not knowing the throw costs information: wider than the known-throw Cramer-Rao widths
    known, *_ = build_posterior(data, initial_state=REFERENCE_THROW)
    J = jacobian(known, TRUTH)
    s_known = np.sqrt(np.diag(np.linalg.inv(J.T @ J)))
    assert np.all(laplace[:4] > 2 * s_known), (laplace[:4], s_known)
