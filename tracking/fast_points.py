"""Compiled (numba) raw 3D points of :meth:`tracking.smoother.TrackSmoother.smooth`.

The same computation as :func:`tracking.triangulate.refine_point` on the measurement function of
:func:`tracking.triangulate.measurement_function`, for every measurement time at once: weighted
Gauss-Newton ``min sum ((z - h(X)) / sigma)^2`` with the central-difference Jacobian
``J[:, a] = (h(X + s e_a) - h(X - s e_a)) / 2s`` (``s = 1e-4`` m), at most ``iterations`` steps
``dx = (J^T W J)^-1 J^T W r`` (stopping once ``|dx| < 1e-7`` m), and the covariance
``(J^T W J)^-1`` at the last point. ``h`` stacks ``(u, v)`` and, with a size, the major axis of
each kept observation (:func:`tracking.fast_filter.project_xyz`, :func:`tracking.fast_filter._major`).
``tests/test_tracking_compiled.py`` compares it with the reference on real clips.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from .fast_filter import _major, project_xyz

STEP = 1e-4  # Jacobian difference step, m (as tracking.triangulate._jacobian_residual)


@nb.njit(cache=True, error_model="numpy")
def _h(X0, X1, X2, a, b, used, obs_cam, obs_dir, obs_size, diameter, R, t, intr, dist, Rown, centre,
       out):
    """Stacked predictions of the kept observations a..b-1 at (X0, X1, X2) into ``out``; count."""
    m = 0
    for o in range(a, b):
        if not used[o]:
            continue
        c = obs_cam[o]
        out[m], out[m + 1] = project_xyz(c, X0, X1, X2, R, t, intr, dist)
        m += 2
        if obs_size[o]:
            out[m] = _major(c, X0, X1, X2, obs_dir[o, 0], obs_dir[o, 1], diameter, R, t, intr, dist,
                            Rown, centre)
            m += 1
    return m


@nb.njit(cache=True, error_model="numpy")
def _inv3(A, out):
    """Inverse of a 3x3 matrix by cofactors; False if singular or not finite."""
    c00 = A[1, 1] * A[2, 2] - A[1, 2] * A[2, 1]
    c01 = A[1, 2] * A[2, 0] - A[1, 0] * A[2, 2]
    c02 = A[1, 0] * A[2, 1] - A[1, 1] * A[2, 0]
    det = A[0, 0] * c00 + A[0, 1] * c01 + A[0, 2] * c02
    if not (math.isfinite(det) and det != 0.0):
        return False
    inv = 1.0 / det
    out[0, 0], out[1, 0], out[2, 0] = c00 * inv, c01 * inv, c02 * inv
    out[0, 1] = (A[0, 2] * A[2, 1] - A[0, 1] * A[2, 2]) * inv
    out[1, 1] = (A[0, 0] * A[2, 2] - A[0, 2] * A[2, 0]) * inv
    out[2, 1] = (A[0, 1] * A[2, 0] - A[0, 0] * A[2, 1]) * inv
    out[0, 2] = (A[0, 1] * A[1, 2] - A[0, 2] * A[1, 1]) * inv
    out[1, 2] = (A[0, 2] * A[1, 0] - A[0, 0] * A[1, 2]) * inv
    out[2, 2] = (A[0, 0] * A[1, 1] - A[0, 1] * A[1, 0]) * inv
    return True


@nb.njit(cache=True, error_model="numpy")
def _normal_matrix(J, w, m, A):
    """``A = J^T W J`` (3, 3) over the first ``m`` rows, ``W = diag(w)``."""
    for i in range(3):
        for j in range(3):
            acc = 0.0
            for q in range(m):
                acc += J[q, i] * w[q] * J[q, j]
            A[i, j] = acc


@nb.njit(cache=True, error_model="numpy")
def _jac_res(X, a, b, z, used, obs_cam, obs_dir, obs_size, diameter, R, t, intr, dist, Rown, centre,
             hp, hm, J, r):
    """Central-difference Jacobian J (m, 3) and residual r = z - h(X); False if not finite."""
    ok = True
    for k in range(3):
        X0, X1, X2 = X[0], X[1], X[2]
        d0, d1, d2 = (STEP if k == 0 else 0.0), (STEP if k == 1 else 0.0), (STEP if k == 2 else 0.0)
        m = _h(X0 + d0, X1 + d1, X2 + d2, a, b, used, obs_cam, obs_dir, obs_size, diameter, R, t,
               intr, dist, Rown, centre, hp)
        _h(X0 - d0, X1 - d1, X2 - d2, a, b, used, obs_cam, obs_dir, obs_size, diameter, R, t, intr,
           dist, Rown, centre, hm)
        for i in range(m):
            J[i, k] = (hp[i] - hm[i]) / (2 * STEP)
            ok = ok and math.isfinite(J[i, k])
    m = _h(X[0], X[1], X[2], a, b, used, obs_cam, obs_dir, obs_size, diameter, R, t, intr, dist, Rown,
           centre, hp)
    for i in range(m):
        r[i] = z[i] - hp[i]
        ok = ok and math.isfinite(r[i])
    return ok


@nb.njit(cache=True, error_model="numpy")
def raw_points(X0s, gstart, used, obs_cam, obs_z, obs_dir, obs_size, sig_px, sig_size, diameter, R,
               t, intr, dist, Rown, centre, iterations):
    """Raw point (n, 3), covariance (n, 3, 3), chi-square ``sum w r^2`` (n,) and a flag per
    measurement time (n,). ``sig_px`` the centre's std per camera and coordinate (``2 c + a``, a 0: u,
    1: v; px), ``sig_size`` the size's.

    The flag is False where the time has fewer than 3 kept measured values, the start ``X0s[k]``
    is not finite, the normal matrix is singular, or the result is not finite.
    """
    ng = gstart.shape[0] - 1
    MM = 3 * 16  # (u, v, size) per camera, at most 16 cameras
    Xo = np.full((ng, 3), np.nan)
    Co = np.full((ng, 3, 3), np.nan)
    chi = np.full(ng, np.nan)
    ok = np.zeros(ng, np.bool_)
    z, w = np.empty(MM), np.empty(MM)
    hp, hm, r = np.empty(MM), np.empty(MM), np.empty(MM)
    J = np.empty((MM, 3))
    A, Ai = np.empty((3, 3)), np.empty((3, 3))
    X = np.empty(3)
    for k in range(ng):
        a, b = gstart[k], gstart[k + 1]
        m = 0
        for o in range(a, b):
            if used[o]:
                z[m], z[m + 1] = obs_z[o, 0], obs_z[o, 1]
                su, sv = sig_px[2 * obs_cam[o]], sig_px[2 * obs_cam[o] + 1]
                w[m], w[m + 1] = 1.0 / (su * su), 1.0 / (sv * sv)
                m += 2
                if obs_size[o]:
                    z[m] = obs_z[o, 2]
                    w[m] = 1.0 / (sig_size * sig_size)
                    m += 1
        if m < 3:
            continue
        good = True
        for i in range(3):
            X[i] = X0s[k, i]
            good = good and math.isfinite(X[i])
        if not good:
            continue
        fin = _jac_res(X, a, b, z, used, obs_cam, obs_dir, obs_size, diameter, R, t, intr, dist, Rown,
                       centre, hp, hm, J, r)
        singular = False
        for _ in range(iterations):
            if not fin:
                break
            # normal equations A dx = J^T W r
            _normal_matrix(J, w, m, A)
            if not _inv3(A, Ai):
                singular = True
                break
            g0 = g1 = g2 = 0.0
            for q in range(m):
                g0 += J[q, 0] * w[q] * r[q]
                g1 += J[q, 1] * w[q] * r[q]
                g2 += J[q, 2] * w[q] * r[q]
            dn = 0.0
            for i in range(3):
                dx = Ai[i, 0] * g0 + Ai[i, 1] * g1 + Ai[i, 2] * g2
                X[i] += dx
                dn += dx * dx
            fin = _jac_res(X, a, b, z, used, obs_cam, obs_dir, obs_size, diameter, R, t, intr, dist,
                           Rown, centre, hp, hm, J, r)
            if math.sqrt(dn) < 1e-7:
                break
        if singular:
            continue
        _normal_matrix(J, w, m, A)
        if not _inv3(A, Ai):
            continue
        acc = 0.0
        for q in range(m):
            acc += w[q] * r[q] * r[q]
        chi[k] = acc
        good = True
        for i in range(3):
            Xo[k, i] = X[i]
            good = good and math.isfinite(X[i])
            for j in range(3):
                Co[k, i, j] = Ai[i, j]
                good = good and math.isfinite(Ai[i, j])
        ok[k] = good
    return Xo, Co, chi, ok
