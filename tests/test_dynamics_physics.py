"""Physics of the Hummel model through the compiled integrator: analytic limits, conservation
laws, symmetries, and the sign of the gyroscopic roll."""

import math

import numpy as np
import pytest

import dynamics as dy
from dynamics.model import rotation_matrix
from dynamics.state import DGAMMA, DPHI, DTHETA, GAMMA, PHI, THETA

ZERO = dy.Coefficients(**{n: 0.0 for n in dy.COEFFICIENT_NAMES})
TORQUE_FREE = dy.LITERATURE["seed"].replace(CM0=0, CMa=0, CMq=0, CRr=0, CRp=0, CNr=0)
DISC = dy.DEFAULT_DISC


def _times(duration=3.0, fps=300):
    return np.arange(int(round(duration * fps)) + 1) / fps


def test_force_free_limit_is_the_exact_parabola():
    s0 = dy.InitialState(x=0.5, y=-0.3, z=1.5, vx=12.0, vy=1.5, vz=3.0, theta=-0.2,
                         dgamma=40.0)
    traj = dy.simulate(s0, _times(), coefficients=ZERO)
    g = DISC.g
    t = traj.t
    exact = np.column_stack([s0.x + s0.vx * t, s0.y + s0.vy * t,
                             s0.z + s0.vz * t - 0.5 * g * t**2])
    assert traj.landed
    np.testing.assert_allclose(traj.positions, exact, rtol=0, atol=1e-9)
    np.testing.assert_allclose(traj.vz, s0.vz - g * t, rtol=0, atol=1e-9)
    t_land = (s0.vz + math.sqrt(s0.vz**2 + 2 * g * s0.z)) / g
    assert abs(traj.landing_time - t_land) < 1e-10
    assert abs(traj.landing_state[2]) < 1e-10
    # No samples after landing, and every requested time before landing is present.
    assert traj.t[-1] <= traj.landing_time < traj.t[-1] + 1 / 300
    # Torque-free, no initial wobble: gamma advances linearly, theta stays put.
    np.testing.assert_allclose(traj.gamma, s0.dgamma * t, rtol=0, atol=1e-9)
    np.testing.assert_allclose(traj.theta, s0.theta, rtol=0, atol=1e-12)


def _plane_omega(states):
    """w' = (dphi cos th, dtheta, dphi sin th + dgamma), plane coordinates (rad/s)."""
    th = states[:, THETA]
    return np.column_stack([states[:, DPHI] * np.cos(th), states[:, DTHETA],
                            states[:, DPHI] * np.sin(th) + states[:, DGAMMA]])


def _rotation_lab_to_body(phi, theta, gamma):
    """Full disc rotation Rz(gamma) B(theta) C(phi): lab -> spinning body coordinates."""
    cg, sg = math.cos(gamma), math.sin(gamma)
    G = np.array([[cg, sg, 0.0], [-sg, cg, 0.0], [0.0, 0.0, 1.0]])
    return G @ rotation_matrix(phi, theta)


def test_torque_free_spin_rate_energy_and_angular_momentum_are_conserved():
    # Lift and drag act, all moments are zero, and the disc starts wobbling (dphi, dtheta != 0).
    s0 = dy.InitialState(z=2.0, vx=14.0, vz=2.0, phi=0.2, theta=-0.15, dphi=1.5, dtheta=-2.0,
                         dgamma=60.0)
    traj = dy.simulate(s0, _times(), coefficients=TORQUE_FREE, rtol=1e-10, atol=1e-12)
    w = _plane_omega(traj.states)
    # Spin about the symmetry axis is conserved for a torque-free symmetric top (Euler eq. 3).
    np.testing.assert_allclose(w[:, 2], w[0, 2], rtol=1e-9)
    # Rotational energy 1/2 (Ixx (w1^2 + w2^2) + Izz w3^2) conserved.
    e_rot = 0.5 * (DISC.Ixx * (w[:, 0] ** 2 + w[:, 1] ** 2) + DISC.Izz * w[:, 2] ** 2)
    np.testing.assert_allclose(e_rot, e_rot[0], rtol=1e-9)
    # Lab-frame angular momentum L = R^T I w' conserved (ties eqs. 16-18 to the w' formula).
    inertia = np.array([DISC.Ixx, DISC.Ixx, DISC.Izz])
    L = np.array([rotation_matrix(p, th).T @ (inertia * wi)
                  for p, th, wi in zip(traj.phi, traj.theta, w, strict=True)])
    np.testing.assert_allclose(L, np.broadcast_to(L[0], L.shape), rtol=0, atol=1e-9 * abs(L[0]).max())
    assert np.ptp(traj.theta) > 0.01  # it really wobbled


