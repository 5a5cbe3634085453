"""Boundary validation, edge cases of the model, coefficient sets and the CSV form."""

import math

import numpy as np
import pytest

import dynamics as dy
from dynamics.state import THETA_LIMIT, parse_throw

T = np.arange(301) / 300.0


# --- edge cases of the model: defined, finite, no drift ------------------------------------

def test_velocity_along_the_disc_normal_is_finite_and_does_not_drift():
    # Flat disc falling straight down: v is along -n, alpha = +90 deg, the in-plane axis is
    # undefined. By symmetry no sideways force may appear.
    s0 = dy.InitialState(z=3.0, vz=-5.0, dgamma=40.0)
    traj = dy.simulate(s0, T)
    assert np.all(np.isfinite(traj.states)) and traj.landed
    assert np.abs(traj.x).max() < 1e-12 and np.abs(traj.y).max() < 1e-12
    assert dy.angle_of_attack(traj.states[0]) == pytest.approx(math.pi / 2)
    # Drag only: the fall is slower than free fall.
    assert traj.landing_time > (-5.0 + math.sqrt(25 + 2 * 9.81 * 3.0)) / 9.81
    # Rising along the normal: alpha = -90 deg, also finite.
    up = dy.simulate(dy.InitialState(z=1.0, vz=6.0, dgamma=-30.0), T)
    assert np.all(np.isfinite(up.states))
    assert dy.angle_of_attack(up.states[0]) == pytest.approx(-math.pi / 2)
    assert np.abs(up.x).max() < 1e-12 and np.abs(up.y).max() < 1e-12


def test_tilted_disc_with_velocity_along_its_normal_is_finite():
    s = dy.InitialState(z=2.0, phi=0.3, theta=-0.4).to_array()
    n = dy.rotation_matrix(s[6], s[7])[2]
    s[3:6] = -4.0 * n
    traj = dy.simulate(s, T)
    assert np.all(np.isfinite(traj.states)) and len(traj) > 10


def test_zero_speed_is_finite():
    traj = dy.simulate(dy.InitialState(z=2.0), T)
    assert np.all(np.isfinite(traj.states)) and traj.landed
    # Starting from rest, drag only slows the fall: lands no earlier than in vacuum.
    assert traj.landing_time >= math.sqrt(2 * 2.0 / 9.81)
    assert np.all(np.isfinite(traj.landing_state))


# --- bad input: a ValueError naming the field ----------------------------------------------

@pytest.mark.parametrize("theta", [THETA_LIMIT, -THETA_LIMIT, math.pi / 2, -1.6])
def test_theta_at_the_singularity_is_rejected(theta):
    with pytest.raises(ValueError, match="theta"):
        dy.simulate(dy.InitialState(theta=theta, vx=10.0), T)


def test_theta_reaching_the_singularity_during_flight_is_an_error():
    s0 = dy.InitialState(z=2.0, vx=10.0, dtheta=25.0)
    with pytest.raises(ValueError, match="theta"):
        dy.simulate(s0, T)
    res = dy.simulate_batch(s0.to_array(), T, coefficients="seed")
    assert not res.ok[0] and 0 < res.n_valid[0] < T.size
    assert np.all(np.abs(res.states[0, : res.n_valid[0], 7]) < THETA_LIMIT)


@pytest.mark.parametrize("field", ["x", "vz", "theta", "dgamma"])
@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_non_finite_state_names_the_field(field, bad):
    s = dict(dy.REFERENCE_THROW.as_dict())
    s[field] = bad
    with pytest.raises(ValueError, match=field):
        dy.simulate(s, T)
    arr = dy.REFERENCE_THROW.to_array()
    arr[dy.STATE_NAMES.index(field)] = bad
    with pytest.raises(ValueError, match=field):
        dy.simulate(arr, T)
    assert not dy.simulate_batch(arr, T, coefficients="seed").ok[0]


@pytest.mark.parametrize("n", [0, 11, 13])
def test_wrong_length_state_is_rejected(n):
    with pytest.raises(ValueError, match="initial_state"):
        dy.simulate(np.zeros(n), T)


def test_unknown_state_name_is_rejected():
    with pytest.raises(ValueError, match="vw"):
        dy.simulate({"vw": 1.0}, T)


@pytest.mark.parametrize("times", [[0.0, 0.2, 0.1], [0.0, 0.0, 0.1], [0.0, math.nan], [],
                                   [[0.0, 0.1]]])
def test_bad_times_are_rejected(times):
    with pytest.raises(ValueError, match="times"):
        dy.simulate(dy.REFERENCE_THROW, times)


def test_start_under_ground_is_rejected():
    with pytest.raises(ValueError, match="z"):
        dy.simulate(dy.InitialState(z=-0.01, vx=10.0), T)
    with pytest.raises(ValueError, match="z"):
        dy.simulate(dy.InitialState(z=0.5, vx=10.0), T, ground=1.0)
    assert not dy.simulate_batch(dy.InitialState(z=-0.01).to_array(), T,
                                 coefficients="seed").ok[0]


def test_bad_method_and_tolerances_are_rejected():
    with pytest.raises(ValueError, match="method"):
        dy.simulate(dy.REFERENCE_THROW, T, method="euler")
    with pytest.raises(ValueError, match="rtol"):
        dy.simulate(dy.REFERENCE_THROW, T, rtol=0.0)
    with pytest.raises(ValueError, match="atol"):
        dy.simulate(dy.REFERENCE_THROW, T, atol=-1.0)


