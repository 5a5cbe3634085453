"""The compiled Dormand-Prince integrator against the scipy reference and its own theory."""

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scipy.integrate import solve_ivp
from scipy.integrate._ivp.rk import RK45
from scipy.optimize import brentq

import dynamics as dy
from dynamics import integrator as ig
from dynamics.model import rhs_into

DISC = dy.DEFAULT_DISC.to_array()
T3 = np.arange(901) / 300.0  # 3 s at 300 Hz


def _spread():
    """A spread of plausible throws over all literature sets (plus the seed reference throw)."""
    rng = np.random.default_rng(2024)
    names = list(dy.LITERATURE)
    cases = [(dy.REFERENCE_THROW.to_array(), "seed"), (dy.REFERENCE_THROW.to_array(), "hummel2003")]
    for k in range(8):
        s = dy.REFERENCE_THROW.to_array()
        s[2] = rng.uniform(0.8, 2.0)
        s[3], s[4], s[5] = rng.uniform(8, 20), rng.uniform(-2, 2), rng.uniform(-1, 3)
        s[6], s[7] = rng.uniform(-0.3, 0.3), rng.uniform(-0.3, 0.1)
        s[9], s[10] = rng.uniform(-1, 1), rng.uniform(-1, 1)
        s[11] = rng.choice([-1.0, 1.0]) * rng.uniform(30, 120)
        cases.append((s, names[k % len(names)]))
    return cases


SPREAD = _spread()


def test_tableau_is_dormand_prince():
    # Independent source: scipy's RK45 tableau (same method).
    A = np.array([[ig.A21, 0, 0, 0, 0], [ig.A31, ig.A32, 0, 0, 0], [ig.A41, ig.A42, ig.A43, 0, 0],
                  [ig.A51, ig.A52, ig.A53, ig.A54, 0], [ig.A61, ig.A62, ig.A63, ig.A64, ig.A65]])
    np.testing.assert_allclose(A, RK45.A[1:], rtol=1e-15, atol=0)
    np.testing.assert_allclose([ig.B1, 0, ig.B3, ig.B4, ig.B5, ig.B6], RK45.B, rtol=1e-15)
    np.testing.assert_allclose([ig.E1, 0, ig.E3, ig.E4, ig.E5, ig.E6, ig.E7], RK45.E, rtol=1e-14)
    np.testing.assert_allclose(ig.P, RK45.P, rtol=1e-14)
    # Consistency: rows of A sum to c; the weights sum to 1 (order conditions of order 1).
    np.testing.assert_allclose(A.sum(axis=1), RK45.C[1:], rtol=1e-15)
    assert sum([ig.B1, ig.B3, ig.B4, ig.B5, ig.B6]) == pytest.approx(1.0, abs=1e-15)


@pytest.mark.parametrize("k", range(len(SPREAD)))
def test_compiled_matches_reference_within_1e6_m(k):
    s0, name = SPREAD[k]
    a = dy.simulate(s0, T3, coefficients=name)
    b = dy.simulate(s0, T3, coefficients=name, method="reference")
    assert a.landed == b.landed
    n = min(len(a), len(b))
    assert abs(len(a) - len(b)) <= 1
    assert np.abs(a.positions[:n] - b.positions[:n]).max() <= 1e-6
    if a.landed:
        assert abs(a.landing_time - b.landing_time) < 1e-7
        assert np.abs(a.landing_state[:3] - b.landing_state[:3]).max() <= 1e-6


@pytest.mark.parametrize("name", ["seed", "hummel2003"])
def test_compiled_matches_reference_over_full_3s_airborne(name):
    # Ground lowered so that the whole 3 s are integrated (the disc passes z = 0 at ~2.2 s).
    a = dy.simulate(dy.REFERENCE_THROW, T3, coefficients=name, ground=-50.0)
    b = dy.simulate(dy.REFERENCE_THROW, T3, coefficients=name, ground=-50.0, method="reference")
    assert len(a) == len(b) == T3.size and not a.landed
    assert np.abs(a.positions - b.positions).max() <= 1e-6


