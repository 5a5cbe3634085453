"""Compiled (numba) forward pass of :class:`tracking.smoother.TrackSmoother` (noise estimation and
the pass that feeds the RTS smoother).

The same filter as :meth:`TrackSmoother.run` (the readable numpy reference through
:meth:`Camera.project`; ``tests/test_tracking_compiled.py``
compares the two to 1e-9 on real clips), step for step, written as scalar loops without
allocations per step:

* predict ``x = F x``, ``P = F P F^T + Q`` (constant acceleration + Gauss-Markov errors);
* unscented transform of the position marginal (filterpy's ``MerweScaledSigmaPoints`` weights
  and layout: ``x``, ``x + L_j``, ``x - L_j`` with ``L = sqrt(n + lambda) chol(P33)``) through
  the camera projection, statistical linearisation ``A = (Cpz^T P33^-1)`` and the innovation
  covariance ``S = H P H^T - A P33 A^T + Szz + R``;
* the chi-square gate (all cameras of a time, then each alone; ``S`` widened by a floor) and the
  track end after
  ``END_AFTER`` fully rejected times;
* the innovation log-likelihood ``-1/2 (y^T S^-1 y + log det S + m log 2 pi)``, with ``S^-1`` and
  ``log det S`` from the Cholesky factor of ``S`` (the pass returns ``-inf`` if ``S`` is not
  positive definite; the reference, if ``det S <= 0``).

The projection is :func:`cv2.projectPoints`' pinhole with ``k1 k2 p1 p2 k3`` distortion written
out in closed form (``x' = x/z``, ``r^2 = x'^2 + y'^2``, ``x'' = x' (1 + k1 r^2 + k2 r^4 + k3 r^6)
+ 2 p1 x'y' + p2 (r^2 + 2x'^2)``, ``u = fx x'' + cx``; likewise ``v``), with the rotation matrix
that OpenCV rebuilds from the camera's Rodrigues vector (and, like OpenCV, without the skew
``K[0, 1]``); a test checks it against :meth:`Camera.project`.
"""

from __future__ import annotations

import math

import cv2
import numba as nb
import numpy as np

from .camera import Camera


def camera_arrays(cameras: list[Camera]) -> dict[str, np.ndarray]:
    """Per-camera parameters as stacked arrays: R (as OpenCV uses it), t, fx fy cx cy, dist, centre."""
    R = np.array([cv2.Rodrigues(c.rvec)[0] for c in cameras], dtype=np.float64)
    t = np.array([c.t for c in cameras], dtype=np.float64)
    intr = np.array([[c.K[0, 0], c.K[1, 1], c.K[0, 2], c.K[1, 2]] for c in cameras], dtype=np.float64)
    dist = np.array([c.dist for c in cameras], dtype=np.float64)
    # _major_direction uses the camera's own R and centre -R^T t
    Rown = np.array([c.R for c in cameras], dtype=np.float64)
    centre = np.array([c.center for c in cameras], dtype=np.float64)
    return {"R": R, "t": t, "intr": intr, "dist": dist, "Rown": Rown, "centre": centre}


@nb.njit(cache=True, error_model="numpy")
def _pixel(c, x, y, z, intr, dist):
    """Distorted pixel (u, v) of camera-frame point (x, y, z) of camera c; nan behind it."""
    if z <= 0.0:
        return np.nan, np.nan
    iz = 1.0 / z
    xp, yp = x * iz, y * iz
    r2 = xp * xp + yp * yp
    k1, k2, p1, p2, k3 = dist[c, 0], dist[c, 1], dist[c, 2], dist[c, 3], dist[c, 4]
    radial = 1.0 + ((k3 * r2 + k2) * r2 + k1) * r2
    a1 = 2.0 * xp * yp
    xd = xp * radial + p1 * a1 + p2 * (r2 + 2.0 * xp * xp)
    yd = yp * radial + p1 * (r2 + 2.0 * yp * yp) + p2 * a1
    return xd * intr[c, 0] + intr[c, 2], yd * intr[c, 1] + intr[c, 3]