def _translational_energy(traj):
    v2 = traj.vx**2 + traj.vy**2 + traj.vz**2
    return 0.5 * DISC.mass * v2 + DISC.mass * DISC.g * traj.z


@pytest.mark.parametrize("name", list(dy.LITERATURE))
def test_translational_mechanical_energy_never_increases(name):
    # Lift is perpendicular to v and CD >= 0, so d/dt (1/2 m v^2 + m g z) = -Q CD V <= 0.
    s0 = dy.InitialState(z=1.2, vx=15.0, vy=-2.0, vz=1.0, phi=0.3, theta=-0.2, dphi=0.5,
                         dgamma=-70.0)
    traj = dy.simulate(s0, _times(), coefficients=name)
    e = _translational_energy(traj)
    assert len(traj) > 100
    assert np.all(np.diff(e) <= 1e-9)
    assert e[-1] < e[0] - 1.0  # drag removed a sizeable share (J)


def test_total_energy_non_increasing_drag_only_torque_free():
    drag_only = ZERO.replace(CD0=0.1, CDa=0.7, alpha0=math.radians(-4))
    s0 = dy.InitialState(z=1.5, vx=12.0, vz=2.0, phi=-0.2, theta=0.1, dphi=2.0, dtheta=1.0,
                         dgamma=45.0)
    traj = dy.simulate(s0, _times(), coefficients=drag_only, rtol=1e-10, atol=1e-12)
    w = _plane_omega(traj.states)
    e_rot = 0.5 * (DISC.Ixx * (w[:, 0] ** 2 + w[:, 1] ** 2) + DISC.Izz * w[:, 2] ** 2)
    np.testing.assert_allclose(e_rot, e_rot[0], rtol=1e-9)
    total = _translational_energy(traj) + e_rot
    assert np.all(np.diff(total) <= 1e-9)
    # The energy lost equals the work done by drag, -int Q CD V dt (trapezoid, 300 Hz).
    v = np.sqrt(traj.vx**2 + traj.vy**2 + traj.vz**2)
    alpha = np.array([dy.angle_of_attack(s) for s in traj.states])
    cd = drag_only.CD0 + drag_only.CDa * (alpha - drag_only.alpha0) ** 2
    power = -0.5 * DISC.rho * DISC.area * v**3 * cd
    work = np.sum(0.5 * (power[1:] + power[:-1]) * np.diff(traj.t))
    assert total[-1] - total[0] == pytest.approx(work, rel=1e-3)


def _mirror(state):
    m = np.asarray(state, dtype=float).copy()
    for i in (1, 4, PHI, GAMMA, DPHI, DGAMMA):  # y, vy, phi, gamma, dphi, dgamma
        m[i] = -m[i]
    return m


@pytest.mark.parametrize("name", ["seed", "hummel2003"])
def test_mirror_symmetry(name):
    s0 = dy.InitialState(x=0.1, y=0.4, z=1.1, vx=13.0, vy=1.0, vz=1.5, phi=0.25, theta=-0.2,
                         gamma=0.3, dphi=0.7, dtheta=-0.4, dgamma=55.0).to_array()
    a = dy.simulate(s0, _times(), coefficients=name)
    b = dy.simulate(_mirror(s0), _times(), coefficients=name)
    assert len(a) == len(b)
    assert a.landed == b.landed
    np.testing.assert_allclose(a.landing_time, b.landing_time, rtol=0, atol=1e-12)
    np.testing.assert_allclose(b.y, -a.y, rtol=0, atol=1e-9)
    np.testing.assert_allclose(b.x, a.x, rtol=0, atol=1e-9)
    np.testing.assert_allclose(b.z, a.z, rtol=0, atol=1e-9)
    np.testing.assert_allclose(b.states, np.array([_mirror(s) for s in a.states]),
                               rtol=0, atol=1e-9)
    assert np.abs(a.y - a.y[0]).max() > 0.1  # the flight really curves sideways


