"""Default coefficient priors: they cover every shipped set, keep the model physical, and give
honest known-throw fits of every set.

Independent truths: the literature values themselves; the drag of the model's own right-hand
side (``dynamics.rhs``); the Cramer-Rao bound from the model's Jacobian at the truth
(``tests/cramer_rao.py``, no inference code); the truth of synthetic tracks.
"""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest
from cramer_rao import cramer_rao

from dynamics import DEFAULT_DISC, FITTABLE_NAMES, LITERATURE, REFERENCE_THROW, rhs
from inference import (
    DEFAULT_BOUNDS,
    PRIOR_SETS,
    THESIS_BOUNDS,
    build_posterior,
    default_prior,
    fit,
    least_squares_fit,
)
from inference.cli import build_parser, prior_options
from inference.synthetic import synthetic_track

FREE = ("CL0", "CLa", "CD0", "CDa")


def test_default_bounds_cover_every_shipped_set_with_margin():
    for name in FITTABLE_NAMES:
        lo, hi = DEFAULT_BOUNDS[name]
        values = np.array([getattr(c, name) for c in LITERATURE.values()])
        # every literature value lies inside, at least 30 % of its own size from each bound
        margin = 0.3 * np.abs(values)
        assert np.all(values - margin > lo) and np.all(values + margin < hi), (name, values)
    # the thesis's box leaves out the three sets with CDa > 1: what the default prior fixes
    outside = [s for s, c in LITERATURE.items() if not THESIS_BOUNDS["CDa"][0] < c.CDa
               < THESIS_BOUNDS["CDa"][1]]
    assert outside == ["potts_crowther", "yasuda", "stilley_carstens"]
    assert set(PRIOR_SETS) == {"default", "thesis"}
    assert default_prior("PDa", prior_set="thesis").high == 1.0      # seed spelling accepted
    with pytest.raises(ValueError, match="unknown prior set 'wide'; known sets: default, thesis"):
        default_prior("CDa", prior_set="wide")


def _drag_coefficient(coef: np.ndarray, alpha: float) -> float:
    """The model's drag coefficient at angle of attack ``alpha``, from its right-hand side: with
    velocity v along x and the disc pitched to ``theta = -alpha``, F/m + g z = Q/m (CL e_L - CD v/V)
    and e_L is normal to v, so CD = -(a + g z) . v/V / (Q / m)."""
    disc = DEFAULT_DISC
    state = np.zeros(12)
    state[3], state[7] = 10.0, -alpha
    a = rhs(state, coef, disc.to_array())[3:6] + np.array([0.0, 0.0, disc.g])
    q_over_m = 0.5 * disc.rho * disc.area * 10.0**2 / disc.mass
    return -a[0] / q_over_m


def test_default_bounds_keep_drag_positive_at_every_angle_of_attack():
    alphas = np.linspace(-math.pi / 2 + 1e-3, math.pi / 2 - 1e-3, 41)
    base = LITERATURE["seed"].to_array()
    rng = np.random.default_rng(0)

    def min_drag(bounds: dict) -> float:
        lo = np.array([bounds["CD0"][0], bounds["CDa"][0]])
        hi = np.array([bounds["CD0"][1], bounds["CDa"][1]])
        # the box's corners (just inside) and random points in it
        corners = np.array([[a, b] for a in (lo[0], hi[0]) for b in (lo[1], hi[1])])
        corners = corners + 1e-6 * np.sign(0.5 * (lo + hi) - corners)
        points = np.concatenate([corners, rng.uniform(lo, hi, (20, 2))])
        out = np.inf
        for cd0, cda in points:
            coef = base.copy()
            coef[2], coef[3] = cd0, cda
            out = min(out, min(_drag_coefficient(coef, a) for a in alphas))
        return out

    # the model's own drag reads back (CD = CD0 + CDa (alpha - alpha0)^2 at the seed values)
    assert _drag_coefficient(base, 0.3) == pytest.approx(0.18 + 0.69 * (0.3 - base[10]) ** 2)
    assert min_drag(DEFAULT_BOUNDS) > 0.0
    assert min_drag(THESIS_BOUNDS) < -1.0     # the thesis's box allows negative drag


def test_cli_prior_sets():
    parse = build_parser().parse_args
    assert prior_options(parse(["t.csv", "--prior", "thesis"])) == (None, "thesis")
    priors, name = prior_options(parse(["t.csv", "--prior", "CDa=flat:0:3"]))
    assert name == "default" and priors["CDa"].high == 3.0
    with pytest.raises(ValueError, match="use a prior set \\(default, thesis\\)"):
        prior_options(parse(["t.csv", "--prior", "wide"]))
    with pytest.raises(ValueError, match="give one prior set"):
        prior_options(parse(["t.csv", "--prior", "thesis", "--prior", "default"]))


@pytest.mark.parametrize("coefficients", list(LITERATURE))
def test_known_throw_laplace_fits_of_every_set_match_truth_and_cramer_rao(coefficients):
    """The fit's least-squares stage (default prior, errors refitted) on the thesis
    experiment made from each shipped set, 3 noise seeds: every estimate within 3 sigma of
    the truth and every Laplace sigma within 0.75-1.35 of the Cramer-Rao bound."""
    truth = np.array([getattr(LITERATURE[coefficients], n) for n in FREE])
    for seed in range(3):
        data = synthetic_track(coefficients=coefficients, seed=100 + seed)
        logpost, *_ = build_posterior(data, initial_state=REFERENCE_THROW,
                                      coefficients=coefficients)
        lsq = least_squares_fit(logpost)
        x, sd = lsq.optimum.x, np.sqrt(np.diag(lsq.optimum.cov))
        crb, _ = cramer_rao(data.t, 0.05, coefficients=coefficients)
        z, ratio = (x - truth) / sd, sd / crb
        assert np.all(np.abs(z) < 3.0), (seed, z)
        assert np.all((ratio > 0.75) & (ratio < 1.35)), (seed, ratio)


def test_known_throw_emcee_fit_of_potts_crowther_with_the_default_prior():
    """The issue's case (Potts & Crowther data, the thesis's throw, 100 Hz, 5 cm), sampled:
    the truth inside 3 sigma, sigma within 0.75-1.35 of Cramer-Rao, no warning but the chain's
    length (2000 steps are ~50 tau, ~800 effective samples: sigma to ~3 %)."""
    truth = np.array([getattr(LITERATURE["potts_crowther"], n) for n in FREE])
    data = synthetic_track(coefficients="potts_crowther", seed=7)
    with warnings.catch_warnings():          # 2,000 steps are at the 50 tau mark
        warnings.filterwarnings("ignore", "emcee chain not converged", RuntimeWarning)
        post = fit(data, initial_state=REFERENCE_THROW, coefficients="potts_crowther",
                   walkers=16, steps=2000, threads=1, seed=7, progress=False)
    crb, _ = cramer_rao(data.t, 0.05, coefficients="potts_crowther")
    assert {w["code"] for w in post.warnings} <= {"not_converged"}
    assert np.all(post.n_eff > 300)
    assert np.all(np.abs((post.mean - truth) / post.std) < 3.0)
    ratio = post.std / crb
    assert np.all((ratio > 0.75) & (ratio < 1.35)), ratio
    assert post.settings["prior_set"] == "default"
    assert post.to_dict()["settings"]["priors"]["CDa"] == {"kind": "flat", "low": 0.0, "high": 5.0}
