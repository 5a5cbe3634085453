"""Footage mode on the built-in example: ``track`` the example footage, fit with the initial
state unknown, and recover the seed coefficients it was rendered with (issue: within 3 sigma).

A suite-sized chain (3,000 steps) is not converged (footage-mode tau is several hundred
steps); the posterior width it gives is compared with the Laplace width at the optimum so a
collapsed chain would fail, and the mean must be within 3 of those widths of the truth.
"""

from __future__ import annotations

import warnings

import numpy as np

from dynamics import LITERATURE
from inference import FOOTAGE_NUISANCE, fit
from synthetic_video import example_dir
from tracking import load_rig, track

NAMES = ("CL0", "CLa", "CD0", "CDa")
TRUTH = np.array([LITERATURE["seed"].as_dict()[n] for n in NAMES])


def test_footage_fit_of_the_example_recovers_the_rendered_coefficients(tmp_path):
    tr = track(rig=load_rig(example_dir() / "rig.json"), out=tmp_path / "run", recording=False)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)      # short chain: not converged
        post = fit(tr, steps=3000, seed=1, threads=1, progress=False)
    assert post.names == NAMES + FOOTAGE_NUISANCE
    assert post.settings["likelihood"] == "raw"
    laplace = np.sqrt(np.diag(post.optimum.cov))[:4]
    std = post.std[:4]
    # the chain explored the posterior (not stuck in the initial ball of 0.1 Laplace widths)
    assert np.all((std > 0.5 * laplace) & (std < 2.0 * laplace)), (std, laplace)
    z = (post.mean[:4] - TRUTH) / std
    assert np.all(np.abs(z) < 3.0), z
    # the track is mm-accurate, so the coefficients are far better known than the thesis's 5 cm
    assert np.all(std / np.abs(TRUTH) < 0.05), std / np.abs(TRUTH)