@nb.njit(cache=True, error_model="numpy")
def project_xyz(c, X0, X1, X2, R, t, intr, dist):
    """Distorted pixel (u, v) of world point (X0, X1, X2) in camera c; nan behind the camera."""
    x = R[c, 0, 0] * X0 + R[c, 0, 1] * X1 + R[c, 0, 2] * X2 + t[c, 0]
    y = R[c, 1, 0] * X0 + R[c, 1, 1] * X1 + R[c, 1, 2] * X2 + t[c, 1]
    z = R[c, 2, 0] * X0 + R[c, 2, 1] * X1 + R[c, 2, 2] * X2 + t[c, 2]
    return _pixel(c, x, y, z, intr, dist)


@nb.njit(cache=True, error_model="numpy")
def project_points(c, X, R, t, intr, dist):
    """:func:`project_xyz` for points X (n, 3) -> (n, 2) pixels."""
    out = np.empty((X.shape[0], 2))
    for i in range(X.shape[0]):
        out[i, 0], out[i, 1] = project_xyz(c, X[i, 0], X[i, 1], X[i, 2], R, t, intr, dist)
    return out


@nb.njit(cache=True, error_model="numpy")
def _major(c, X0, X1, X2, a0, a1, diameter, R, t, intr, dist, Rown, centre):
    """Predicted major axis (px): image of the diameter perpendicular to the line of sight that
    images along (a0, a1) (see :func:`tracking.triangulate.predict_major`).

    With ``d = X - centre`` and ``e = R^T K^-1 (a, 0)``: ``e_perp = e - (d.e / d.d) d``, the ends
    ``X +- (D/2) e_perp / |e_perp|``, projected as ``R X + t +- R (D/2) e_perp / |e_perp|``.
    """
    if not (math.isfinite(a0) and math.isfinite(a1)):
        a0, a1 = 1.0, 0.0
    d0, d1, d2 = X0 - centre[c, 0], X1 - centre[c, 1], X2 - centre[c, 2]
    c0, c1 = a0 / intr[c, 0], a1 / intr[c, 1]  # K^-1 (a, 0) in camera axes (fx, fy)
    e0 = Rown[c, 0, 0] * c0 + Rown[c, 1, 0] * c1  # R^T (c0, c1, 0)
    e1 = Rown[c, 0, 1] * c0 + Rown[c, 1, 1] * c1
    e2 = Rown[c, 0, 2] * c0 + Rown[c, 1, 2] * c1
    k = (d0 * e0 + d1 * e1 + d2 * e2) / (d0 * d0 + d1 * d1 + d2 * d2)
    e0, e1, e2 = e0 - k * d0, e1 - k * d1, e2 - k * d2
    sc = 0.5 * diameter / math.sqrt(e0 * e0 + e1 * e1 + e2 * e2)
    h0, h1, h2 = sc * e0, sc * e1, sc * e2
    x = R[c, 0, 0] * X0 + R[c, 0, 1] * X1 + R[c, 0, 2] * X2 + t[c, 0]
    y = R[c, 1, 0] * X0 + R[c, 1, 1] * X1 + R[c, 1, 2] * X2 + t[c, 1]
    z = R[c, 2, 0] * X0 + R[c, 2, 1] * X1 + R[c, 2, 2] * X2 + t[c, 2]
    hx = R[c, 0, 0] * h0 + R[c, 0, 1] * h1 + R[c, 0, 2] * h2
    hy = R[c, 1, 0] * h0 + R[c, 1, 1] * h1 + R[c, 1, 2] * h2
    hz = R[c, 2, 0] * h0 + R[c, 2, 1] * h1 + R[c, 2, 2] * h2
    up, vp = _pixel(c, x + hx, y + hy, z + hz, intr, dist)
    um, vm = _pixel(c, x - hx, y - hy, z - hz, intr, dist)
    return math.sqrt((up - um) ** 2 + (vp - vm) ** 2)


