"""A single camera's held imaging parameters (``tracking.attitude``, ``imaging_prior``).

One camera holds its blur and squash at a prior and counts each one-sigma effect as an error
common to the clip. Truth: the render's ``truth.csv`` attitude, and the render's own imaging
parameters fitted to its measured ellipses with that attitude
(``scripts/attitude_held_prior.py``). Held priors are set about them as the prior's sigma
says, so the clip-common error has the size the prior claims, not the near-zero one of a
render whose values sit near the prior's centre.
"""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest

from dynamics import REFERENCE_THROW
from synthetic_video import render_throw, single_rig
from tracking import estimate_attitude, track_attitude
from tracking.attitude import _two_point, _with_mirror
from tracking.attitude_filter import IMAGING_PRIOR

_spec = importlib.util.spec_from_file_location(
    "attitude_held_prior", Path(__file__).resolve().parents[1] / "scripts" / "attitude_held_prior.py")
held_prior = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(held_prior)


def test_held_parameters_common_term_is_the_two_points_second_moment() -> None:
    """A held parameter's effect one sigma either side becomes common directions whose second
    moment, across samples, is the two-point rule's ``(p p^T + m m^T) / 2`` (enumerated here);
    a linear response keeps its one-sigma change; an edge-on, one-sided response (the openness
    as the square root of a blur held at 0) lands near the Gaussian prior's exact moment."""
    rng = np.random.default_rng(3)
    a = rng.normal(size=(6, 2)) * 0.05                   # per-sample effect direction, rad
    angles = rng.uniform(-0.3, 0.3, (6, 2))
    rays = rng.normal(size=(6, 3)) + [0.0, 10.0, -3.0]   # lines of sight, m
    s = 0.3                                              # the blur's prior sigma, px^2

    def common(plus: np.ndarray, minus: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        _, cov, c = _with_mirror(angles, np.zeros((6, 2, 2)), _two_point(plus, minus), rays, 1.0)
        C = c.reshape(12, -1)                            # (sample, angle) x direction
        return cov, C @ C.T

    for plus, minus in ((a * np.sqrt(s), np.zeros_like(a)),          # one-sided: edge-on
                        (a * s, -a * s),                              # linear: open
                        (a * s, a * 0.3 * s)):                        # curved
        cov, second = common(plus, minus)
        p, m = plus.reshape(-1), minus.reshape(-1)
        truth = 0.5 * (np.outer(p, p) + np.outer(m, m))               # the two points, 1/2 each
        np.testing.assert_allclose(second, truth, rtol=1e-12, atol=1e-18)
        np.testing.assert_allclose(cov, [truth[2 * i:2 * i + 2, 2 * i:2 * i + 2] for i in range(6)],
                                   rtol=1e-12, atol=1e-18)
    # linear: the one-sigma change itself (the larger side's rule agrees there)
    _, second = common(a * s, -a * s)
    np.testing.assert_allclose(second, np.outer(a * s, a * s), rtol=1e-12, atol=1e-18)
    # one-sided, b ~ N(0, s^2): E[(a sqrt(max(b, 0)))^2] = a^2 s / sqrt(2 pi); the two points give
    # a^2 s / 2 (1.25x), the larger side alone a^2 s (2.5x)
    _, second = common(a * np.sqrt(s), np.zeros_like(a))
    ratio = np.trace(second) / (np.sum(a**2) * s / np.sqrt(2.0 * np.pi))
    assert 1.2 < ratio < 1.3, ratio


@pytest.fixture(scope="module")
def open_mono(tmp_path_factory):
    """The standard single camera raised to 7 m (the disc 16-25 deg open), 960x540, 0.4 s."""
    clip = tmp_path_factory.mktemp("att_held") / "clip"
    render_throw(REFERENCE_THROW, single_rig(resolution=(960, 540), height=7.0), clip,
                 duration=0.4, noise=2.0, blur=True, seed=5, write_rrd=False)
    inp = held_prior.clip_inputs(clip)
    return inp, held_prior.render_imaging(inp)


def test_bad_imaging_prior_is_refused() -> None:
    one = np.zeros(1)
    for bad in (((0.4, 0.0), (1.0, 0.05)), ((0.4, 0.4), (np.nan, 0.05)), (0.4, 1.0)):
        with pytest.raises(ValueError, match="imaging_prior"):
            estimate_attitude([], one, np.zeros((1, 3)), np.zeros((1, 3)), one.astype(int),
                              one.astype(int), np.zeros((1, 2)), one + 10, one + 5, one,
                              radius=0.1, imaging_prior=bad)


def test_held_imaging_errors_are_the_size_the_common_terms_say(open_mono):
    """Held priors centred on the render's own values plus a prior's worth of offsets (the four
    points +-sqrt(2) sigma along each parameter: their second moments are the prior's): each
    clip's mean raw error (against truth) over the common terms' sigma of that mean has an RMS
    near 1 over the four (0.6-1.3: the blur's effect is not linear far below its value, and a
    held blur far above it mixes in the other branch), and no sample is overconfident (pooled
    normalised RMS <= 1.4). Held at the prior's centre, the same clip's errors are well inside
    sigma (the renders' values are near the centre)."""
    inp, imaging = open_mono
    rig, sm, truth = inp["rig"], inp["sm"], inp["truth"]
    res = sm["result"]
    # the renderer's values are in the range the prior is for
    assert 0.0 < imaging[0] < 1.2 and 0.9 < imaging[1] < 1.1
    sd = np.array([IMAGING_PRIOR[0][1], IMAGING_PRIOR[1][1]])

    def mean_z(offset: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        c = imaging + offset * sd
        att = track_attitude(inp["meas"], list(rig.cameras), rig.names, res.t, res.states,
                             sm["groups"], res.used, radius=inp["radius"],
                             imaging_prior=((c[0], sd[0]), (c[1], sd[1])))
        assert att.common is not None and att.common.shape[2] >= 2   # blur and squash
        e = att.raw_angles - np.array([truth[round(float(x), 6)] for x in att.raw_t])
        cbar = att.common.mean(axis=0)                                  # (2, r): the mean's
        return e.mean(axis=0) / np.sqrt(np.sum(cbar**2, axis=1)), e / att.raw_sigma

    zmean, zall = zip(*(mean_z(d) for d in held_prior.QUADRATURE), strict=True)
    rms = np.sqrt(np.mean(np.array(zmean) ** 2, axis=0))
    rms_all = np.sqrt(np.mean(np.concatenate(zall) ** 2, axis=0))
    centred = np.abs(mean_z(np.array([0.4, 1.0]) / sd - imaging / sd)[0])
    print("clip-mean z RMS (phi, theta):", rms, "per sample:", rms_all, "at the prior:", centred)
    assert np.all((rms > 0.6) & (rms < 1.3)), rms
    assert np.all(rms_all <= 1.4), rms_all
    assert np.all(centred < 1.0), centred
