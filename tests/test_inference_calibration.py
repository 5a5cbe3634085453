"""Calibration over repeated noise seeds (known throw, iid noise): intervals cover as claimed.

Each run is the thesis experiment with a new noise seed; the posterior's central 68 % and 95 %
intervals of CL0 CLa CD0 CDa must contain the truth in 55-80 % and 88-99 % of all (seed,
parameter) cases. Short chains (8 walkers x 800 steps) keep this affordable; the
full study (16 walkers, raw vs smoothed likelihood) is ``scripts/calibration_known_throw.py``.
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from dynamics import LITERATURE, REFERENCE_THROW
from inference import fit
from inference.calibration import coverage_summary, covers
from inference.synthetic import synthetic_track

NAMES = ("CL0", "CLa", "CD0", "CDa")
TRUTH = np.array([LITERATURE["seed"].as_dict()[n] for n in NAMES])
N_SEEDS = 30


@pytest.mark.slow
def test_known_throw_coverage_over_noise_seeds():
    hits = []
    for k in range(N_SEEDS):
        data = synthetic_track(seed=500 + k)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)       # fixed-length chains
            post = fit(data, initial_state=REFERENCE_THROW, walkers=8, steps=800, seed=500 + k,
                       threads=1, progress=False)
        hits.append(covers(post.samples, TRUTH))
    cov = coverage_summary(np.array(hits), NAMES)
    assert 0.55 <= cov["68%"]["all"] <= 0.80, cov
    assert 0.88 <= cov["95%"]["all"] <= 0.99, cov
