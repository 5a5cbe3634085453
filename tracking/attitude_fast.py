"""Compiled (numba) forward pass of the linearised attitude filter (:mod:`tracking.attitude_filter`).

One pass runs the Kalman filter of that module's state-space model for one row of log noise
parameters ``(log sigma_c..., log g, logit f, log tau, log q, logit f_s, log tau_s, logit f_st)``
(``f_s`` the slow share of the radial shape component, ``f_st`` of the tangential one):

* predict ``x = F x``, ``P = F P F^T + Q``, ``F = blockdiag(F_ca(dt), phi I, phi_s I, I)``,
  ``Q = blockdiag(q Q_ca(dt), (1 - phi^2) Sigma_e, (1 - phi_s^2) Sigma_s, 0)``,
  ``phi = exp(-dt / tau)``, ``phi_s = exp(-dt / tau_s)`` (the fast and the slow correlated
  errors; the imaging parameters constant);
* update with every kept detection of the time stacked: ``S = H P H^T + R``, the innovation
  ``y = z - H x``, ``x += P H^T S^-1 y``, ``P -= P H^T S^-1 H P``;
* the innovation log-likelihood ``-1/2 (y^T S^-1 y + log det S + m log 2 pi)`` from the
  Cholesky factor of ``S`` (``-inf`` if ``S`` is not positive definite).

:func:`forward_many` runs several rows (the noise search's gradient passes).
``tests/test_tracking_attitude.py`` checks the log-likelihood against the dense Gaussian of all
measurements stacked.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from .fast_filter import _chol, _chol_solve

_LOG_2PI = math.log(2.0 * math.pi)


@nb.njit(cache=True, error_model="numpy")
def _left_multiply(F, phi, phis, ne, A, out):
    """``out = blockdiag(F, phi I_ne, phis I_ne, I) A`` for the attitude state's transition
    (``F`` 6 x 6)."""
    n = A.shape[0]
    for i in range(6):
        for j in range(n):
            s = 0.0
            for a in range(6):
                s += F[i, a] * A[a, j]
            out[i, j] = s
    for i in range(6, n):
        d = phi if i < 6 + ne else (phis if i < 6 + 2 * ne else 1.0)
        for j in range(n):
            out[i, j] = d * A[i, j]


@nb.njit(cache=True, error_model="numpy")
def forward(theta, t, F6, Q6, gstart, use, camera, scale, z, H, basis, x0, p0, nc, terms,
            store, Xs, Ps):
    """One filter pass (see the module docstring); returns the log-likelihood.

    ``theta`` the log parameters; ``t`` (K,) times; ``F6, Q6`` (K-1, 6, 6) the attitude's
    transition and unit process noise; ``gstart`` (K+1,) first detection of each time; ``use``,
    ``camera``, ``scale`` (J,) per detection; ``z`` (J, 2), ``H`` (J, 2, n), ``basis`` (J, 2, 2)
    its linearised measurement; ``x0`` (n,) the start; ``p0`` (n,) the start's variances (those
    of the correlated errors are set here); ``terms`` (K,) receives each time's log-likelihood
    term; with ``store`` the filtered means and covariances go into ``Xs`` (K, n), ``Ps`` (K, n, n).
    """
    n = x0.shape[0]
    K = t.shape[0]
    ne = 2 * nc
    g = math.exp(theta[nc])
    f = 1.0 / (1.0 + math.exp(-theta[nc + 1]))
    tau = math.exp(theta[nc + 2])
    q = math.exp(theta[nc + 3])
    fs_r = 1.0 / (1.0 + math.exp(-theta[nc + 4]))
    tau_s = math.exp(theta[nc + 5])
    fs_t = 1.0 / (1.0 + math.exp(-theta[nc + 6]))
    var_e = np.empty(ne)
    var_s = np.empty(ne)
    var_w = np.empty(ne)
    for c in range(nc):
        s2 = math.exp(2.0 * theta[c])
        for r in range(2):
            v = s2 * (g * g if r == 1 else 1.0)
            fs = fs_t if r == 1 else fs_r
            var_s[2 * c + r] = fs * v
            var_e[2 * c + r] = (1.0 - fs) * f * v
            var_w[2 * c + r] = (1.0 - fs) * (1.0 - f) * v
    x = x0.copy()
    P = np.zeros((n, n))
    for i in range(n):
        P[i, i] = p0[i]
    for i in range(ne):
        P[6 + i, 6 + i] = var_e[i]
        P[6 + ne + i, 6 + ne + i] = var_s[i]
    mmax = 2
    for k in range(K):
        mmax = max(mmax, 2 * (gstart[k + 1] - gstart[k]))
    T = np.empty((n, n))
    xt = np.empty(6)
    Hk = np.empty((mmax, n))
    zk = np.empty(mmax)
    PHt = np.empty((n, mmax))
    G = np.empty((mmax, n))
    ll = 0.0
    for k in range(K):
        if k > 0:
            # F = blockdiag(F6, phi I, phi_s I, I): x <- F x, P <- F P F^T + Q
            phi = math.exp(-(t[k] - t[k - 1]) / tau)
            phis = math.exp(-(t[k] - t[k - 1]) / tau_s)
            F = F6[k - 1]
            for i in range(6):
                s = 0.0
                for j in range(6):
                    s += F[i, j] * x[j]
                xt[i] = s
            x[:6] = xt
            for i in range(ne):
                x[6 + i] *= phi
                x[6 + ne + i] *= phis
            # F P F^T = F (F P)^T for a symmetric P
            _left_multiply(F, phi, phis, ne, P, T)
            _left_multiply(F, phi, phis, ne, T.T.copy(), P)
            for i in range(6):
                for j in range(6):
                    P[i, j] += q * Q6[k - 1, i, j]
            for i in range(ne):
                P[6 + i, 6 + i] += (1.0 - phi * phi) * var_e[i]
                P[6 + ne + i, 6 + ne + i] += (1.0 - phis * phis) * var_s[i]
        m = 0
        for j in range(gstart[k], gstart[k + 1]):
            if use[j]:
                m += 2
        terms[k] = 0.0
        if m > 0:
            R = np.zeros((m, m))
            a = 0
            for j in range(gstart[k], gstart[k + 1]):
                if not use[j]:
                    continue
                c = camera[j]
                s2 = scale[j] * scale[j]
                for r in range(2):
                    zk[a + r] = z[j, r]
                    for i in range(n):
                        Hk[a + r, i] = H[j, r, i]
                    for cc in range(2):
                        # E diag(var_w) E^T of this detection
                        R[a + r, a + cc] = s2 * (basis[j, r, 0] * var_w[2 * c] * basis[j, cc, 0]
                                                 + basis[j, r, 1] * var_w[2 * c + 1] * basis[j, cc, 1])
                a += 2
            for i in range(n):              # PHt = P H^T
                for r in range(m):
                    s = 0.0
                    for a in range(n):
                        s += P[i, a] * Hk[r, a]
                    PHt[i, r] = s
            S = R
            for r in range(m):              # S = H P H^T + R
                for cc in range(m):
                    s = 0.0
                    for a in range(n):
                        s += Hk[r, a] * PHt[a, cc]
                    S[r, cc] += s
            L = np.empty((m, m))
            if not _chol(S, m, L):
                terms[k] = -np.inf
                return -np.inf
            y = np.empty(m)
            for r in range(m):
                s = zk[r]
                for a in range(n):
                    s -= Hk[r, a] * x[a]
                y[r] = s
            u = np.empty(m)
            _chol_solve(L, m, y, u)
            logdet = 0.0
            quad = 0.0
            for r in range(m):
                logdet += 2.0 * math.log(L[r, r])
                quad += y[r] * u[r]
            terms[k] = -0.5 * (quad + logdet + m * _LOG_2PI)
            ll += terms[k]
            for i in range(n):
                s = 0.0
                for r in range(m):
                    s += PHt[i, r] * u[r]
                x[i] += s
            # P -= PHt S^-1 PHt^T: G = S^-1 PHt^T, column by column
            col = np.empty(m)
            gi = np.empty(m)
            for i in range(n):
                for r in range(m):
                    col[r] = PHt[i, r]
                _chol_solve(L, m, col, gi)
                for r in range(m):
                    G[r, i] = gi[r]
            for i in range(n):
                for j in range(i, n):
                    s = 0.0
                    for r in range(m):
                        s += PHt[i, r] * G[r, j]
                    v = 0.5 * ((P[i, j] - s) + (P[j, i] - s))
                    P[i, j] = v
                    P[j, i] = v
        if store:
            Xs[k] = x
            Ps[k] = P
    return ll


@nb.njit(cache=True, error_model="numpy")
def forward_many(thetas, t, F6, Q6, gstart, use, camera, scale, z, H, basis, x0, p0, nc):
    """Log-likelihoods (B,) and per-time terms (B, K) of :func:`forward` for each row of ``thetas``."""
    B = thetas.shape[0]
    K = t.shape[0]
    out = np.empty(B)
    terms = np.zeros((B, K))
    dummy_x = np.empty((1, 1))
    dummy_p = np.empty((1, 1, 1))
    store = B < 0  # a run-time False (a literal would compile a second forward)
    for b in range(B):
        out[b] = forward(thetas[b], t, F6, Q6, gstart, use, camera, scale, z, H, basis, x0, p0, nc,
                         terms[b], store, dummy_x, dummy_p)
    return out, terms
