"""Compiled adaptive integrator: Dormand-Prince 5(4) with dense output and a ground event.

The scheme (Dormand & Prince 1980; Hairer, Norsett & Wanner, *Solving ODEs I*, II.4-II.6):

* 7-stage explicit Runge-Kutta pair, 5th-order solution, embedded 4th-order error estimate,
  FSAL (the last stage of a step is the first of the next): 6 right-hand-side calls a step.
* Error control: ``err = sqrt(mean((e_i / (atol + rtol max(|y_i|, |y_new_i|)))^2))`` and the
  step is accepted when ``err <= 1``; ``h_new = h * clip(0.9 err^(-1/5), 0.2, 10)`` (no
  growth straight after a rejection). Same norm and controller as ``scipy`` ``RK45``.
* Dense output: the free 4th-order continuous extension (Shampine 1986, scipy's ``RK45.P``)
  ``y(t + s h) = y + h sum_k K_k (P_k . [s, s^2, s^3, s^4])`` gives the state at any
  requested time (camera timestamps) without shortening steps.
* Terminal ground event: the first step whose end has ``z <= ground`` (having started at
  ``z >= ground``) is root-found on the dense output's ``z`` polynomial (safeguarded Newton
  on ``[t, t + h]``, to ~1e-13 s); the landing time and state are reported and no sample
  after landing is written.
* Failures return a status code (never raise inside numba): theta reaching
  :data:`dynamics.state.THETA_LIMIT` (the Euler-angle singularity; located on the dense
  output like the ground, samples stop before it), a non-finite state, the step-count cap,
  a step size underflow, or an initial state that is non-finite, under the ground or at the
  singularity.

The right-hand side is :func:`dynamics.model.rhs_derived_into` (with the coefficient/disc
factors derived once per flight), the kernel :func:`dynamics.model.rhs_into` wraps for the
scipy reference path: one definition, inlined into the step here.

Choice of Dormand-Prince 5(4) over DOP853, by ``benchmarks/bench_dynamics.py``:
to reach <= 1e-6 m over the 3 s reference flight scipy's RK45 (the same DP5 pair) needs 884
right-hand-side calls and DOP853 1013 (its dense output costs 3 more calls a step), so the
lower-order pair is the faster one at this accuracy.

Default tolerances (rtol 1e-6, atol 1e-7): <= 1.4e-7 m from the reference over a spread of
plausible throws (|dgamma| >= 30 rad/s, tested); a violent low-spin tumble (17 rad/s at
24 m/s, dphi reaching 55 rad/s) drifts 3e-6 m, for which rtol = 1e-7 gives 3e-7 m.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from .model import N_DERIVED, derive_parameters_into, rhs_derived_into
from .state import THETA_LIMIT

# Status codes returned by the kernels (BatchResult.ok is status in (OK, LANDED)).
STATUS_OK = 0  #: reached the last requested time in the air
STATUS_LANDED = 1  #: stopped at ground contact
STATUS_THETA = 2  #: |theta| reached THETA_LIMIT (Euler-angle singularity)
STATUS_NONFINITE = 3  #: the state became NaN or infinite
STATUS_MAX_STEPS = 4  #: step-count cap reached
STATUS_STEP_SIZE = 5  #: step size underflow (h below 10 ulp of t)
STATUS_UNDER_GROUND = 6  #: the initial state is under the ground
STATUS_NAMES = {
    STATUS_OK: "ok",
    STATUS_LANDED: "landed",
    STATUS_THETA: "theta reached the Euler-angle singularity",
    STATUS_NONFINITE: "state became non-finite",
    STATUS_MAX_STEPS: "step-count cap reached",
    STATUS_STEP_SIZE: "step size underflow",
    STATUS_UNDER_GROUND: "initial state under the ground",
}

#: Default tolerances (chosen so compiled vs reference agree <= 1e-6 m over 3 s; see tests).
DEFAULT_RTOL = 1e-6
DEFAULT_ATOL = 1e-7
DEFAULT_MAX_STEPS = 200_000

_THETA_LIMIT = THETA_LIMIT
_N = 12
_Z = 2
_TH = 7

# Dormand-Prince 5(4) tableau.
C2, C3, C4, C5 = 1.0 / 5.0, 3.0 / 10.0, 4.0 / 5.0, 8.0 / 9.0
A21 = 1.0 / 5.0
A31, A32 = 3.0 / 40.0, 9.0 / 40.0
A41, A42, A43 = 44.0 / 45.0, -56.0 / 15.0, 32.0 / 9.0
A51, A52, A53, A54 = 19372.0 / 6561.0, -25360.0 / 2187.0, 64448.0 / 6561.0, -212.0 / 729.0
A61, A62, A63, A64, A65 = (9017.0 / 3168.0, -355.0 / 33.0, 46732.0 / 5247.0, 49.0 / 176.0,
                           -5103.0 / 18656.0)
# 5th-order weights (= row 7 of A, FSAL); b2 = b7 = 0.
B1, B3, B4, B5, B6 = 35.0 / 384.0, 500.0 / 1113.0, 125.0 / 192.0, -2187.0 / 6784.0, 11.0 / 84.0
# Error weights E = b5 - b4 (e2 = 0).
E1, E3, E4, E5, E6, E7 = (-71.0 / 57600.0, 71.0 / 16695.0, -71.0 / 1920.0, 17253.0 / 339200.0,
                          -22.0 / 525.0, 1.0 / 40.0)
# Dense output: P[k] (rows for stages 1, 3..7; stage 2 row is zero), columns s, s^2, s^3, s^4.
P = np.array([
    [1.0, -8048581381.0 / 2820520608.0, 8663915743.0 / 2820520608.0,
     -12715105075.0 / 11282082432.0],
    [0.0, 0.0, 0.0, 0.0],
    [0.0, 131558114200.0 / 32700410799.0, -68118460800.0 / 10900136933.0,
     87487479700.0 / 32700410799.0],
    [0.0, -1754552775.0 / 470086768.0, 14199869525.0 / 1410260304.0,
     -10690763975.0 / 1880347072.0],
    [0.0, 127303824393.0 / 49829197408.0, -318862633887.0 / 49829197408.0,
     701980252875.0 / 199316789632.0],
    [0.0, -282668133.0 / 205662961.0, 2019193451.0 / 616988883.0,
     -1453857185.0 / 822651844.0],
    [0.0, 40617522.0 / 29380423.0, -110615467.0 / 29380423.0, 69997945.0 / 29380423.0],
])
# Hairer's dense-output weights d_k (= P[:, 3]) for stages 1, 3..7.
D1, D3, D4, D5, D6, D7 = (P[0, 3], P[2, 3], P[3, 3], P[4, 3], P[5, 3], P[6, 3])

# Fast-math flags that cannot create or hide NaN/inf (no 'nnan'/'ninf'): FMA contraction,
# reciprocal division, no signed zeros (changes results at ~1e-16 relative). The same set as
# dynamics.model's right-hand side, which is inlined into these kernels. Not 'reassoc': it
# lets the optimiser reorder sums differently in different calling contexts.
_FM = {"contract", "arcp", "nsz"}

_SAFETY, _MIN_FACTOR, _MAX_FACTOR = 0.9, 0.2, 10.0
_ERR_EXP = -1.0 / 5.0  # error estimate is O(h^5)


@nb.njit(cache=True, error_model="numpy")
def _initial_step(y, f0, par, rtol, atol, span, work, f1):
    """Hairer's starting step (Solving ODEs I, II.4; as scipy's select_initial_step)."""
    d0 = 0.0
    d1 = 0.0
    for i in range(_N):
        sc = atol + abs(y[i]) * rtol
        d0 += (y[i] / sc) ** 2
        d1 += (f0[i] / sc) ** 2
    d0 = math.sqrt(d0 / _N)
    d1 = math.sqrt(d1 / _N)
    h0 = 1e-6 if (d0 < 1e-5 or d1 < 1e-5) else 0.01 * d0 / d1
    h0 = min(h0, span)
    for i in range(_N):
        work[i] = y[i] + h0 * f0[i]
    rhs_derived_into(work, par, f1)
    d2 = 0.0
    for i in range(_N):
        sc = atol + abs(y[i]) * rtol
        d2 += ((f1[i] - f0[i]) / sc) ** 2
    d2 = math.sqrt(d2 / _N) / h0
    if d1 <= 1e-15 and d2 <= 1e-15:
        h1 = max(1e-6, h0 * 1e-3)
    else:
        h1 = (0.01 / max(d1, d2)) ** (1.0 / 5.0)
    return min(100.0 * h0, h1, span)


@nb.njit(cache=True, fastmath=_FM, error_model="numpy", inline="always")
def _dense_coefficients(y, yn, h, k1, k3, k4, k5, k6, k7, q):
    """Monomial coefficients of the dense output: y(t + s h) = y + sum_j q[j] s^(j+1).

    Hairer's form of the same quartic (dopri5 ``contd5``): with r2 = yn - y,
    r3 = h k1 - r2, r4 = r2 - h k7 - r3, r5 = h sum_k d_k k_k (d = last column of P),
    y(s) = y + s (r2 + (1-s) (r3 + s (r4 + (1-s) r5))); expanded in powers of s here.
    Identical to ``y + h sum_k k_k (P_k . [s, s^2, s^3, s^4])`` up to rounding.
    """
    for i in range(_N):
        r2 = yn[i] - y[i]
        r3 = h * k1[i] - r2
        r4 = r2 - h * k7[i] - r3
        r5 = h * (D1 * k1[i] + D3 * k3[i] + D4 * k4[i] + D5 * k5[i] + D6 * k6[i] + D7 * k7[i])
        q[0, i] = r2 + r3
        q[1, i] = r4 + r5 - r3
        q[2, i] = -r4 - 2.0 * r5
        q[3, i] = r5


@nb.njit(cache=True, fastmath=_FM, error_model="numpy", inline="always")
def _dense_eval1(y, q, s, out):
    """out = state at fraction s in [0, 1] of the step (dense-output polynomial)."""
    for i in range(_N):
        out[i] = y[i] + s * (q[0, i] + s * (q[1, i] + s * (q[2, i] + s * q[3, i])))


@nb.njit(cache=True, error_model="numpy", inline="always")
def _crossing_fraction(y, q, h, comp, target, sign):
    """Fraction s in [0, 1] of the step where ``g(s) = sign (y_comp(s) - target)`` first hits 0.

    ``g`` is the dense-output quartic of one component, with g(0) >= 0 >= g(1). Bracketed
    Newton, falling back to bisection whenever a Newton step leaves the bracket; stops when
    the bracket or the Newton update is below 1e-14 s. Used for the ground event (z) and for
    the Euler-angle singularity (|theta| = THETA_LIMIT).
    """
    g0 = sign * (y[comp] - target)
    a0 = sign * q[0, comp]
    a1 = sign * q[1, comp]
    a2 = sign * q[2, comp]
    a3 = sign * q[3, comp]
    if g0 <= 0.0:
        return 0.0
    lo, hi = 0.0, 1.0
    # Start from the secant estimate between the two ends.
    g1 = g0 + a0 + a1 + a2 + a3
    s = g0 / (g0 - g1) if g0 != g1 else 1.0
    for _ in range(200):
        g = g0 + s * (a0 + s * (a1 + s * (a2 + s * a3)))
        if g == 0.0:
            return s
        if g > 0.0:
            lo = s
        else:
            hi = s
        dg = a0 + s * (2.0 * a1 + s * (3.0 * a2 + s * 4.0 * a3))
        s_new = s - g / dg if dg != 0.0 else -1.0
        if not (lo < s_new < hi):
            s_new = 0.5 * (lo + hi)
        if abs(s_new - s) * h < 1e-14 or (hi - lo) * h < 1e-14:
            return s_new
        s = s_new
    return s


@nb.njit(cache=True, fastmath=_FM, error_model="numpy", inline="always")
def _dp5_step(y, h, par, k1, k2, k3, k4, k5, k6, k7, w, yn):
    """One Dormand-Prince step of size h from y (k1 = f(y) given): yn and stages k2..k7.

    k7 = f(yn) is the next step's k1 (FSAL).
    """
    for i in range(_N):
        w[i] = y[i] + h * A21 * k1[i]
    rhs_derived_into(w, par, k2)
    for i in range(_N):
        w[i] = y[i] + h * (A31 * k1[i] + A32 * k2[i])
    rhs_derived_into(w, par, k3)
    for i in range(_N):
        w[i] = y[i] + h * (A41 * k1[i] + A42 * k2[i] + A43 * k3[i])
    rhs_derived_into(w, par, k4)
    for i in range(_N):
        w[i] = y[i] + h * (A51 * k1[i] + A52 * k2[i] + A53 * k3[i] + A54 * k4[i])
    rhs_derived_into(w, par, k5)
    for i in range(_N):
        w[i] = y[i] + h * (A61 * k1[i] + A62 * k2[i] + A63 * k3[i] + A64 * k4[i]
                           + A65 * k5[i])
    rhs_derived_into(w, par, k6)
    for i in range(_N):
        yn[i] = y[i] + h * (B1 * k1[i] + B3 * k3[i] + B4 * k4[i] + B5 * k5[i]
                            + B6 * k6[i])
    rhs_derived_into(yn, par, k7)


@nb.njit(cache=True, fastmath=_FM, error_model="numpy")
def integrate_into(state0, times, coef, disc, ground, rtol, atol, max_steps,
                   out, land_state):
    """Integrate one flight, writing the state at each requested time into ``out``.

    Parameters
    ----------
    state0 : float64[12]
        State at ``times[0]`` (lab frame, SI; :data:`dynamics.state.STATE_NAMES` order).
    times : float64[T]
        Strictly increasing sample times, s.
    coef : float64[11]
        Coefficients in :data:`dynamics.coefficients.COEFFICIENT_NAMES` order.
    disc : float64[7]
        Disc vector in :data:`dynamics.disc.DISC_FIELDS` order.
    ground : float
        Ground height, m (terminal event on a downward crossing of z = ground).
    rtol, atol : float
        Relative and absolute tolerances of the local error control.
    max_steps : int
        Cap on attempted steps.
    out : float64[T, 12]
        Filled for rows ``[0, n_valid)``; other rows are left untouched.
    land_state : float64[12]
        The state at ground contact when landed (untouched otherwise).

    Returns
    -------
    (status, n_valid, landing_time) : (int, int, float)
        ``landing_time`` is ``nan`` unless ``status == STATUS_LANDED``.
    """
    T = times.shape[0]
    # All work vectors are rows of one buffer, made once per flight: the compiler then sees
    # fixed offsets into one allocation (provably disjoint rows), so it can vectorise the
    # stage combinations across the 12 components.
    buf = np.empty((14, _N))
    y = buf[0]
    k1 = buf[1]
    k2 = buf[2]
    k3 = buf[3]
    k4 = buf[4]
    k5 = buf[5]
    k6 = buf[6]
    k7 = buf[7]
    w = buf[8]
    yn = buf[9]
    q = buf[10:14]
    # Coefficient/disc factors of the right-hand side, once per flight.
    par = np.empty(N_DERIVED)
    derive_parameters_into(coef, disc, par)
    for i in range(_N):
        y[i] = state0[i]
        out[0, i] = state0[i]
        if not math.isfinite(state0[i]):
            return STATUS_NONFINITE, 0, math.nan
    if y[_Z] < ground:
        return STATUS_UNDER_GROUND, 0, math.nan
    if abs(y[_TH]) >= _THETA_LIMIT:
        return STATUS_THETA, 0, math.nan
    if T == 1:
        return STATUS_OK, 1, math.nan
    t = times[0]
    t_end = times[T - 1]
    idx = 1
    rhs_derived_into(y, par, k1)
    for i in range(_N):
        if not math.isfinite(k1[i]):
            return STATUS_NONFINITE, 1, math.nan
    h = _initial_step(y, k1, par, rtol, atol, t_end - t, w, k2)
    rejected = False
    steps = 0
    while True:
        steps += 1
        if steps > max_steps:
            return STATUS_MAX_STEPS, idx, math.nan
        if h < 10.0 * np.spacing(abs(t)) or h < 1e-300:
            return STATUS_STEP_SIZE, idx, math.nan
        last = t + h >= t_end
        if last:
            h = t_end - t
        _dp5_step(y, h, par, k1, k2, k3, k4, k5, k6, k7, w, yn)
        # Scaled RMS error norm of the embedded 4th-order estimate.
        acc = 0.0
        for i in range(_N):
            e = h * (E1 * k1[i] + E3 * k3[i] + E4 * k4[i] + E5 * k5[i] + E6 * k6[i]
                     + E7 * k7[i])
            sc = atol + rtol * max(abs(y[i]), abs(yn[i]))
            acc += (e / sc) * (e / sc)
        err = math.sqrt(acc / _N)
        if not (err <= 1.0):
            if not math.isfinite(err):
                # A non-finite trial: shrink hard; a genuinely non-finite flight ends at the
                # step-size underflow or below, when a finite accepted state turns non-finite.
                h *= _MIN_FACTOR
            else:
                h *= max(_MIN_FACTOR, _SAFETY * math.exp(_ERR_EXP * math.log(err)))
            rejected = True
            continue
        # Accepted step [t, t + h].
        t_new = t_end if last else t + h
        for i in range(_N):
            if not math.isfinite(yn[i]):
                return STATUS_NONFINITE, idx, math.nan
        _dense_coefficients(y, yn, h, k1, k3, k4, k5, k6, k7, q)
        landed = y[_Z] >= ground and yn[_Z] <= ground
        singular = abs(yn[_TH]) >= _THETA_LIMIT
        s_land = 2.0
        s_sing = 2.0
        if landed:
            s_land = _crossing_fraction(y, q, h, _Z, ground, 1.0)
        if singular:
            if yn[_TH] > 0.0:
                s_sing = _crossing_fraction(y, q, h, _TH, _THETA_LIMIT, -1.0)
            else:
                s_sing = _crossing_fraction(y, q, h, _TH, -_THETA_LIMIT, 1.0)
        stop_singular = singular and s_sing < s_land
        if stop_singular:
            # Samples strictly before theta reaches the limit, then stop.
            t_stop = t + s_sing * h
        else:
            # Samples in (t, t_stop].
            t_stop = t + s_land * h if landed else t_new
        # Dense output y(t + s h) at the samples in this step, written out here rather than in
        # a helper so the hot loop passes no arrays to a callee (no reference counting).
        inv_h = 1.0 / h
        while idx < T:
            tj = times[idx]
            if tj > t_stop or (stop_singular and tj == t_stop):
                break
            s = (tj - t) * inv_h
            for i in range(_N):
                out[idx, i] = y[i] + s * (q[0, i] + s * (q[1, i] + s * (q[2, i] + s * q[3, i])))
            idx += 1
        if stop_singular:
            return STATUS_THETA, idx, math.nan
        if landed:
            _dense_eval1(y, q, s_land, land_state)
            return STATUS_LANDED, idx, t_stop
        if last:
            return STATUS_OK, idx, math.nan
        # Advance (FSAL) and choose the next step.
        t = t_new
        for i in range(_N):
            y[i] = yn[i]
            k1[i] = k7[i]
        # err^(-1/5) as exp(log(err) / -5): two cheap libm calls instead of pow.
        if err == 0.0:
            factor = _MAX_FACTOR
        else:
            factor = min(_MAX_FACTOR, _SAFETY * math.exp(_ERR_EXP * math.log(err)))
        if rejected:
            factor = min(1.0, factor)
        h *= factor
        rejected = False


def integrate_one(state0, times, coef, disc, ground, rtol, atol, max_steps):
    """One flight; returns ``(status, states[:n_valid], landing_time, landing_state)``.

    See :func:`integrate_into` for the arguments (units: SI, lab frame).

    A Python wrapper (not compiled) on purpose: the flight then runs the one compiled
    :func:`integrate_into`, the same machine code :func:`integrate_batch` calls per flight.
    A compiled caller could have the optimiser inline and re-vectorise it in its own context,
    which with FMA contraction changes results in the last bits, so that a single flight and
    the same flight in a batch would no longer agree exactly.
    """
    out = np.empty((times.shape[0], _N))
    land = np.full(_N, np.nan)
    status, n, t_land = integrate_into(state0, times, coef, disc, ground, rtol, atol,
                                       max_steps, out, land)
    # A flight that used every sample returns its buffer as is (no copy).
    return status, (out if n == out.shape[0] else out[:n].copy()), t_land, land


@nb.njit(cache=True, parallel=True, error_model="numpy")
def _integrate_batch_into(states0, times, coefs, disc, ground, rtol, atol, max_steps,
                          states, status, n_valid, t_land, s_land):
    """Kernel of :func:`integrate_batch`: fills the preallocated outputs, one flight each.

    Each flight writes only its own rows (no shared writes between threads).
    """
    n = states0.shape[0]
    T = times.shape[0]
    for k in nb.prange(n):
        st, nv, tl = integrate_into(states0[k], times, coefs[k], disc, ground, rtol, atol,
                                    max_steps, states[k], s_land[k])
        status[k] = st
        n_valid[k] = nv
        t_land[k] = tl
        # Rows after the last valid sample are nan (filled here, in parallel, not up front).
        for j in range(nv, T):
            for i in range(_N):
                states[k, j, i] = np.nan


def integrate_batch(states0, times, coefs, disc, ground, rtol, atol, max_steps):
    """Many flights in parallel (``prange`` over flights), each with its own state and coefficients.

    Parameters
    ----------
    states0 : float64[n, 12]
    times : float64[T], shared by all flights
    coefs : float64[n, 11]
    disc, ground, rtol, atol, max_steps : as :func:`integrate_into`

    Returns
    -------
    (states, status, n_valid, landing_time, landing_state)
        ``states`` float64[n, T, 12] with ``nan`` after each flight's last valid sample.

    Notes
    -----
    The outputs are allocated here by numpy, not inside the compiled kernel: numpy advises
    the kernel to back large arrays with transparent huge pages, which makes first-touching
    the ``n * T * 12`` output (86 MB for 1000 flights x 901 samples) about twice as cheap as
    numba's allocator (4 KiB page faults).
    """
    n = states0.shape[0]
    T = times.shape[0]
    states = np.empty((n, T, _N))
    status = np.zeros(n, dtype=np.int64)
    n_valid = np.zeros(n, dtype=np.int64)
    t_land = np.full(n, np.nan)
    s_land = np.full((n, _N), np.nan)
    _integrate_batch_into(states0, times, coefs, disc, ground, rtol, atol, max_steps,
                          states, status, n_valid, t_land, s_land)
    return states, status, n_valid, t_land, s_land


@nb.njit(cache=True, error_model="numpy")
def integrate_fixed(state0, t_end, n_steps, coef, disc):
    """Fixed-step Dormand-Prince 5th-order solution at ``t_end`` (no error control, no events).

    For convergence-order tests and diagnostics: the same step as the adaptive integrator.
    Returns ``(y_end, err_estimate_max)`` where the second is the largest embedded
    (5th minus 4th order) local error estimate, component-wise max-norm.
    """
    k1 = np.empty(_N)
    k2 = np.empty(_N)
    k3 = np.empty(_N)
    k4 = np.empty(_N)
    k5 = np.empty(_N)
    k6 = np.empty(_N)
    k7 = np.empty(_N)
    w = np.empty(_N)
    y = state0.copy()
    yn = np.empty(_N)
    h = t_end / n_steps
    par = np.empty(N_DERIVED)
    derive_parameters_into(coef, disc, par)
    rhs_derived_into(y, par, k1)
    emax = 0.0
    for _ in range(n_steps):
        _dp5_step(y, h, par, k1, k2, k3, k4, k5, k6, k7, w, yn)
        for i in range(_N):
            e = abs(h * (E1 * k1[i] + E3 * k3[i] + E4 * k4[i] + E5 * k5[i] + E6 * k6[i]
                         + E7 * k7[i]))
            emax = max(emax, e)
            y[i] = yn[i]
            k1[i] = k7[i]
    return y, emax


#: The compiled kernel behind :func:`integrate_batch` (what a fit runs; :mod:`dynamics.jitcache`
#: asks whether it is cached yet).
BATCH_KERNELS = (_integrate_batch_into,)
