"""Right-hand side of the Hummel (2003) 6-DOF flying-disc model, z-up lab frame.

Frames
------
Lab: z up, y left, x downrange. Disc-plane frame (non-spinning, x' y' in the disc plane,
z' along the disc normal n): coordinates map as ``v' = R v`` with ::

    R = B(theta) C(phi) = [[ cos th,  sin ph sin th, -sin th cos ph],
                           [      0,         cos ph,         sin ph],
                           [ sin th, -sin ph cos th,  cos ph cos th]]

so ``n = R[2]`` in lab coordinates; phi > 0 lowers the right (-y) side, theta > 0 lowers the
front (+x) edge. Angular velocity in the plane frame ::

    w' = (dphi cos th, dtheta, dphi sin th + dgamma)           (seed 2.5)

Aerodynamics
------------
With v' = R v, speed V = |v|, in-plane speed Vp = |(v'x, v'y)| and Q = 1/2 rho A V^2::

    alpha = atan2(-v'z, Vp)                                     angle of attack
    xh    = (v'x, v'y, 0) / Vp   (0 when Vp == 0, see rhs_into) in-plane "forward"
    e_L   = sin(alpha) xh + cos(alpha) n                        lift direction, e_L . v = 0
    F     = Q (CL e_L - CD v/V) - m g z_hat                     lab frame: dv/dt = F/m

Moments use Hummel's body axes x_h = xh, y_h = xh x n (right), z_h = -n (down), with body
rates p = w'.x_h, q = w'.y_h, r = w'.z_h::

    M = [(sqrt(d/g) CRr r + CRp p) Q d] x_h + [(CM0 + CMa alpha + CMq q) Q d] y_h + [CNr r] z_h

Newton-Euler in the plane frame (seed eqs. 16-18, with eq. 18 corrected)::

    phi''   = (Mx - Izz dtheta w3 + 2 Ixx dphi dtheta sin th) / (Ixx cos th)
    theta'' = (My + Izz dphi cos th w3 - Ixx dphi^2 sin th cos th) / Ixx
    gamma'' = Mz / Izz - phi'' sin th - dphi dtheta cos th,      w3 = dphi sin th + dgamma

All functions here are numba ``njit`` kernels shared by the compiled integrator and the scipy
reference path (one right-hand-side definition).
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

# Indices into the coefficient vector (dynamics.coefficients.COEFFICIENT_NAMES order).
_CL0, _CLA, _CD0, _CDA, _CM0, _CMA, _CMQ, _CRR, _CRP, _CNR, _ALPHA0 = range(11)
# Indices into the disc vector (dynamics.disc.DISC_FIELDS order).
_MASS, _AREA, _DIAM, _IXX, _IZZ, _RHO, _G = range(7)

# Below this in-plane speed (m/s) the in-plane axis falls back to the plane frame's x'.
_VP_EPS = 1e-9


@nb.njit(cache=True, fastmath=False, inline="always")
def rotation_matrix(phi: float, theta: float) -> np.ndarray:
    """R = B(theta) C(phi): lab coordinates -> disc-plane coordinates (3x3)."""
    cp, sp = math.cos(phi), math.sin(phi)
    ct, st = math.cos(theta), math.sin(theta)
    out = np.empty((3, 3))
    out[0, 0] = ct
    out[0, 1] = sp * st
    out[0, 2] = -st * cp
    out[1, 0] = 0.0
    out[1, 1] = cp
    out[1, 2] = sp
    out[2, 0] = st
    out[2, 1] = -sp * ct
    out[2, 2] = cp * ct
    return out


@nb.njit(cache=True)
def angle_of_attack(state: np.ndarray) -> float:
    """Angle of attack alpha (rad) between the lab velocity and the disc plane."""
    R = rotation_matrix(state[6], state[7])
    vxp = R[0, 0] * state[3] + R[0, 1] * state[4] + R[0, 2] * state[5]
    vyp = R[1, 0] * state[3] + R[1, 1] * state[4] + R[1, 2] * state[5]
    vzp = R[2, 0] * state[3] + R[2, 1] * state[4] + R[2, 2] * state[5]
    return math.atan2(-vzp, math.sqrt(vxp * vxp + vyp * vyp))


# error_model="numpy": a zero division yields inf/nan (caught by the integrators' finiteness
# checks) instead of raising inside a compiled kernel. The fast-math subset below (FMA
# contraction, reciprocal division, reassociation, no signed zeros; never 'nnan'/'ninf', so
# NaN/inf still propagate) changes results at the 1e-16 relative level and makes the kernel
# ~10% faster; it is shared by the compiled integrator and the scipy reference.
@nb.njit(cache=True, error_model="numpy", fastmath={"contract", "arcp", "reassoc", "nsz"})
def rhs_into(state: np.ndarray, coef: np.ndarray, disc: np.ndarray, out: np.ndarray) -> None:
    """Write d(state)/dt into ``out`` (length 12). Autonomous: no explicit time."""
    vx, vy, vz = state[3], state[4], state[5]
    phi, theta = state[6], state[7]
    dphi, dtheta, dgamma = state[9], state[10], state[11]

    m, area, d = disc[_MASS], disc[_AREA], disc[_DIAM]
    Ixx, Izz, rho, g = disc[_IXX], disc[_IZZ], disc[_RHO], disc[_G]

    cp, sp = math.cos(phi), math.sin(phi)
    ct, st = math.cos(theta), math.sin(theta)
    # Rows of R = B(theta) C(phi); n = third row is the disc normal in lab coordinates.
    r00, r01, r02 = ct, sp * st, -st * cp
    r10, r11, r12 = 0.0, cp, sp
    r20, r21, r22 = st, -sp * ct, cp * ct

    # v' = R v
    vxp = r00 * vx + r01 * vy + r02 * vz
    vyp = r10 * vx + r11 * vy + r12 * vz
    vzp = r20 * vx + r21 * vy + r22 * vz
    V2 = vx * vx + vy * vy + vz * vz
    V = math.sqrt(V2)
    Vp = math.sqrt(vxp * vxp + vyp * vyp)

    # In-plane forward axis xh (plane coordinates). When v is along n (alpha = +-90 deg) the
    # axis is undefined. Fix (integrator owner, issue 2): the original fallback xh = x' put the
    # whole lift Q CL(90 deg) (~ 3 Q for the seed set) sideways along an arbitrary axis, so a
    # flat disc falling straight down drifted along +x. Use the symmetric limit instead (the
    # average of xh over all in-plane directions, 0): no in-plane lift and no roll/pitch
    # moment there; drag, gravity and spin-down are unaffected. Only Vp <= 1e-9 m/s changes.
    if Vp > _VP_EPS:
        hx, hy = vxp / Vp, vyp / Vp
    else:
        hx, hy = 0.0, 0.0
    alpha = math.atan2(-vzp, Vp)
    Q = 0.5 * rho * area * V2

    # Lift and drag in plane coordinates: F' = Q (CL e_L - CD v'/V)
    CL = coef[_CL0] + coef[_CLA] * alpha
    da = alpha - coef[_ALPHA0]
    CD = coef[_CD0] + coef[_CDA] * da * da
    if V > 0.0:
        sa, ca = -vzp / V, Vp / V
        fxp = Q * (CL * sa * hx - CD * vxp / V)
        fyp = Q * (CL * sa * hy - CD * vyp / V)
        fzp = Q * (CL * ca - CD * vzp / V)
    else:
        fxp = fyp = fzp = 0.0

    # Lab acceleration a = R^T F' / m - g z_hat
    out[0] = vx
    out[1] = vy
    out[2] = vz
    out[3] = (r00 * fxp + r10 * fyp + r20 * fzp) / m
    out[4] = (r01 * fxp + r11 * fyp + r21 * fzp) / m
    out[5] = (r02 * fxp + r12 * fyp + r22 * fzp) / m - g

    # Angular velocity in plane coordinates, w' = (dphi ct, dtheta, dphi st + dgamma)
    w1 = dphi * ct
    w2 = dtheta
    w3 = dphi * st + dgamma
    # Hummel body rates: x_h = (hx, hy, 0), y_h = x_h x n = (hy, -hx, 0), z_h = (0, 0, -1)
    p = w1 * hx + w2 * hy
    q = w1 * hy - w2 * hx
    r = -w3
    Qd = Q * d
    m_roll = (math.sqrt(d / g) * coef[_CRR] * r + coef[_CRP] * p) * Qd
    m_pitch = (coef[_CM0] + coef[_CMA] * alpha + coef[_CMQ] * q) * Qd
    m_spin = coef[_CNR] * r
    # M' = m_roll x_h + m_pitch y_h + m_spin z_h  (plane coordinates)
    Mx = m_roll * hx + m_pitch * hy
    My = m_roll * hy - m_pitch * hx
    Mz = -m_spin

    # Newton-Euler (seed eqs. 16-18, eq. 18 corrected); Iyy = Ixx for a disc.
    ddphi = (Mx - Izz * dtheta * w3 + 2.0 * Ixx * dphi * dtheta * st) / (Ixx * ct)
    ddtheta = (My + Izz * dphi * ct * w3 - Ixx * dphi * dphi * st * ct) / Ixx
    ddgamma = Mz / Izz - ddphi * st - dphi * dtheta * ct

    out[6] = dphi
    out[7] = dtheta
    out[8] = dgamma
    out[9] = ddphi
    out[10] = ddtheta
    out[11] = ddgamma


def rhs(state: np.ndarray, coef: np.ndarray, disc: np.ndarray) -> np.ndarray:
    """d(state)/dt as a new array (Python convenience wrapper around :func:`rhs_into`)."""
    out = np.empty(12)
    rhs_into(np.ascontiguousarray(state, dtype=np.float64), coef, disc, out)
    return out
