"""Maximum-likelihood search over a few log noise parameters in few filter passes.

Each likelihood evaluation is a whole forward filter pass, so the search spends few of them:
BFGS on the negative log-likelihood, a sum over measurement times
``f(theta) = sum_k f_k(theta)`` (the innovation terms), with

* forward-difference gradients ``(f_k(theta + h e_i) - f_k(theta)) / h`` of every term (``h``
  backwards at an upper bound; ``p`` passes in one batch), evaluated only at accepted points
  (a trial step costs one pass);
* a starting inverse Hessian ``H``: given (a previous search's, on nearly the same problem), or
  ``B^-1`` with ``B = sum_k (grad f_k)(grad f_k)^T`` the outer product of the per-time scores
  (Berndt-Hall-Hall-Hausman: for the right noise model the scores are uncorrelated with mean
  zero and ``B`` estimates the Fisher information; free once the gradient is known), or the
  inverse of the forward-difference Hessian (``p (p + 3) / 2`` passes; eigenvalues made positive);
* the quasi-Newton step ``d = -H g`` over the free variables (a variable at a bound is held if
  its gradient or its step points out), at most ``MAX_STEP`` per log parameter and shortened to
  end on the first bound it meets, and the BFGS update
  ``H+ = (I - rho s y^T) H (I - rho y s^T) + rho s s^T``, ``rho = 1 / (y^T s)`` (``s`` the step,
  ``y`` the gradient change; skipped, and the next step allowed to double while ``f`` falls,
  where ``y^T s <= 0``);
* Armijo backtracking ``f(x + t d) <= f(x) + c1 t g^T d``;
* convergence when the predicted gain ``1/2 g^T H g`` is below ``tol`` and every free gradient
  component below ``gtol``, or a step is below the difference step's resolution (optionally,
  where the gradient is above ``gtol`` such a step is taken as a bad curvature estimate and the
  search restarts once from the outer product), or a step gains less than ``tol / 100`` with
  the gradient below ``gtol``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

MAX_STEP = 2.0  # largest change of one log parameter in a step
C1 = 1e-4  # Armijo constant
SHRINK = 0.25  # backtracking factor
HESS_STEP = 0.05  # log-parameter step of the differences of a starting Hessian
CURV_MIN = 1e-2  # smallest curvature of a starting Hessian (caps its steps in flat directions)
BOUND_TOL = 1e-9  # a variable this close to a bound is at it


@dataclass
class SearchResult:
    """``x`` the minimiser, ``f`` its value, ``passes`` the function evaluations spent,
    ``iterations`` the accepted steps, ``hinv`` the final inverse-Hessian estimate, ``converged``
    False if the search ended on ``max_iter`` or a failed line search."""

    x: np.ndarray
    f: float
    passes: int
    iterations: int
    hinv: np.ndarray | None = None
    converged: bool = False


def _inverse_psd(B: np.ndarray) -> np.ndarray:
    """Inverse of a symmetric positive semi-definite matrix, eigenvalues floored at 1e-8 of the
    largest (a direction without information gets a long, capped, step)."""
    lam, U = np.linalg.eigh(B)
    lam = np.maximum(lam, 1e-8 * max(float(np.max(lam)), 1e-300))
    return (U / lam) @ U.T


def _direction(H: np.ndarray, g: np.ndarray, x: np.ndarray, lb: np.ndarray, ub: np.ndarray
               ) -> tuple[np.ndarray, np.ndarray]:
    """Quasi-Newton step ``d = -H g`` over the free variables, and the free mask.

    A variable on a bound is held if its gradient, or (after the others are solved for) its step,
    points out of the box.
    """
    lo, hi = x <= lb + BOUND_TOL, x >= ub - BOUND_TOL
    free = ~((lo & (g > 0)) | (hi & (g < 0)))
    d = np.zeros(len(x))
    for _ in range(len(x)):
        d[:] = 0.0
        d[free] = -H[np.ix_(free, free)] @ g[free]
        out = free & ((lo & (d < 0)) | (hi & (d > 0)))
        if not np.any(out):
            break
        free &= ~out
    return d, free


def _fd_hessian(evaluate, x: np.ndarray, f: float, ub: np.ndarray, h: float) -> np.ndarray:
    """Forward-difference Hessian ``(f(x + h_i + h_j) - f(x + h_i) - f(x + h_j) + f(x)) / (h_i h_j)``
    (``p (p + 3) / 2`` passes, one batch; ``h`` backwards at an upper bound), made positive
    definite (eigenvalues ``|lambda|``, at least ``CURV_MIN``)."""
    p = len(x)
    hs = np.where(x + h <= ub, h, -h)
    E = np.diag(hs)
    pairs = [(i, j) for i in range(p) for j in range(i, p)]
    v, _ = evaluate(np.array([x + E[i] for i in range(p)] + [x + E[i] + E[j] for i, j in pairs]))
    A = np.empty((p, p))
    for (i, j), fv in zip(pairs, v[p:], strict=True):
        A[i, j] = A[j, i] = (fv - v[i] - v[j] + f) / (hs[i] * hs[j])
    if not np.all(np.isfinite(A)):
        return np.eye(p)
    lam, U = np.linalg.eigh(A)
    return (U * np.maximum(np.abs(lam), CURV_MIN)) @ U.T


def minimise(fun: Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]], x0: np.ndarray,
             lb: np.ndarray, ub: np.ndarray, *, step: float = 1e-6, tol: float = 1e-3,
             gtol: float = 1e-2, curvature: str = "outer", hinv0: np.ndarray | None = None,
             max_iter: int = 40, restart: bool = False) -> SearchResult:
    """Minimise ``f = sum_k f_k`` within ``lb <= x <= ub``.

    ``restart``: a step below the difference step's resolution while a free gradient component
    is above ``gtol`` restarts the curvature once from the outer product instead of ending the
    search (see the module docstring).

    ``fun`` maps rows of points (n, p) to their values (n,) and terms (n, K). Non-finite values
    count as worse than any finite one (the line search backs off).
    """
    x = np.clip(np.asarray(x0, dtype=np.float64), lb, ub)
    p = len(x)
    passes = 0

    def evaluate(xs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        nonlocal passes
        passes += len(xs)
        v, parts = fun(xs)
        return np.where(np.isfinite(v), v, np.inf), parts

    def scores(x: np.ndarray, fx: float, px: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        h = np.where(x + step <= ub, step, -step)
        v, parts = evaluate(x[None] + np.diag(h))
        g = (v - fx) / h
        G = (parts - px[None]).T / h  # (K, p): the per-time gradients
        bad = ~np.isfinite(g)
        G[:, bad] = 0.0
        return np.where(bad, 0.0, g), np.where(np.isfinite(G), G, 0.0)

    fv, parts = evaluate(x[None])
    f, px = float(fv[0]), parts[0]
    if not np.isfinite(f) or p == 0:
        return SearchResult(x, f, passes, 0)
    g, G = scores(x, f, px)
    if hinv0 is not None:
        H = np.array(hinv0, dtype=np.float64)
    elif curvature == "outer":
        H = _inverse_psd(G.T @ G)
    else:
        H = _inverse_psd(_fd_hessian(evaluate, x, f, ub, HESS_STEP))
    expand, converged, restarted, it = False, False, False, 0
    for it in range(1, max_iter + 1):  # noqa: B007 (the count is returned)
        with np.errstate(over="ignore", invalid="ignore"):
            d, free = _direction(H, g, x, lb, ub)
        if not np.all(np.isfinite(d)) or float(g @ d) >= 0:
            # not a descent direction (or the curvature estimate overflowed): restart from the
            # outer product of the scores
            H = _inverse_psd(G.T @ G)
            d, free = _direction(H, g, x, lb, ub)
        gmax = float(np.max(np.abs(g[free]))) if np.any(free) else 0.0
        if 0.5 * float(-g @ d) < tol and gmax < gtol:
            converged = True
            break
        big = float(np.max(np.abs(d)))
        if big == 0.0:
            converged = True
            break
        if big > MAX_STEP:
            d *= MAX_STEP / big
        # a step that would leave the box is shortened to end on the first bound it meets (a
        # clipped step would not point along d, and the line search would creep)
        with np.errstate(divide="ignore", invalid="ignore"):
            room = np.where(d > 0, (ub - x) / d, np.where(d < 0, (lb - x) / d, np.inf))
        t_box = float(np.min(room))
        if t_box < 1.0:
            d *= max(t_box, 0.0)
            if not np.any(d):
                break
        t, accepted = 1.0, False
        for _ in range(30):
            xn = np.clip(x + t * d, lb, ub)
            fv, parts = evaluate(xn[None])
            if fv[0] <= f + C1 * float(g @ (xn - x)):
                accepted = True
                break
            t *= SHRINK
        if not accepted:
            break
        fn, pn = float(fv[0]), parts[0]
        if expand and t == 1.0:
            # the last step met negative curvature (no update): while doubling the step still
            # lowers f, take the longer one (one pass each)
            while True:
                xe = np.clip(x + 2 * t * d, lb, ub)
                fe, pe = evaluate(xe[None])
                if not fe[0] < fn or np.array_equal(xe, xn):
                    break
                xn, fn, pn, t = xe, float(fe[0]), pe[0], 2 * t
        stalled = float(np.max(np.abs(xn - x))) < 10 * step  # below the gradient's resolution
        small = f - fn < 0.01 * tol
        if stalled and restart and gmax >= gtol and not restarted:
            # a step below the resolution where the gradient is not small: the curvature
            # estimate is far off (a differenced Hessian where the likelihood bends sharply);
            # once, restart from the outer product of the scores
            H, restarted = _inverse_psd(G.T @ G), True
            continue
        if stalled:
            x, f, converged = xn, fn, True
            break
        gn, Gn = scores(xn, fn, pn)
        s, yv = xn - x, gn - g
        sy = float(s @ yv)
        expand = not sy > 1e-12 * float(np.linalg.norm(s) * np.linalg.norm(yv))
        if not expand:
            rho = 1.0 / sy
            V = np.eye(p) - rho * np.outer(s, yv)
            with np.errstate(over="ignore", invalid="ignore"):
                Hn = V @ H @ V.T + rho * np.outer(s, s)
            if np.all(np.isfinite(Hn)):  # an overflowing update is skipped (the step is kept)
                H = Hn
        x, f, g, G = xn, fn, gn, Gn
        if small and float(np.max(np.abs(g))) < gtol:
            converged = True
            break
    return SearchResult(x, f, passes, it, H, converged)