@nb.njit(cache=True, error_model="numpy")
def _chol(A, m, L):
    """Lower Cholesky factor of A[:m, :m] into L; False if not positive definite."""
    for i in range(m):
        for j in range(i + 1):
            s = A[i, j]
            for k in range(j):
                s -= L[i, k] * L[j, k]
            if i == j:
                if not s > 0.0:
                    return False
                L[i, i] = math.sqrt(s)
            else:
                L[i, j] = s / L[j, j]
        for j in range(i + 1, m):
            L[i, j] = 0.0
    return True


@nb.njit(cache=True, error_model="numpy")
def _chol_solve(L, m, b, out):
    """Solve (L L^T) out = b for vectors of length m."""
    for i in range(m):
        s = b[i]
        for k in range(i):
            s -= L[i, k] * out[k]
        out[i] = s / L[i, i]
    for i in range(m - 1, -1, -1):
        s = out[i]
        for k in range(i + 1, m):
            s -= L[k, i] * out[k]
        out[i] = s / L[i, i]


@nb.njit(cache=True, error_model="numpy")
def _gate_passes(S, m, y, Ls, yt, chi2_table, floor2, W):
    """Chi-square gate ``d^2 = y^T (S + floor2 I)^-1 y < chi2_table[m]`` of an m-vector innovation
    (False if that matrix is not positive definite); ``Ls``, ``yt``, ``W`` are work arrays."""
    for i in range(m):
        for j in range(m):
            W[i, j] = S[i, j]
        W[i, i] += floor2
    if not _chol(W, m, Ls):
        return False
    _chol_solve(Ls, m, y, yt)
    d2 = 0.0
    for i in range(m):
        d2 += y[i] * yt[i]
    return d2 < chi2_table[m]