@pytest.mark.parametrize("spin, side", [(-50.0, +1), (+50.0, -1)])
def test_pure_nose_up_moment_rolls_clockwise_disc_left(spin, side):
    # Only CM0 > 0 (nose-up pitching moment). Gyroscopic precession: for a disc spinning
    # clockwise seen from above (dgamma < 0, a right-hand backhand) the angular momentum
    # points down; a nose-up torque about the right axis tips it to the right, so the disc
    # normal n = R[2] tilts to the left (+y). Counter-clockwise spin rolls right (-y).
    coef = ZERO.replace(CM0=0.05)
    s0 = dy.InitialState(z=30.0, vx=12.0, dgamma=spin)
    traj = dy.simulate(s0, _times(1.0), coefficients=coef)
    n_y = np.array([rotation_matrix(p, th)[2, 1] for p, th in zip(traj.phi, traj.theta,
                                                                    strict=True)])
    assert side * n_y[-1] > 0.02
    assert np.all(side * n_y[1:] > 0)
    # Steady precession dphi = -My / (Izz w3) with the pitch torque about y_h = -y':
    # the mean roll rate over the first 0.2 s matches its sign and order of magnitude.
    early = traj.t <= 0.2
    v2 = traj.vx[early] ** 2 + traj.vz[early] ** 2
    torque = coef.CM0 * 0.5 * DISC.rho * DISC.area * v2 * DISC.diameter
    predicted = np.mean(torque / (DISC.Izz * spin))
    assert np.mean(traj.dphi[early]) == pytest.approx(predicted, rel=0.3)


def test_angular_velocity_formula_matches_rotation_finite_difference():
    # w' = (dphi cos th, dtheta, dphi sin th + dgamma) in plane coordinates must satisfy
    # dR/dt = -[w_body]x R for the full rotation R = Rz(gamma) B(theta) C(phi), w_body = Rz w'.
    rng = np.random.default_rng(7)
    a = rng.uniform(-1, 1, (3, 3))

    def angles(t):
        return (0.4 * np.sin(a[0, 0] * 3 * t + a[0, 1]) + 0.1 * a[0, 2],
                0.5 * np.sin(a[1, 0] * 2 * t + a[1, 1]) + 0.1 * a[1, 2],
                40.0 * t + a[2, 0] * np.sin(5 * t))

    def rates(t):
        return (0.4 * a[0, 0] * 3 * np.cos(a[0, 0] * 3 * t + a[0, 1]),
                0.5 * a[1, 0] * 2 * np.cos(a[1, 0] * 2 * t + a[1, 1]),
                40.0 + 5 * a[2, 0] * np.cos(5 * t))

    h = 1e-5
    for t in np.linspace(0.0, 1.0, 7):
        R = _rotation_lab_to_body(*angles(t))
        dR = (_rotation_lab_to_body(*angles(t + h)) - _rotation_lab_to_body(*angles(t - h))) / (2 * h)
        W = -dR @ R.T  # [w_body]x
        w_body = np.array([W[2, 1], W[0, 2], W[1, 0]])
        assert np.abs(W + W.T).max() < 1e-6  # skew-symmetric
        phi, theta, gamma = angles(t)
        dphi, dtheta, dgamma = rates(t)
        state = np.zeros(12)
        state[[PHI, THETA, GAMMA, DPHI, DTHETA, DGAMMA]] = phi, theta, gamma, dphi, dtheta, dgamma
        w_plane = _plane_omega(state[None, :])[0]
        cg, sg = math.cos(gamma), math.sin(gamma)
        w_expected = np.array([cg * w_plane[0] + sg * w_plane[1], -sg * w_plane[0] + cg * w_plane[1],
                               w_plane[2]])
        np.testing.assert_allclose(w_body, w_expected, rtol=0, atol=1e-5)


