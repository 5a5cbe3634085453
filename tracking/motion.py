"""The constant-acceleration motion model with white-jerk process noise, in any number of axes.

State per axis ``(p, dp, ddp)``, stored derivative-major: ``p_1..p_a, dp_1..dp_a, ddp_1..ddp_a``
for ``a`` axes. Over a step ``dt`` (s)::

    F = f1 (x) I_a,   f1 = [[1, dt, dt^2/2], [0, 1, dt], [0, 0, 1]]
    Q = q Qb (x) I_a, Qb = [[dt^5/20, dt^4/8, dt^3/6], [dt^4/8, dt^3/3, dt^2/2], [dt^3/6, dt^2/2, dt]]

(``Q`` is filterpy's ``Q_continuous_white_noise(dim=3, block_size=a, order_by_dim=False)``, the
same expressions; ``q`` the jerk's spectral density). The 3D smoother
(:mod:`tracking.smoother`, ``a = 3``) and the pixel gating filter of the association
(:mod:`tracking.associate`, ``a = 2``) both use it.
"""

from __future__ import annotations

import numpy as np


def transition_ca(dts: np.ndarray, *, axes: int = 3) -> tuple[np.ndarray, np.ndarray]:
    """``F(dt)`` and ``Q(dt)`` for ``q = 1`` for each step ``dt`` (s): (k, 3a, 3a) each."""
    dt = np.asarray(dts, dtype=np.float64).reshape(-1)
    one, zero = np.ones_like(dt), np.zeros_like(dt)
    f1 = np.array([[one, dt, dt * dt / 2], [zero, one, dt], [zero, zero, one]])
    qb = np.array([[dt**5 / 20.0, dt**4 / 8.0, dt**3 / 6.0],
                   [dt**4 / 8.0, dt**3 / 3.0, dt**2 / 2.0],
                   [dt**3 / 6.0, dt**2 / 2.0, dt]])
    eye = np.eye(axes)
    n = 3 * axes

    def kron_eye(b: np.ndarray) -> np.ndarray:  # (3, 3, k) -> (k, n, n): b[i, j] * delta_ab
        return np.ascontiguousarray((b.transpose(2, 0, 1)[:, :, None, :, None]
                                     * eye[None, None, :, None, :]).reshape(-1, n, n))

    return kron_eye(f1), kron_eye(qb)