@nb.njit(cache=True, error_model="numpy")
def _innovation(x, P, idx, nidx, obs_cam, obs_z, obs_dir, obs_size, diameter, R, t, intr, dist,
                Rown, centre, Wm, Wc, spread, white_px, white_size, cam_scale, P33, L33, sig, Z, zm,
                y, bcol, isz, Szz, Cpz, A, PHt, S, colv, solv):
    """Innovation y, covariance S and P H^T for observations idx[:nidx] (into the work arrays);
    the white noise of camera c's centre coordinate a (0: u, 1: v) is ``white_px * cam_scale[2 c + a]``.

    Returns (m, ok): the measurement count and False if P33 is not positive definite or a
    prediction is not finite.
    """
    n = x.shape[0]
    for i in range(3):
        for j in range(3):
            P33[i, j] = 0.5 * (P[i, j] + P[j, i])
    if not _chol(P33, 3, L33):
        return 0, False
    # sigma points: x, x + spread L[:, j], x - spread L[:, j]
    for i in range(3):
        sig[0, i] = x[i]
    for j in range(3):
        for i in range(3):
            sig[1 + j, i] = x[i] + L33[i, j] * spread
            sig[4 + j, i] = x[i] - L33[i, j] * spread
    m = 0
    for jj in range(nidx):
        o = idx[jj]
        c = obs_cam[o]
        for s in range(7):
            Z[s, m], Z[s, m + 1] = project_xyz(c, sig[s, 0], sig[s, 1], sig[s, 2], R, t, intr, dist)
        y[m], y[m + 1] = obs_z[o, 0], obs_z[o, 1]
        bcol[m], bcol[m + 1] = 9 + 2 * c, 10 + 2 * c
        isz[m], isz[m + 1] = False, False
        m += 2
        if obs_size[o]:
            for s in range(7):
                Z[s, m] = _major(c, sig[s, 0], sig[s, 1], sig[s, 2], obs_dir[o, 0], obs_dir[o, 1],
                                 diameter, R, t, intr, dist, Rown, centre)
            y[m] = obs_z[o, 2]
            bcol[m] = -1
            isz[m] = True
            m += 1
    ok = True
    for i in range(m):
        acc = 0.0
        for s in range(7):
            acc += Wm[s] * Z[s, i]
        zm[i] = acc
        zh = acc + (x[bcol[i]] if bcol[i] >= 0 else 0.0)
        y[i] = y[i] - zh
        if not math.isfinite(y[i]):
            ok = False
    if not ok:
        return m, False
    # Szz = sum_s Wc dZ dZ^T, Cpz = sum_s Wc dX dZ^T
    for i in range(m):
        for j in range(m):
            acc = 0.0
            for s in range(7):
                acc += Wc[s] * (Z[s, i] - zm[i]) * (Z[s, j] - zm[j])
            Szz[i, j] = acc
        for a in range(3):
            acc = 0.0
            for s in range(7):
                acc += Wc[s] * (sig[s, a] - x[a]) * (Z[s, i] - zm[i])
            colv[a] = acc
        # A[i, :] = (P33^-1 Cpz[:, i])^T (statistical linearisation of h)
        _chol_solve(L33, 3, colv, solv)
        for a in range(3):
            Cpz[a, i] = colv[a]
            A[i, a] = solv[a]
    # P H^T with H = [A, bias selector, 0]
    for r in range(n):
        for i in range(m):
            acc = P[r, 0] * A[i, 0] + P[r, 1] * A[i, 1] + P[r, 2] * A[i, 2]
            if bcol[i] >= 0:
                acc += P[r, bcol[i]]
            PHt[r, i] = acc
    # S = H P H^T - A P33 A^T + Szz + R
    for i in range(m):
        b0 = A[i, 0] * P33[0, 0] + A[i, 1] * P33[1, 0] + A[i, 2] * P33[2, 0]
        b1 = A[i, 0] * P33[0, 1] + A[i, 1] * P33[1, 1] + A[i, 2] * P33[2, 1]
        b2 = A[i, 0] * P33[0, 2] + A[i, 1] * P33[1, 2] + A[i, 2] * P33[2, 2]
        for j in range(m):
            hph = A[i, 0] * PHt[0, j] + A[i, 1] * PHt[1, j] + A[i, 2] * PHt[2, j]
            if bcol[i] >= 0:
                hph += PHt[bcol[i], j]
            S[i, j] = hph - (b0 * A[j, 0] + b1 * A[j, 1] + b2 * A[j, 2]) + Szz[i, j]
        w = white_size if isz[i] else white_px * cam_scale[bcol[i] - 9]
        S[i, i] += w * w
        for j in range(m):
            if not math.isfinite(S[i, j]):
                ok = False
    return m, ok


