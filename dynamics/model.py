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

# Fast-math flags of the right-hand side (see rhs_derived_into).
_FASTMATH = {"contract", "arcp", "nsz"}


# Cephes atan (S. Moshier, atan.c): range reduction to |x| <= 0.66, then a (4, 5) rational
# approximation in x^2; relative error <= ~2e-16 over the whole line (tested against libm).
_ATAN_P = (-8.750608600031904122785e-1, -1.615753718733365076637e1, -7.500855792314704667340e1,
           -1.228866684490136173410e2, -6.485021904942025371773e1)
_ATAN_Q = (2.485846490142306297962e1, 1.650270098316988542046e2, 4.328810604912902668951e2,
           4.853903996359136964868e2, 1.945506571482613964425e2)
_T3P8 = 2.41421356237309504880  # tan(3 pi / 8)
_MOREBITS = 6.123233995736765886130e-17  # pi/2 - double(pi/2)


@nb.njit(cache=True, fastmath=False, inline="always")
def _atan(x: float) -> float:
    """arctan(x), rad: inlinable replacement for libm's atan (a call costs ~12 ns).

    NaN gives NaN, +-inf gives +-pi/2.
    """
    ax = abs(x)
    if ax > _T3P8:
        y0, extra, r = 0.5 * math.pi, _MOREBITS, -1.0 / ax
    elif ax > 0.66:
        y0, extra, r = 0.25 * math.pi, 0.5 * _MOREBITS, (ax - 1.0) / (ax + 1.0)
    else:
        y0, extra, r = 0.0, 0.0, ax
    z = r * r
    num = (((_ATAN_P[0] * z + _ATAN_P[1]) * z + _ATAN_P[2]) * z + _ATAN_P[3]) * z + _ATAN_P[4]
    den = ((((z + _ATAN_Q[0]) * z + _ATAN_Q[1]) * z + _ATAN_Q[2]) * z + _ATAN_Q[3]) * z \
        + _ATAN_Q[4]
    y = y0 + ((r * (z * num / den) + r) + extra)
    return -y if x < 0.0 else y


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


# Derived parameters: everything in the right-hand side that depends only on the
# coefficients and the disc, computed once per flight by :func:`derive_parameters` (the
# integrator) or once per call (:func:`rhs_into`). Indices into that vector:
(_P_CL0, _P_CLA, _P_CD0, _P_CDA, _P_ALPHA0, _P_KF, _P_KM, _P_CRR, _P_CRP, _P_CM0, _P_CMA,
 _P_CMQ, _P_NR, _P_IZX, _P_G) = range(15)
N_DERIVED = 15


@nb.njit(cache=True, error_model="numpy", inline="always")
def derive_parameters_into(coef: np.ndarray, disc: np.ndarray, par: np.ndarray) -> None:
    """Fill ``par`` (length :data:`N_DERIVED`) with the flight's constant RHS factors.

    ``KF = rho A / (2 m)`` (so F/m = KF V^2 (...)), ``KM = rho A d / (2 Ixx)`` (so
    M/Ixx = KM V^2 (...)), ``CRR = sqrt(d/g) CRr``, ``NR = CNr / Izz``, ``IZX = Izz / Ixx``.
    """
    m, area, d = disc[_MASS], disc[_AREA], disc[_DIAM]
    Ixx, Izz, rho, g = disc[_IXX], disc[_IZZ], disc[_RHO], disc[_G]
    par[_P_CL0] = coef[_CL0]
    par[_P_CLA] = coef[_CLA]
    par[_P_CD0] = coef[_CD0]
    par[_P_CDA] = coef[_CDA]
    par[_P_ALPHA0] = coef[_ALPHA0]
    par[_P_KF] = 0.5 * rho * area / m
    par[_P_KM] = 0.5 * rho * area * d / Ixx
    par[_P_CRR] = math.sqrt(d / g) * coef[_CRR]
    par[_P_CRP] = coef[_CRP]
    par[_P_CM0] = coef[_CM0]
    par[_P_CMA] = coef[_CMA]
    par[_P_CMQ] = coef[_CMQ]
    par[_P_NR] = coef[_CNR] / Izz
    par[_P_IZX] = Izz / Ixx
    par[_P_G] = g


@nb.njit(cache=True)
def derive_parameters(coef: np.ndarray, disc: np.ndarray) -> np.ndarray:
    """The derived-parameter vector of :func:`derive_parameters_into` as a new array."""
    par = np.empty(N_DERIVED)
    derive_parameters_into(coef, disc, par)
    return par


# error_model="numpy": a zero division yields inf/nan (caught by the integrators' finiteness
# checks) instead of raising inside a compiled kernel. The fast-math subset _FASTMATH (FMA
# contraction, reciprocal division, no signed zeros; never 'nnan'/'ninf', so NaN/inf still
# propagate) changes results at the 1e-16 relative level and makes the kernel ~10% faster;
# it is shared by the compiled integrator (dynamics.integrator._FM) and the scipy reference.
# inline="always": inlined (Numba IR) into the integrator's step, so the hot loop carries no
# per-call reference counting of the array arguments.
@nb.njit(cache=True, error_model="numpy", fastmath=_FASTMATH,
         inline="always")
