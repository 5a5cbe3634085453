"""Calibration over repeated noise seeds (known throw, iid noise): intervals cover as claimed.

Each run is the thesis experiment with a new noise seed. Over all (seed, parameter) cases of
CL0 CLa CD0 CDa, the RMS of the z-scores ``(mean - truth) / std`` must be within 3.5 of its
standard deviations of 1, and the central 68 % and 95 % intervals must cover the truth within 3
binomial standard deviations of 68 % and 95 % (:func:`inference.calibration.calibration_bands`;
the z RMS is the sharp part: each z carries its size, a coverage hit one bit). Short chains
(8 walkers x 800 steps) keep this affordable; the full study (16 walkers, raw vs smoothed
likelihood) is ``scripts/calibration_known_throw.py``.
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from dynamics import LITERATURE, REFERENCE_THROW
from inference import fit
from inference.calibration import calibration_bands, coverage_summary, covers
from inference.synthetic import synthetic_track

NAMES = ("CL0", "CLa", "CD0", "CDa")
TRUTH = np.array([LITERATURE["seed"].as_dict()[n] for n in NAMES])
N_SEEDS = 16


@pytest.mark.slow
def test_known_throw_coverage_over_noise_seeds():
    hits, z = [], []
    for k in range(N_SEEDS):
        data = synthetic_track(seed=500 + k)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)       # fixed-length chains
            post = fit(data, initial_state=REFERENCE_THROW, walkers=8, steps=800, seed=500 + k,
                       threads=1, progress=False)
        hits.append(covers(post.samples, TRUTH))
        z.append((post.mean - TRUTH) / post.std)
    cov = coverage_summary(np.array(hits), NAMES)
    z_rms = float(np.sqrt(np.mean(np.square(z))))
    bands = calibration_bands(np.size(z))
    assert bands["z_rms"][0] <= z_rms <= bands["z_rms"][1], (z_rms, bands)
    for lvl in ("68%", "95%"):
        assert bands[lvl][0] <= cov[lvl]["all"] <= bands[lvl][1], (cov, bands)


def test_calibration_bands_accept_calibrated_and_reject_overconfident_intervals():
    """The bands hold for honest z-scores and reject ones whose sigma is 30 % or 40 % too small,
    most of the time, at the footage calibration's CI size (12 seeds x 4 parameters)."""
    n = 48
    bands = calibration_bands(n)
    rng = np.random.default_rng(0)
    honest = np.sqrt(np.mean(rng.normal(size=(2000, n)) ** 2, axis=1))
    narrow = np.sqrt(np.mean((rng.normal(size=(2000, n)) / 0.7) ** 2, axis=1))
    narrower = np.sqrt(np.mean((rng.normal(size=(2000, n)) / 0.6) ** 2, axis=1))
    lo, hi = bands["z_rms"]
    assert np.mean((honest >= lo) & (honest <= hi)) > 0.995
    assert np.mean(narrow > hi) > 0.6
    assert np.mean(narrower > hi) > 0.9
    # coverage bands are centred on the nominal levels and shrink as 1 / sqrt(n)
    for lvl, p in (("68%", 0.68), ("95%", 0.95)):
        a, b = calibration_bands(4 * n)[lvl]
        c, d = bands[lvl]
        assert a < p < b or b == 1.0
        np.testing.assert_allclose(p - a, 0.5 * (p - c), rtol=1e-12)
