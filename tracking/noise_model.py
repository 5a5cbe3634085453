"""The tracker's noise model (:class:`NoiseModel`): white and correlated pixel errors per camera
axis, the process noise of the constant-acceleration motion, and the rig error.

Its maximum-likelihood fit is :mod:`tracking.noise_fit`; the filter that uses it,
:mod:`tracking.smoother`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class NoiseModel:
    """Measurement and process noise.

    ``sigma_px`` white pixel noise of the centre (px); ``q`` jerk spectral density (m^2/s^5);
    ``sigma_bias``, ``tau`` stationary std (px) and correlation time (s) of the correlated
    centre error; ``sigma_size`` white major-axis noise (px, single camera only);
    ``axis_scale`` the error scale of each image coordinate of each camera after camera 0's u
    (:meth:`scales`): cameras at other ranges, resolutions and viewing angles measure the centre
    to different accuracies, and along the ellipse's long axis (mostly u for a disc seen from
    the side) worse than across it (2-4x on rendered footage); empty: all 1.
    ``sigma_rig``, ``tau_rig`` stationary std (px, every camera and coordinate alike) and
    correlation time (s) of the rig error: where the cameras' calibration is off, each camera's
    image of the disc is displaced by an error that changes only as the disc crosses the image
    (a rotation, focal length or distortion error), carried as one more Gauss-Markov state per
    camera coordinate; 0: no rig error states (the filter's layout of a right rig).
    """

    sigma_px: float
    q: float
    sigma_bias: float = 0.0
    tau: float = 0.05
    sigma_size: float = float("nan")
    axis_scale: tuple[float, ...] = ()
    sigma_rig: float = 0.0
    tau_rig: float = float("inf")

    @property
    def has_rig(self) -> bool:
        """True if the filter carries rig error states (``sigma_rig`` > 0)."""
        return self.sigma_rig > 0.0

    def scales(self, n_cameras: int) -> np.ndarray:
        """Error scale per camera and centre coordinate, ``(u_0, v_0, u_1, v_1, ...)``
        (``2 n_cameras``,): camera c's white and correlated errors of coordinate a are
        ``scales[2 c + a]`` times ``sigma_px`` and ``sigma_bias``. ``u_0 = 1``; missing entries 1."""
        out = np.ones(2 * n_cameras)
        k = min(len(self.axis_scale), 2 * n_cameras - 1)
        out[1:1 + k] = self.axis_scale[:k]
        return out

    def detector_px(self, n_cameras: int = 1) -> np.ndarray:
        """Marginal std of the detector's error of each centre coordinate of each camera (white
        and correlated; :meth:`scales` order), px."""
        return float(np.hypot(self.sigma_px, self.sigma_bias)) * self.scales(n_cameras)

    def total_px(self, n_cameras: int = 1) -> np.ndarray:
        """Marginal std of each centre coordinate of each camera (:meth:`scales` order), px: the
        detector's (:meth:`detector_px`) and the rig error, in quadrature."""
        return np.hypot(self.detector_px(n_cameras), self.sigma_rig)

    def total_size(self) -> float:
        return float(self.sigma_size)

    def raw_correlation(self) -> dict[str, float]:
        """Temporal correlation of the raw 3D points' errors: ``{"fraction": f, "tau_s": tau}``.

        Every centre coordinate's error is white (``sigma_px``) plus the Gauss-Markov part
        (``sigma_bias``, ``tau``), both scaled alike per camera axis, and a raw point is their
        weighted least squares, so each component of its error (whitened by the raw covariance)
        has the correlation
        ``(1 - f) delta + f exp(-|dt| / tau)`` with ``f = sigma_bias^2 / (sigma_bias^2 + sigma_px^2)``
        (exact while the viewing geometry changes little over ``tau``; for two or more cameras:
        with one, the depth from the white size error does not share it). ``f`` is kept below
        ``1 - 1e-6`` (a sliver of white noise keeps the correlation matrix well conditioned).
        With a rig error (camera 0's u as the reference coordinate) its share joins ``f`` and
        ``tau`` is the time constant of the larger correlated share (one exponential stands for
        two; the rig error's is the slower, ``tau_rig``).
        """
        vw, vb, vr = self.sigma_px**2, self.sigma_bias**2, self.sigma_rig**2
        tau = self.tau_rig if vr > vb else self.tau
        return {"fraction": float(min((vb + vr) / (vw + vb + vr), 1.0 - 1e-6)), "tau_s": float(tau)}
