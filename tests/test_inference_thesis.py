"""The seed thesis's parameter-recovery experiment, its Cramer-Rao bound, and reproducibility.

Reference throw, ``seed`` coefficients, 3 s observed at 300 Hz with 5 cm iid Gaussian noise,
thinned to 100 Hz; known throw; CL0 CLa CD0 CDa free. The disc lands after ~2.16 s; the last
~0.84 s of samples are the disc at its landing point, which the likelihood compares with the
model's landing point. One converged run (default settings) is shared by the tests.
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from cramer_rao import cramer_rao

from dynamics import LITERATURE, REFERENCE_THROW
from inference import fit
from inference.synthetic import synthetic_track

NAMES = ("CL0", "CLa", "CD0", "CDa")
TRUTH = np.array([LITERATURE["seed"].as_dict()[n] for n in NAMES])
NOISE_SEED = 7


@pytest.fixture(scope="module")
def thesis():
    data = synthetic_track(seed=NOISE_SEED)
    post = fit(data, initial_state=REFERENCE_THROW, seed=NOISE_SEED, walkers=16, threads=1,
               progress=False)
    return data, post


def test_recovers_truth_within_two_sigma(thesis):
    _, post = thesis
    assert post.names == NAMES
    assert post.converged
    z = (post.mean - TRUTH) / post.std
    assert np.all(np.abs(z) < 2.0), z
    assert 0.2 < post.acceptance < 0.8
    assert np.all(post.chain.steps > 50 * post.tau)
    assert np.all(post.n_eff > 1000)


def test_thesis_correlations(thesis):
    """corr(CD0, CDa) < 0 and corr(CL0, CLa) < 0 as the thesis found; the lift-drag
    correlations agree with the Fisher prediction (they are *not* small here: the landing
    point, seen for 0.84 s, depends on lift and drag together - see the in-flight test)."""
    data, post = thesis
    c = post.corr
    assert c[2, 3] < -0.5 and c[0, 1] < -0.5
    _, fisher_corr = cramer_rao(data.t, 0.05)
    np.testing.assert_allclose(c, fisher_corr, atol=0.1)


def test_cramer_rao(thesis):
    """Posterior sigma of each parameter within 25 % of the Fisher-information value."""
    data, post = thesis
    s_fisher, _ = cramer_rao(data.t, 0.05)
    ratio = post.std / s_fisher
    assert np.all(np.abs(ratio - 1.0) < 0.25), ratio


def test_lift_drag_correlations_small_in_flight():
    """The thesis's 'no lift-drag correlation' holds for data during the flight only
    (before the 2.16 s landing): every |corr(lift, drag)| < 0.4."""
    data = synthetic_track(seed=NOISE_SEED, duration=2.15)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)      # fixed-length chain
        post = fit(data, initial_state=REFERENCE_THROW, seed=1, steps=1500, walkers=16, threads=1,
                   progress=False)
    c = post.corr
    assert c[0, 1] < -0.5 and c[2, 3] < -0.5
    lift_drag = c[np.ix_([0, 1], [2, 3])]
    assert np.all(np.abs(lift_drag) < 0.4), lift_drag
    z = (post.mean - TRUTH) / post.std
    assert np.all(np.abs(z) < 3.0), z


def test_same_seed_same_chain_and_different_seed_differs():
    data = synthetic_track(seed=3)
    kw = dict(initial_state=REFERENCE_THROW, steps=40, progress=False, walkers=8)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        a = fit(data, seed=11, **kw)
        b = fit(data, seed=11, **kw)
        c = fit(data, seed=12, **kw)
    np.testing.assert_array_equal(a.chain.chain, b.chain.chain)
    np.testing.assert_array_equal(a.chain.log_prob, b.chain.log_prob)
    assert not np.array_equal(a.chain.chain, c.chain.chain)
    # the walkers start near the least-squares optimum, never at the truth
    assert not np.allclose(a.chain.chain[0], TRUTH)


def test_walkers_must_be_at_least_twice_ndim():
    with pytest.raises(ValueError, match="at least 2 \\* ndim = 8"):
        fit(synthetic_track(seed=0), initial_state=REFERENCE_THROW, walkers=6, steps=5,
            progress=False)
