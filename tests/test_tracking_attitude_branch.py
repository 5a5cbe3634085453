"""A single camera's branch probability (``tracking.attitude._branch_weight``) is calibrated.

One camera sees a disc and its mirror across the line of sight alike; the tracker keeps the
branch nearer the lift direction with the probability ``_branch_weight`` gives it. Truth: flights
of the Hummel model (``dynamics.simulate_batch``) whose release attitudes are drawn from the
weight's own prior (angle of attack and roll about the lift direction each N(0, ``LIFT_SIGMA``),
``scripts/attitude_branch_calibration.py``'s ``throw_set(draw="prior")``), seen from the standard
single camera at 3 m. Over such throws the truth must be the chosen branch as often as the weight
says. No render: the branches are the true attitude and its exact mirror, as on rendered clips
(where the tracked branch is within ~1 deg of one of the two).
"""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np

from dynamics import simulate_batch
from synthetic_video import single_rig
from tracking.attitude import _branch_weight

_spec = importlib.util.spec_from_file_location(
    "attitude_branch_calibration",
    Path(__file__).resolve().parents[1] / "scripts" / "attitude_branch_calibration.py")
branch_calibration = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(branch_calibration)


def test_branch_weight_is_calibrated_over_throws_drawn_from_its_prior() -> None:
    """The chosen branch's probability ``p = max(w, 1 - w)`` against how often the truth is the
    chosen one (``w(truth) >= 0.5``), over 600 throws (0.6 s at 120 fps): the pooled difference
    within 3 of its standard errors, and where ``p > 0.8`` the truth chosen at least ``p - 0.05``
    of the time. Comparing over the whole clip (the flight's dynamics carry the disc 10-30 deg
    further from the lift direction than the prior, which is about the release) fails both:
    ``p`` 0.91-0.92 where the truth is chosen 0.78-0.80 of the time, pooled 4-7 standard errors
    overconfident."""
    throws = branch_calibration.throw_set(600, 0, draw="prior")
    t = np.arange(73) / 120.0
    res = simulate_batch(np.array([th.to_array() for th in throws]), t, coefficients="seed")
    centre = single_rig(height=3.0, resolution=(1280, 720)).cameras[0].center
    full = np.flatnonzero(res.ok & (res.n_valid == len(t)))
    assert len(full) > 450  # most throws fly the whole clip
    w = np.array([_branch_weight(t, s[:, 6:8], s[:, 3:6], s[:, :3] - centre)
                  for s in res.states[full]])
    p, chosen = np.maximum(w, 1.0 - w), (w >= 0.5).astype(float)
    # the flight's motion does decide: far from a coin (mean p 0.65 here)
    assert p.mean() > 0.6
    z = np.sum(chosen - p) / np.sqrt(np.sum(p * (1.0 - p)))
    assert abs(z) < 3.0, z
    sure = p > 0.8
    assert sure.sum() >= 30
    assert chosen[sure].mean() >= p[sure].mean() - 0.05, (chosen[sure].mean(), p[sure].mean())