def rhs_derived_into(state: np.ndarray, par: np.ndarray, out: np.ndarray) -> None:
    """Write d(state)/dt into ``out`` given the derived parameters ``par`` (see rhs_into)."""
    vx, vy, vz = state[3], state[4], state[5]
    phi, theta = state[6], state[7]
    dphi, dtheta, dgamma = state[9], state[10], state[11]

    cp, sp = math.cos(phi), math.sin(phi)
    ct, st = math.cos(theta), math.sin(theta)
    # Rows of R = B(theta) C(phi); n = third row is the disc normal in lab coordinates.
    r00, r01, r02 = ct, sp * st, -st * cp
    r11, r12 = cp, sp  # r10 = 0
    r20, r21, r22 = st, -sp * ct, cp * ct

    # v' = R v
    vxp = r00 * vx + r01 * vy + r02 * vz
    vyp = r11 * vy + r12 * vz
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
    # alpha = atan2(-v'z, Vp), as atan(-v'z / Vp) for Vp > 0 (1/Vp is needed for xh anyway;
    # the inlined atan below is several times cheaper than a libm atan2 call, within ~1 ulp).
    if Vp > _VP_EPS:
        inv_vp = 1.0 / Vp
        alpha = _atan(-vzp * inv_vp)
    else:
        inv_vp = 0.0
        alpha = math.atan2(-vzp, Vp)
    hx, hy = vxp * inv_vp, vyp * inv_vp

    # Lift and drag in plane coordinates, divided by m: F'/m = Q/m (CL e_L - CD v'/V) with
    # Q/m = KF V^2, sin(alpha) = -v'z/V, cos(alpha) = Vp/V, e_L = sin(alpha) xh + cos(alpha) n:
    #   F'x/m = KF V (CL (-v'z) v'x / Vp - CD v'x),  F'y/m likewise with v'y,
    #   F'z/m = KF V (CL Vp - CD v'z)                 (V = 0 gives 0: v' = 0 there)
    CL = par[_P_CL0] + par[_P_CLA] * alpha
    da = alpha - par[_P_ALPHA0]
    CD = par[_P_CD0] + par[_P_CDA] * da * da
    qv = par[_P_KF] * V
    c_in = qv * (-CL * vzp * inv_vp - CD)  # common factor of v'x and v'y
    axp = c_in * vxp
    ayp = c_in * vyp
    azp = qv * (CL * Vp - CD * vzp)

    # Lab acceleration a = R^T F'/m - g z_hat
    out[0] = vx
    out[1] = vy
    out[2] = vz
    out[3] = r00 * axp + r20 * azp
    out[4] = r01 * axp + r11 * ayp + r21 * azp
    out[5] = r02 * axp + r12 * ayp + r22 * azp - par[_P_G]

    # Angular velocity in plane coordinates, w' = (dphi ct, dtheta, dphi st + dgamma)
    w1 = dphi * ct
    w2 = dtheta
    w3 = dphi * st + dgamma
    # Hummel body rates: x_h = (hx, hy, 0), y_h = x_h x n = (hy, -hx, 0), z_h = (0, 0, -1)
    p = w1 * hx + w2 * hy
    q = w1 * hy - w2 * hx
    r = -w3
    # Moments over Ixx: Q d / Ixx = KM V^2;  roll (sqrt(d/g) CRr r + CRp p) Q d,
    # pitch (CM0 + CMa alpha + CMq q) Q d, spin-down CNr r (over Izz: NR r).
    qd = par[_P_KM] * V2
    m_roll = (par[_P_CRR] * r + par[_P_CRP] * p) * qd
    m_pitch = (par[_P_CM0] + par[_P_CMA] * alpha + par[_P_CMQ] * q) * qd
    # M'/Ixx = m_roll x_h + m_pitch y_h (plane coordinates); Mz/Izz = -NR r
    mx = m_roll * hx + m_pitch * hy
    my = m_roll * hy - m_pitch * hx
    mz = -par[_P_NR] * r

    # Newton-Euler (seed eqs. 16-18, eq. 18 corrected), divided through by Ixx (= Iyy):
    #   phi''   = (Mx/Ixx - (Izz/Ixx) dtheta w3 + 2 dphi dtheta st) / ct
    #   theta'' =  My/Ixx + (Izz/Ixx) dphi ct w3 - dphi^2 st ct
    #   gamma'' =  Mz/Izz - phi'' st - dphi dtheta ct
    izx = par[_P_IZX]
    ddphi = (mx - izx * dtheta * w3 + 2.0 * dphi * dtheta * st) / ct
    ddtheta = my + izx * dphi * ct * w3 - dphi * dphi * st * ct
    ddgamma = mz - ddphi * st - dphi * dtheta * ct

    out[6] = dphi
    out[7] = dtheta
    out[8] = dgamma
    out[9] = ddphi
    out[10] = ddtheta
    out[11] = ddgamma


@nb.njit(cache=True, error_model="numpy", fastmath=_FASTMATH,
         inline="always")
def rhs_into(state: np.ndarray, coef: np.ndarray, disc: np.ndarray, out: np.ndarray) -> None:
    """Write d(state)/dt into ``out`` (length 12). Autonomous: no explicit time.

    ``coef`` in :data:`dynamics.coefficients.COEFFICIENT_NAMES` order, ``disc`` in
    :data:`dynamics.disc.DISC_FIELDS` order; the same equations as the compiled integrator
    (:func:`rhs_derived_into` with :func:`derive_parameters_into`).
    """
    par = np.empty(N_DERIVED)
    derive_parameters_into(coef, disc, par)
    rhs_derived_into(state, par, out)


def rhs(state: np.ndarray, coef: np.ndarray, disc: np.ndarray) -> np.ndarray:
    """d(state)/dt as a new array (Python convenience wrapper around :func:`rhs_into`)."""
    out = np.empty(12)
    rhs_into(np.ascontiguousarray(state, dtype=np.float64), coef, disc, out)
    return out
