"""Footage mode: the initial state is unknown (nuisance parameters with weak priors).

Nine initial-state values are free (``FOOTAGE_NUISANCE``); ``gamma0 dphi0 dtheta0`` are held,
and the physics behind that is tested here: the spin angle has no effect at all, and initial
wobble is absorbed by the orientation to micrometres. The footage posterior is still a thin,
slightly curved ridge in 13 dimensions (autocorrelation time of a few hundred steps, so a run to
convergence takes 7,500-18,000 steps): the recovery test checks the optimum, the Laplace width and
a short chain, the sampler's settings, and that the short chain is honestly reported as not
converged. That footage-mode chains converge (> 50 tau, tau stable to 1 %) and cover the truth
as they claim is checked on rendered, tracked footage by CI's calibration
(``scripts/calibration_footage.py --check``, every chain must converge).
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import least_squares

from dynamics import LITERATURE, REFERENCE_THROW, simulate
from inference import FOOTAGE_NUISANCE, INITIAL_NAMES, Prior, build_posterior, fit, jacobian
from inference.synthetic import synthetic_track

NAMES = ("CL0", "CLa", "CD0", "CDa")
TRUTH = np.array([LITERATURE["seed"].as_dict()[n] for n in NAMES])


def test_footage_mode_recovers_coefficients_within_three_sigma():
    data = synthetic_track(seed=31)
    with pytest.warns(RuntimeWarning, match="not converged"):
        post = fit(data, seed=31, steps=1000, threads=1, progress=False)
    assert post.names == NAMES + FOOTAGE_NUISANCE
    assert post.settings["mode"] == "footage" and not post.converged
    # the ridge along the spin is straightened and differential-evolution moves are used
    assert post.settings["moves"].startswith("DEMove")
    assert post.settings["straightened_ridge"]["parameter"] == "dgamma0"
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
    assert post.optimum.x[post.names.index("dgamma0")] > 0
    # not knowing the throw costs information: wider than the known-throw Cramer-Rao widths
    known, *_ = build_posterior(data, initial_state=REFERENCE_THROW)
    J = jacobian(known, TRUTH)
    s_known = np.sqrt(np.diag(np.linalg.inv(J.T @ J)))
    assert np.all(laplace[:4] > 2 * s_known), (laplace[:4], s_known)


def test_spin_angle_has_no_effect_on_the_flight():
    """gamma0 is held in footage mode because no force or moment depends on it."""
    t = np.arange(0.0, 2.0, 0.01)
    s = REFERENCE_THROW.to_array()
    tight = {"rtol": 1e-11, "atol": 1e-12}
    a = simulate(s, t, **tight).states
    s2 = s.copy()
    s2[8] = 1.3
    b = simulate(s2, t, **tight).states
    # identical up to the integrator's error control (gamma enters only its error norm)
    np.testing.assert_allclose(b[:, :8], a[:, :8], rtol=0, atol=1e-10)
    np.testing.assert_allclose(b[:, 8] - a[:, 8], 1.3, atol=1e-9)


@pytest.mark.parametrize("wobble", [(1.0, 0.0), (0.0, -1.0)])
def test_initial_wobble_is_absorbed_by_the_orientation(wobble):
    """dphi0, dtheta0 are held in footage mode: a throw with 1 rad/s of wobble moves the disc
    by centimetres, but a wobble-free throw with adjusted phi0, theta0, dgamma0 and v0
    reproduces it to micrometres (the nutation only shifts the mean orientation)."""
    t = np.arange(0.0, 2.0, 0.01)
    s = REFERENCE_THROW.to_array()
    w = s.copy()
    w[9], w[10] = wobble
    target = simulate(w, t).positions

    def resid(p):
        q = s.copy()
        q[[6, 7, 11, 3, 4, 5]] += p
        return (simulate(q, t).positions - target).ravel()

    sol = least_squares(resid, np.zeros(6), x_scale=[0.01, 0.01, 1.0, 0.01, 0.01, 0.01])
    before = np.sqrt(np.mean(resid(np.zeros(6)) ** 2))
    after = np.sqrt(np.mean(sol.fun ** 2))
    assert before > 0.02, before
    assert after < 2e-5 and np.abs(sol.fun).max() < 2e-4, (after, np.abs(sol.fun).max())


def test_prior_on_a_held_value_frees_it():
    data = synthetic_track(seed=0)
    lp, *_ = build_posterior(data)
    assert lp.names[4:] == FOOTAGE_NUISANCE and "dphi0" not in lp.names
    lp2, *_ = build_posterior(data, priors={"dphi0": Prior.gaussian(0.0, 2.0)})
    assert lp2.names[4:] == tuple(n for n in INITIAL_NAMES if n in FOOTAGE_NUISANCE + ("dphi0",))
    # the held value is what the model sees
    x = np.r_[TRUTH, lp.space.nuisance_from_state(REFERENCE_THROW.to_array())]
    states, _ = lp.space.unpack(x[None])
    np.testing.assert_array_equal(states[0], REFERENCE_THROW.to_array())