def _reference_solution(s0, coef, t_end, rtol=1e-13, atol=1e-13):
    buf = np.empty(12)

    def f(_t, y):
        rhs_into(y, coef, DISC, buf)
        return buf.copy()

    return solve_ivp(f, (0.0, t_end), s0, method="DOP853", rtol=rtol, atol=atol,
                     dense_output=True)


def test_fixed_step_error_falls_at_fifth_order():
    s0 = dy.REFERENCE_THROW.to_array()
    coef = dy.LITERATURE["seed"].to_array()
    t_end = 1.0
    exact = _reference_solution(s0, coef, t_end).y[:, -1]
    steps = np.array([120, 240, 480, 960])  # asymptotic range (h <= 8 ms)
    errors = []
    for n in steps:
        y, _ = ig.integrate_fixed(s0, t_end, n, coef, DISC)
        errors.append(np.abs(y - exact).max())
    slope = np.polyfit(np.log(steps), np.log(errors), 1)[0]
    assert -5.6 < slope < -4.5  # global error O(h^5)
    # The embedded local error estimate is O(h^5) per step.
    est = [ig.integrate_fixed(s0, t_end, n, coef, DISC)[1] for n in steps]
    slope_est = np.polyfit(np.log(steps), np.log(est), 1)[0]
    assert -5.6 < slope_est < -4.5


def test_error_falls_as_tolerance_tightens():
    s0 = dy.REFERENCE_THROW.to_array()
    ref = dy.simulate(s0, T3, ground=-50.0, method="reference")
    tols = np.array([1e-4, 1e-5, 1e-6, 1e-7, 1e-8])
    errors = [np.abs(dy.simulate(s0, T3, ground=-50.0, rtol=tol, atol=tol).positions
                     - ref.positions).max() for tol in tols]
    assert np.all(np.diff(errors) < 0)
    # Error-per-step control with local extrapolation: global error ~ tol^1 for DP5.
    slope = np.polyfit(np.log(tols), np.log(errors), 1)[0]
    assert 0.8 < slope < 1.3


@pytest.mark.parametrize("ground", [0.0, 0.4])
def test_ground_contact_matches_brentq_on_reference_dense_output(ground):
    s0 = dy.REFERENCE_THROW.to_array()
    coef = dy.LITERATURE["seed"].to_array()
    sol = _reference_solution(s0, coef, 3.0)
    z = sol.sol(T3)[2] - ground
    i = int(np.flatnonzero(z < 0)[0])
    t_root = brentq(lambda t: sol.sol(t)[2] - ground, T3[i - 1], T3[i], xtol=1e-15, rtol=1e-15)
    a = dy.simulate(s0, T3, ground=ground)
    assert a.landed
    assert abs(a.landing_time - t_root) < 1e-8
    # At tight tolerances the root-find on the dense output is itself accurate to ~1e-12 s.
    tight = dy.simulate(s0, T3, ground=ground, rtol=1e-11, atol=1e-13)
    assert abs(tight.landing_time - t_root) < 1e-11
    assert abs(tight.landing_state[2] - ground) < 1e-12
    np.testing.assert_allclose(tight.landing_state, sol.sol(t_root), rtol=1e-9, atol=1e-10)
    # Samples stop at landing; all earlier requested times are present.
    assert len(a) == i and a.t[-1] < a.landing_time < T3[i]
    assert np.all(a.z >= ground)


