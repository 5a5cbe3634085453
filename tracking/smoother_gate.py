"""The smoother's chi-square gate (:class:`Gating`): which measurements a pass keeps, and where
the track ends.

A measurement time's innovation ``y`` (every camera stacked) passes if
``d^2 = y^T (S + GATE_FLOOR_PX^2 I)^-1 y`` is below the chi-square quantile of ``1 - GATE_P``;
else each camera's alone is tested. :data:`END_AFTER` fully rejected times in a row end the track.
A pass forward in time decides greedily, so where it ends the track the same filter runs backward
in time, and its kept set is taken if it follows the same flight further
(:meth:`Gating.backward_gate`).
"""

from __future__ import annotations

from dataclasses import replace
from typing import TYPE_CHECKING

import numpy as np
from scipy.stats import chi2

if TYPE_CHECKING:
    from .noise_model import NoiseModel
    from .smoother import TrackSmoother

GATE_P = 1e-4
GATE_FLOOR_PX = 0.1  # least tolerance of the gate per measured value, px (see TrackSmoother.gate)
END_AFTER = 8  # consecutive fully rejected measurement times that end the track
BACKWARD_AGREE = 0.5  # share of the forward pass's kept measurements a backward pass must keep


class Gating:
    """The gate of :class:`tracking.smoother.TrackSmoother` (a mixin: it uses the smoother's
    passes :meth:`run_fast`, :meth:`_innovation`, its ``groups``, ``cameras``, ``diameter``,
    ``use_size``, :meth:`_flatten` and ``_reversed`` (None until :meth:`time_reversed` builds it))."""

    def gate(self, noise: NoiseModel) -> list[list[bool]]:
        """Kept flags per observation of the gated pass (:meth:`run_fast`): forward, or backward
        in time where the forward pass ended the track and the backward one follows the same
        flight further (:meth:`backward_gate`).

        The gate tests ``d^2 = y^T (S + f^2 I)^-1 y`` with ``f = GATE_FLOOR_PX``: a measurement
        within ~4 ``f`` of the prediction is never an outlier. Without it the Gaussian model's
        tails decide at that scale, and detection errors are heavier-tailed than Gaussian (clean
        1080p renders: good measurements 5-6 sigma off): a forward filter that drops a camera's
        good measurements there drifts away from them and keeps dropping them (one clean 1080p
        seed: 62 of 144 dropped). A larger floor lets a partly occluded disc in (6-8 px off, after
        a gap, while the other camera's view is blocked: one of the 30 calibration clips needs
        ``f`` < 0.15 px; 0.05-0.1 px work on both). The filter itself runs with the model's
        noise: widening that instead did the same at ``f`` = 0.1.
        """
        return self.backward_gate(noise, self.run_fast(noise, gate=True)[3])

    def backward_gate(self, noise: NoiseModel, used: list[list[bool]]) -> list[list[bool]]:
        """The kept flags of the gated pass backward in time where it does better than the
        forward pass's ``used``; else ``used``.

        A gated forward pass decides greedily: a few biased measurements it accepts (a disc
        partly hidden, its centroid pulled off by pixels, while the other camera's view does
        not pin the state) can move the state so far that the next good ones fail the gate, and
        :data:`END_AFTER` rejections in a row then end the track as if the disc had stopped
        following the flight. Only then (``used`` ends the track, :meth:`ended_early`) the same
        gated filter runs backward in time, from a start of the last times (the time-reversed
        measurements, :meth:`time_reversed`: the constant-acceleration model with white jerk is the
        same model with time reversed). Its kept flags replace ``used`` if they keep more
        measurements and, of those ``used`` keeps, more than half (:data:`BACKWARD_AGREE`): the
        two passes follow one flight, which the forward pass lost. Where the detections after
        the end really are something else (another object, the disc at rest), the backward
        pass follows that and rejects the flight, and the forward pass's end stands.
        """
        if not self.ended_early(used):
            return used
        back = self.time_reversed().run_fast(noise, gate=True)[3][::-1]
        fwd = self._flatten(used)
        bwd = self._flatten(back)
        if bwd.sum() > fwd.sum() and (bwd & fwd).sum() > BACKWARD_AGREE * fwd.sum():
            return back
        return used

    @staticmethod
    def ended_early(used: list[list[bool]]) -> bool:
        """True if ``used`` (kept flags per observation) ends the track: its last
        :data:`END_AFTER` measurement times or more are all rejected after a kept one."""
        kept = [any(u) for u in used]
        if not any(kept):
            return False
        return kept[::-1].index(True) >= END_AFTER

    def time_reversed(self) -> TrackSmoother:
        """The smoother of the same measurements with time reversed (``t -> -t``, the groups in
        reverse order): its forward pass is this one's backward pass (its velocities negated)."""
        if self._reversed is None:
            groups = [[replace(o, t=-o.t) for o in g] for g in reversed(self.groups)]
            self._reversed = type(self)(self.cameras, groups, diameter=self.diameter,
                                        use_size=self.use_size)
        return self._reversed

    def _gate(self, x: np.ndarray, P: np.ndarray, k: int, white: np.ndarray) -> list[bool]:
        g = self.groups[k]

        def test(idx: list[int]) -> bool:
            y, S, _ = self._innovation(x, P, k, idx, white)
            if not np.all(np.isfinite(y)):
                return False
            Sg = S + GATE_FLOOR_PX**2 * np.eye(len(y))
            return float(y @ np.linalg.solve(Sg, y)) < chi2.ppf(1 - GATE_P, len(y))

        all_idx = list(range(len(g)))
        if test(all_idx):
            return [True] * len(g)
        return [test([i]) for i in all_idx] if len(g) > 1 else [False]