def test_batch_shape_errors_are_rejected():
    with pytest.raises(ValueError, match="initial_states"):
        dy.simulate_batch(np.zeros((3, 11)), T, coefficients="seed")
    with pytest.raises(ValueError, match="coefficient"):
        dy.simulate_batch(np.zeros((3, 12)), T, coefficients=np.zeros((2, 11)))


def test_single_time_returns_the_initial_state():
    traj = dy.simulate(dy.REFERENCE_THROW, [0.5])
    np.testing.assert_array_equal(traj.states[0], dy.REFERENCE_THROW.to_array())
    assert not traj.landed


# --- coefficients -----------------------------------------------------------------------

def test_seed_aliases_equal_hummel_names():
    base = dy.LITERATURE["seed"]
    a = dy.Coefficients.from_mapping({"PL0": 0.2, "PLa": 2.0, "PD0": 0.1, "PDa": 0.5}, base=base)
    b = base.replace(CL0=0.2, CLa=2.0, CD0=0.1, CDa=0.5)
    assert a == b and a.CL0 == 0.2 and a.CDa == 0.5
    assert base.replace(PL0=0.4).CL0 == 0.4
    assert dy.canonical_name("PDa") == "CDa"


@pytest.mark.parametrize("value", [math.nan, math.inf, "abc", None])
def test_coefficient_validation(value):
    with pytest.raises(ValueError, match="CM0"):
        dy.LITERATURE["seed"].replace(CM0=value)


def test_coefficient_errors():
    with pytest.raises(ValueError, match="alpha0"):
        dy.LITERATURE["seed"].replace(alpha0=2.0)
    with pytest.raises(ValueError, match="XY"):
        dy.canonical_name("XY")
    with pytest.raises(ValueError, match="missing"):
        dy.Coefficients.from_mapping({"CL0": 0.1})
    with pytest.raises(ValueError, match="unknown coefficient set"):
        dy.simulate(dy.REFERENCE_THROW, T, coefficients="nope")
    with pytest.raises(ValueError, match="11"):
        dy.Coefficients.from_array(np.zeros(10))
    c = dy.LITERATURE["hummel2003"]
    assert dy.Coefficients.from_array(c.to_array()) == c


def test_literature_sets():
    seed = dy.LITERATURE["seed"]
    assert (seed.CL0, seed.CLa, seed.CD0, seed.CDa) == (0.33, 1.9, 0.18, 0.69)
    assert seed.alpha0 == pytest.approx(math.radians(-4.0))
    h = dy.LITERATURE["hummel2003"]
    assert (h.CL0, h.CLa, h.CD0, h.CDa) == (0.3331, 1.9124, 0.1769, 0.685)
    assert (h.CM0, h.CMa, h.CMq, h.CRr, h.CRp, h.CNr) == (-0.0821, 0.4338, -0.0144, 0.00171,
                                                          -0.0125, -3.41e-5)
    assert h.alpha0 == pytest.approx(-h.CL0 / h.CLa)
    rows = {"potts_crowther": (0.2, 2.96, 0.08, 2.72), "yasuda": (0.08, 2.4, 0.1, 2.3),
            "stilley_carstens": (0.15, 2.8, 0.1, 2.5)}
    for name, row in rows.items():
        c = dy.LITERATURE[name]
        assert (c.CL0, c.CLa, c.CD0, c.CDa) == row
        assert (c.CM0, c.CMa, c.CMq, c.CRr, c.CRp, c.CNr, c.alpha0) == (
            seed.CM0, seed.CMa, seed.CMq, seed.CRr, seed.CRp, seed.CNr, seed.alpha0)
    # Different sets give different flights (the coefficients really reach the RHS).
    z = {n: dy.simulate(dy.REFERENCE_THROW, T, coefficients=n).z[-1] for n in dy.LITERATURE}
    assert len({round(v, 6) for v in z.values()}) == len(z)


# --- the throw string -----------------------------------------------------------------------

def test_parse_throw():
    s = parse_throw("x=0, z=1.5,vx=10,theta=-0.25,dgamma=50")
    assert s == dy.InitialState(z=1.5, vx=10.0, theta=-0.25, dgamma=50.0)
    assert parse_throw("") == dy.InitialState()
    for bad, field in [("q=1", "q"), ("vx=ten", "vx"), ("vx=1,vx=2", "vx"), ("vx", "vx"),
                       ("vz=inf", "vz")]:
        with pytest.raises(ValueError, match=field):
            parse_throw(bad)


# --- CSV round trip ------------------------------------------------------------------------

def test_trajectory_csv_round_trip(tmp_path):
    traj = dy.simulate(dy.REFERENCE_THROW, np.arange(901) / 300.0)
    path = tmp_path / "traj.csv"
    traj.to_csv(path)
    assert path.read_text().splitlines()[0] == ",".join(dy.CSV_HEADER)
    assert dy.CSV_HEADER == ("t", *dy.STATE_NAMES)
    back = dy.Trajectory.from_csv(path)
    np.testing.assert_allclose(back.t, traj.t, rtol=1e-11, atol=1e-15)
    np.testing.assert_allclose(back.states, traj.states, rtol=1e-11, atol=1e-12)
    path.write_text("t,x,y\n0,1,2\n")
    with pytest.raises(ValueError, match="header"):
        dy.Trajectory.from_csv(path)
    with pytest.raises(ValueError, match="does not exist"):
        dy.Trajectory.from_csv(tmp_path / "missing.csv")