def test_batch_equals_loop_of_single_calls():
    rng = np.random.default_rng(5)
    n = 12
    s0 = np.array([SPREAD[k % len(SPREAD)][0] for k in range(n)])
    coefs = np.array([dy.LITERATURE[SPREAD[k % len(SPREAD)][1]].to_array() for k in range(n)])
    coefs[:, :4] *= rng.uniform(0.8, 1.2, (n, 4))
    s0[0, 10], s0[0, 11] = 25.0, 0.0  # no spin, pitching at 25 rad/s: hits |theta| = 89 deg
    s0[7, 3] = np.nan  # a bad state is flagged, not raised
    res = dy.simulate_batch(s0, T3, coefficients=coefs)
    assert res.states.shape == (n, T3.size, 12)
    assert not res.ok[0] and not res.ok[7] and res.ok.sum() == n - 2
    for k in range(n):
        if not res.ok[k]:
            continue
        one = dy.simulate(s0[k], T3, coefficients=dy.Coefficients.from_array(coefs[k]))
        assert res.n_valid[k] == len(one)
        np.testing.assert_array_equal(res.states[k, : len(one)], one.states)
        assert np.all(np.isnan(res.states[k, len(one):]))
        assert res.landed[k] == one.landed
        np.testing.assert_array_equal(res.landing_time[k], one.landing_time)
        np.testing.assert_array_equal(res.landing_state[k], one.landing_state)
    with pytest.raises(ValueError, match="theta"):
        dy.simulate(s0[0], T3, coefficients=dy.Coefficients.from_array(coefs[0]))


def test_batch_broadcasts_a_single_state_over_coefficients():
    coefs = np.array([dy.LITERATURE[n].to_array() for n in dy.LITERATURE])
    res = dy.simulate_batch(dy.REFERENCE_THROW.to_array(), T3, coefficients=coefs)
    assert res.ok.all() and res.states.shape[0] == len(dy.LITERATURE)
    for k, name in enumerate(dy.LITERATURE):
        one = dy.simulate(dy.REFERENCE_THROW, T3, coefficients=name)
        np.testing.assert_array_equal(res.states[k, : len(one)], one.states)


@settings(max_examples=40, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow])
@given(
    z=st.floats(0.3, 3.0), vx=st.floats(-25, 25), vy=st.floats(-10, 10), vz=st.floats(-5, 8),
    phi=st.floats(-0.8, 0.8), theta=st.floats(-0.8, 0.8), gamma=st.floats(-3.2, 3.2),
    dphi=st.floats(-5, 5), dtheta=st.floats(-5, 5), dgamma=st.floats(-150, 150),
    name=st.sampled_from(sorted(dy.LITERATURE)),
)
def test_random_plausible_throws_never_produce_nan(z, vx, vy, vz, phi, theta, gamma, dphi,
                                                   dtheta, dgamma, name):
    s0 = dy.InitialState(z=z, vx=vx, vy=vy, vz=vz, phi=phi, theta=theta, gamma=gamma,
                         dphi=dphi, dtheta=dtheta, dgamma=dgamma)
    try:
        traj = dy.simulate(s0, T3, coefficients=name)
    except ValueError as exc:  # the only allowed failure: the documented Euler singularity
        assert "theta" in str(exc)
        res = dy.simulate_batch(s0.to_array(), T3, coefficients=name)
        assert not res.ok[0] and np.all(np.isfinite(res.states[0, : res.n_valid[0]]))
        return
    assert len(traj) >= 1 and np.all(np.isfinite(traj.states))
    assert traj.landed or len(traj) == T3.size
    if traj.landed:
        assert np.all(np.isfinite(traj.landing_state)) and traj.landing_time <= T3[-1]


def test_irregular_camera_timestamps_and_time_offset():
    # Jittered, non-uniform timestamps starting at t0 = 0.7 s: the model is autonomous, so the
    # result equals the reference at the same offsets, and a shift of the times changes nothing.
    rng = np.random.default_rng(9)
    times = 0.7 + np.cumsum(rng.uniform(0.001, 0.02, 200))
    a = dy.simulate(dy.REFERENCE_THROW, times, ground=-50.0)
    b = dy.simulate(dy.REFERENCE_THROW, times, ground=-50.0, method="reference")
    assert len(a) == len(b) == times.size
    assert np.abs(a.positions - b.positions).max() <= 1e-6
    c = dy.simulate(dy.REFERENCE_THROW, times - 0.7, ground=-50.0)
    np.testing.assert_allclose(c.states, a.states, rtol=0, atol=1e-8)
    np.testing.assert_array_equal(a.t, times)