@nb.njit(cache=True, error_model="numpy")
def forward(x0, P0, Fs, Qs1, dts, q, tau, sigma_bias, sigma_px, sigma_size, cam_scale, gstart,
            obs_cam, obs_z, obs_dir, obs_size, diameter, R, t, intr, dist, Rown, centre, Wm, Wc,
            spread, mode, fixed, chi2_table, gate_floor, end_after, store, terms):
    """One forward pass. Camera c's errors (white and correlated) of centre coordinate a (0: u,
    1: v) are ``cam_scale[2 c + a]`` times ``sigma_px`` and ``sigma_bias``.
    ``mode`` 0: gate, 1: all kept, 2: ``fixed`` kept flags (per observation); the gate tests
    ``d^2`` with ``S + gate_floor^2 I`` (``gate_floor``: least tolerance per measured value, px);
    ``store`` False skips writing the per-step states (Xs, Ps then hold one dummy row); ``terms``,
    if not empty (length: the number of groups), receives each time's log-likelihood term (0
    where nothing is kept; they sum to the log-likelihood).

    Returns (loglik, Xs, Ps, used flags per observation, ok); ok False (loglik -inf) if an
    innovation covariance is not positive definite.
    """
    n = x0.shape[0]
    ng = gstart.shape[0] - 1
    nobs = obs_cam.shape[0]
    nbias = n - 9
    MM = chi2_table.shape[0]
    Xs = np.zeros((ng if store else 1, n))
    Ps = np.zeros((ng if store else 1, n, n))
    used = np.zeros(nobs, np.bool_)
    # work arrays
    x = x0.copy()
    P = P0.copy()
    FP = np.empty((n, n))
    P33, L33 = np.empty((3, 3)), np.empty((3, 3))
    sig, Z = np.empty((7, 3)), np.empty((7, MM))
    zm, y, yt = np.empty(MM), np.empty(MM), np.empty(MM)
    bcol, isz = np.empty(MM, np.int64), np.empty(MM, np.bool_)
    Szz, S, Ls, Sinv = (np.empty((MM, MM)), np.empty((MM, MM)), np.empty((MM, MM)),
                        np.empty((MM, MM)))
    Cpz, A = np.empty((3, MM)), np.empty((MM, 3))
    PHt, K = np.empty((n, MM)), np.empty((n, MM))
    colv, solv = np.empty(MM), np.empty(MM)
    idx = np.empty(MM, np.int64)
    # stationary variance of each correlated-error state (coordinate i % 2 of camera i // 2)
    sb2 = np.empty(nbias)
    for i in range(nbias):
        sb2[i] = (sigma_bias * cam_scale[i]) ** 2
        P[9 + i, 9 + i] = sb2[i]
    floor2 = gate_floor * gate_floor
    ll = 0.0
    keep_terms = terms.shape[0] > 0
    if keep_terms:
        terms[:] = 0.0
    ended = False
    run_rejected = 0
    log2pi = math.log(2 * math.pi)
    one = np.int64(1)  # a run-time count (a literal 1 would compile a second _innovation)
    for k in range(ng):
        if k > 0:
            # x = F x, P = F P F^T + Q with F = diag(F_ca(dt), phi I), Q = diag(q Q1(dt),
            # sb^2 (1 - phi^2) I); F_ca = f1(dt) (x) I3 with f1 = [[1, dt, dt^2/2], [0, 1, dt], [0, 0, 1]]
            Fk, Qk = Fs[k - 1], Qs1[k - 1]
            f01, f02, f12 = Fk[0, 3], Fk[0, 6], Fk[3, 6]
            phi = math.exp(-dts[k - 1] / tau)
            for c in range(3):
                x[c] = x[c] + f01 * x[3 + c] + f02 * x[6 + c]
                x[3 + c] = x[3 + c] + f12 * x[6 + c]
            for i in range(9, n):
                x[i] = phi * x[i]
            for j in range(n):  # rows: FP = F P
                for c in range(3):
                    FP[c, j] = P[c, j] + f01 * P[3 + c, j] + f02 * P[6 + c, j]
                    FP[3 + c, j] = P[3 + c, j] + f12 * P[6 + c, j]
                    FP[6 + c, j] = P[6 + c, j]
                for i in range(9, n):
                    FP[i, j] = phi * P[i, j]
            for i in range(n):  # columns: P = FP F^T
                for c in range(3):
                    P[i, c] = FP[i, c] + f01 * FP[i, 3 + c] + f02 * FP[i, 6 + c]
                    P[i, 3 + c] = FP[i, 3 + c] + f12 * FP[i, 6 + c]
                    P[i, 6 + c] = FP[i, 6 + c]
                for j in range(9, n):
                    P[i, j] = FP[i, j] * phi
            for i in range(9):
                for j in range(9):
                    P[i, j] += q * Qk[i, j]
            for i in range(9, n):
                P[i, i] += sb2[i - 9] * (1.0 - phi * phi)
        a, b = gstart[k], gstart[k + 1]
        have = False  # innovation of the kept set already in the work arrays
        m = 0
        if mode == 2:
            for o in range(a, b):
                used[o] = fixed[o]
        elif ended:
            pass
        elif mode == 0:
            # chi-square gate: the whole group, else each observation alone
            for j in range(b - a):
                idx[j] = a + j
            m, ok = _innovation(x, P, idx, b - a, obs_cam, obs_z, obs_dir, obs_size, diameter, R, t,
                                intr, dist, Rown, centre, Wm, Wc, spread, sigma_px, sigma_size,
                                cam_scale, P33, L33, sig, Z, zm, y, bcol, isz, Szz, Cpz, A, PHt, S,
                                colv, solv)
            passed = ok and _gate_passes(S, m, y, Ls, yt, chi2_table, floor2, Sinv)
            if passed:
                for o in range(a, b):
                    used[o] = True
                have = True
            elif b - a > 1:
                for o in range(a, b):
                    idx[0] = o
                    m1, ok = _innovation(x, P, idx, one, obs_cam, obs_z, obs_dir, obs_size, diameter,
                                         R, t, intr, dist, Rown, centre, Wm, Wc, spread, sigma_px,
                                         sigma_size, cam_scale, P33, L33, sig, Z, zm, y, bcol,
                                         isz, Szz, Cpz, A, PHt, S, colv, solv)
                    used[o] = ok and _gate_passes(S, m1, y, Ls, yt, chi2_table, floor2, Sinv)
            any_kept = False
            for o in range(a, b):
                any_kept = any_kept or used[o]
            run_rejected = 0 if any_kept else run_rejected + 1
            ended = run_rejected >= end_after
        else:
            for o in range(a, b):
                used[o] = True
        nk = one - one  # a run-time count (not the literal 0)
        for o in range(a, b):
            if used[o]:
                idx[nk] = o
                nk += 1
        if nk > 0:
            ok = True
            if not have:
                m, ok = _innovation(x, P, idx, nk, obs_cam, obs_z, obs_dir, obs_size, diameter, R, t,
                                    intr, dist, Rown, centre, Wm, Wc, spread, sigma_px, sigma_size,
                                    cam_scale, P33, L33, sig, Z, zm, y, bcol, isz, Szz, Cpz, A, PHt, S, colv,
                                    solv)
            if not ok:
                for o in range(a, b):
                    used[o] = False
            else:
                if not _chol(S, m, Ls):
                    return -np.inf, Xs, Ps, used, False
                # log-likelihood term; S^-1 from the Cholesky factor
                logdet = 0.0
                for i in range(m):
                    logdet += 2.0 * math.log(Ls[i, i])
                for j in range(m):
                    for i in range(m):
                        colv[i] = 1.0 if i == j else 0.0
                    _chol_solve(Ls, m, colv, solv)
                    for i in range(m):
                        Sinv[i, j] = solv[i]
                _chol_solve(Ls, m, y, yt)
                d2 = 0.0
                for i in range(m):
                    d2 += y[i] * yt[i]
                term = -0.5 * (d2 + logdet + m * log2pi)
                ll += term
                if keep_terms:
                    terms[k] = term
                # K = P H^T S^-1; x += K y; P -= K S K^T (= P H^T S^-1 H P), symmetrised
                for r in range(n):
                    for j in range(m):
                        acc = 0.0
                        for i in range(m):
                            acc += PHt[r, i] * Sinv[i, j]
                        K[r, j] = acc
                    acc = 0.0
                    for i in range(m):
                        acc += K[r, i] * y[i]
                    x[r] += acc
                for r in range(n):
                    for c in range(r, n):
                        acc1 = 0.0
                        acc2 = 0.0
                        for i in range(m):
                            acc1 += K[r, i] * PHt[c, i]
                            acc2 += K[c, i] * PHt[r, i]
                        v = 0.5 * (P[r, c] + P[c, r]) - 0.5 * (acc1 + acc2)
                        P[r, c] = v
                        P[c, r] = v
        if store:
            for i in range(n):
                Xs[k, i] = x[i]
                for c in range(n):
                    Ps[k, i, c] = P[i, c]
    return ll, Xs, Ps, used, True


@nb.njit(cache=True, error_model="numpy")
def predict_major_points(c, X, a0, a1, diameter, R, t, intr, dist, Rown, centre):
    """The compiled filter's predicted major axis (px) for centres X (n, 3) (for tests)."""
    out = np.empty(X.shape[0])
    for i in range(X.shape[0]):
        out[i] = _major(c, X[i, 0], X[i, 1], X[i, 2], a0, a1, diameter, R, t, intr, dist, Rown, centre)
    return out