def _rhs_textbook(state, coef, disc):
    """The model's equations written plainly (divisions, atan2), as in dynamics.model's docstring."""
    vx, vy, vz = state[3:6]
    phi, theta = state[6], state[7]
    dphi, dtheta, dgamma = state[9:12]
    m, area, d, Ixx, Izz, rho, g = disc
    CL0, CLa, CD0, CDa, CM0, CMa, CMq, CRr, CRp, CNr, alpha0 = coef
    cp, sp, ct, st = math.cos(phi), math.sin(phi), math.cos(theta), math.sin(theta)
    R = np.array([[ct, sp * st, -st * cp], [0.0, cp, sp], [st, -sp * ct, cp * ct]])
    vp = R @ np.array([vx, vy, vz])
    V = math.sqrt(vx * vx + vy * vy + vz * vz)
    Vp = math.hypot(vp[0], vp[1])
    hx, hy = (vp[0] / Vp, vp[1] / Vp) if Vp > 1e-9 else (0.0, 0.0)
    alpha = math.atan2(-vp[2], Vp)
    Q = 0.5 * rho * area * V * V
    CL = CL0 + CLa * alpha
    CD = CD0 + CDa * (alpha - alpha0) ** 2
    sa, ca = -vp[2] / V, Vp / V
    F = Q * (CL * np.array([sa * hx, sa * hy, ca]) - CD * vp / V)
    acc = R.T @ F / m - np.array([0.0, 0.0, g])
    w1, w2, w3 = dphi * ct, dtheta, dphi * st + dgamma
    p, q, r = w1 * hx + w2 * hy, w1 * hy - w2 * hx, -w3
    m_roll = (math.sqrt(d / g) * CRr * r + CRp * p) * Q * d
    m_pitch = (CM0 + CMa * alpha + CMq * q) * Q * d
    Mx, My, Mz = m_roll * hx + m_pitch * hy, m_roll * hy - m_pitch * hx, CNr * w3
    ddphi = (Mx - Izz * dtheta * w3 + 2.0 * Ixx * dphi * dtheta * st) / (Ixx * ct)
    ddtheta = (My + Izz * dphi * ct * w3 - Ixx * dphi * dphi * st * ct) / Ixx
    ddgamma = Mz / Izz - ddphi * st - dphi * dtheta * ct
    return np.concatenate([[vx, vy, vz], acc, [dphi, dtheta, dgamma, ddphi, ddtheta, ddgamma]])


def test_compiled_rhs_equals_the_textbook_equations():
    """The optimised kernel (hoisted constants, no divisions, inlined atan) is the same model."""
    from dynamics.model import derive_parameters, rhs_derived_into, rhs_into

    rng = np.random.default_rng(11)
    disc = dy.DEFAULT_DISC.to_array()
    out, out2 = np.empty(12), np.empty(12)
    for name in ("seed", "hummel2003"):
        coef = dy.LITERATURE[name].to_array()
        par = derive_parameters(coef, disc)
        for _ in range(300):
            s = np.concatenate([rng.normal(0, 3, 3), rng.normal(0, 10, 3),
                                rng.uniform(-1.3, 1.3, 3), rng.normal(0, 20, 3)])
            want = _rhs_textbook(s, coef, disc)
            rhs_into(s, coef, disc, out)
            rhs_derived_into(s, par, out2)
            np.testing.assert_allclose(out, want, rtol=1e-12, atol=1e-12 * np.abs(want).max())
            np.testing.assert_allclose(out2, out, rtol=1e-14, atol=1e-14 * np.abs(want).max())


def test_inlined_atan_is_within_one_ulp_of_libm():
    from dynamics.model import _atan

    x = np.concatenate([np.logspace(-300, 300, 4001), np.linspace(0.0, 5.0, 20001),
                        [0.66, np.nextafter(0.66, 1.0), 2.414213562373095, 1e308]])
    x = np.concatenate([x, -x])
    got = np.array([_atan(v) for v in x])
    want = np.arctan(x)
    assert np.all(np.abs(got - want) <= np.spacing(np.abs(want)))
    assert _atan(np.inf) == np.pi / 2 and _atan(-np.inf) == -np.pi / 2
    assert np.isnan(_atan(np.nan))
