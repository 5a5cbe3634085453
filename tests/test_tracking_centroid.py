"""The perspective shift of the disc image's centroid (``tracking.disc_centroid``).

Independent truths: the exact conic of a projected circle, the renderer's rim polygons (their
area moments), and a two-colour disc whose rim band is under-weighted the way the detector's
coverage normalisation does it.
"""

from __future__ import annotations

import numpy as np
import pytest

from dynamics import Disc
from synthetic_video import single_rig, stereo_rig
from synthetic_video.disc_image import RIM_FRACTION, disc_axes, polygon_ellipse, rim_points
from tracking.disc_centroid import (
    centroid_offset,
    circle_normals,
    ellipse_moments,
    leading_offset,
    perspective_offsets,
)

RADIUS = 0.5 * Disc().diameter


def _discs(rng: np.random.Generator, k: int) -> np.ndarray:
    """States of k tilted discs 2-12 m down the stereo rig's range."""
    s = np.zeros((k, 12))
    s[:, 0] = rng.uniform(2.0, 12.0, k)
    s[:, 1] = rng.uniform(-1.0, 1.0, k)
    s[:, 2] = rng.uniform(0.8, 2.0, k)
    s[:, 6:8] = rng.normal(0.0, 0.3, (k, 2))       # phi, theta
    return s


def _normal(state: np.ndarray) -> np.ndarray:
    e1, e2, _ = disc_axes(state[None])
    return np.cross(e1[0], e2[0])


def _polygon(cam, state: np.ndarray, fraction: float = 1.0):
    """Centroid (2,), moments (2, 2) px^2 and area px^2 of the rendered rim polygon."""
    ruv = cam.project(rim_points(state[None], 2 * RADIUS, fraction=fraction).reshape(-1, 3))
    major, minor, angle, centroid = polygon_ellipse(ruv.reshape(1, -1, 2))
    return centroid[0], ellipse_moments(major, minor, angle)[0], np.pi * major[0] * minor[0] / 4


def _normalised(cam, uv: np.ndarray, M: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Normalised image centre (1, 2) and moments (1, 2, 2) of a pixel ellipse."""
    Fi = np.linalg.inv(cam.K)[:2, :2]
    return cam.normalised(uv[None]), (Fi @ M @ Fi.T)[None]


def test_circle_normals_contain_the_true_normal() -> None:
    rng = np.random.default_rng(3)
    for cam in stereo_rig(resolution=(1280, 720)).cameras:
        for state in _discs(rng, 10):
            centre, M, _ = _polygon(cam, state)
            p, Mn = _normalised(cam, centre, M)
            n_true = cam.R @ _normal(state)
            cands = circle_normals(p, Mn)[0]
            np.testing.assert_allclose(np.linalg.norm(cands, axis=1), 1.0, atol=1e-12)
            assert np.max(np.abs(cands @ n_true)) > 1 - 1e-5


def test_leading_order_shift_matches_the_exact_conic_and_the_polygon() -> None:
    rng = np.random.default_rng(4)
    shifts = []
    for cam in stereo_rig(resolution=(1280, 720)).cameras:
        for state in _discs(rng, 10):
            n = _normal(state)
            exact = centroid_offset(cam, state[0:3], n, RADIUS)[0]
            centre, M, _ = _polygon(cam, state)
            poly = centre - cam.project(state[None, 0:3])[0]
            np.testing.assert_allclose(exact, poly, atol=2e-3 * np.linalg.norm(poly) + 1e-4)
            p, Mn = _normalised(cam, centre, M)
            lead = leading_offset(cam, p, Mn, (cam.R @ n)[None])[0]
            # the next order is ~ r / Z smaller (a few per cent at 2 m)
            np.testing.assert_allclose(lead, exact, atol=0.03 * np.linalg.norm(exact) + 2e-4)
            # n and -n are the same disc
            np.testing.assert_allclose(leading_offset(cam, p, Mn, -(cam.R @ n)[None])[0], lead)
            shifts.append(np.linalg.norm(exact))
    assert 0.01 < min(shifts) and max(shifts) < 0.5    # a real bias: hundredths of a pixel


@pytest.mark.parametrize("rim_weight", [0.0, 0.3, 1.0])
def test_shift_follows_the_measured_moments_of_a_weighted_disc(rim_weight: float) -> None:
    """Body weighted 1, rim band ``rim_weight``: the centroid shift and the measured moments
    shrink alike, so the formula on the measured moments gives the weighted disc's shift."""
    rng = np.random.default_rng(5)
    for cam in stereo_rig(resolution=(1280, 720)).cameras:
        for state in _discs(rng, 6):
            co, Mo, Ao = _polygon(cam, state)
            cb, Mb, Ab = _polygon(cam, state, RIM_FRACTION)
            wo, wb = rim_weight * Ao, (1 - rim_weight) * Ab          # outer disc + body disc
            c = (wo * co + wb * cb) / (wo + wb)
            M = sum(w * (Mi + np.outer(ci - c, ci - c)) for w, Mi, ci in
                    ((wo, Mo, co), (wb, Mb, cb))) / (wo + wb)
            shift = c - cam.project(state[None, 0:3])[0]
            p, Mn = _normalised(cam, c, M)
            lead = leading_offset(cam, p, Mn, (cam.R @ _normal(state))[None])[0]
            np.testing.assert_allclose(lead, shift, atol=0.03 * np.linalg.norm(shift) + 2e-4)


def _measurements(cams, states):
    uv, shape, exact = [], [], []
    for cam in cams:
        for state in states:
            ruv = cam.project(rim_points(state[None], 2 * RADIUS).reshape(-1, 3)).reshape(1, -1, 2)
            major, minor, angle, centroid = polygon_ellipse(ruv)
            uv.append(centroid[0])
            shape.append([major[0], minor[0], angle[0]])
            exact.append(centroid_offset(cam, state[0:3], _normal(state), RADIUS)[0])
    return np.array(uv), np.array(shape), np.array(exact)


def test_perspective_offsets_choose_the_normal_two_cameras_agree_on() -> None:
    rng = np.random.default_rng(6)
    cams = list(stereo_rig(resolution=(1280, 720)).cameras)
    states = _discs(rng, 8)
    uv, shape, exact = _measurements(cams, states)
    cam = np.repeat(np.arange(2), len(states))
    t = np.tile(np.arange(len(states)) / 120.0, 2)
    got = perspective_offsets(cams, cam, t, uv, *shape.T)
    np.testing.assert_allclose(got, exact, atol=0.03 * np.abs(exact).max() + 2e-4)
    # the other candidate would be wrong: the choice matters
    alone = np.array([perspective_offsets([cams[c]], np.zeros(1, int), np.zeros(1), uv[i:i + 1],
                                          *shape[i:i + 1].T)[0] for i, c in enumerate(cam)])
    assert np.max(np.abs(alone - exact)) > 10 * np.max(np.abs(got - exact))


def test_single_camera_takes_the_normal_nearer_vertical_and_unknown_shapes_are_not_shifted() -> None:
    rng = np.random.default_rng(7)
    cams = list(single_rig().cameras)
    states = _discs(rng, 8)
    states[:, 6:8] = rng.normal(0.0, 0.05, (8, 2))     # near level: the vertical candidate is true
    uv, shape, exact = _measurements(cams, states)
    got = perspective_offsets(cams, np.zeros(8, int), np.arange(8.0), uv, *shape.T)
    np.testing.assert_allclose(got, exact, atol=0.03 * np.abs(exact).max() + 2e-4)
    shape[2] = np.nan                                   # external detection: u, v only
    shape[5, 1] = 0.0                                   # degenerate (edge-on) ellipse
    got = perspective_offsets(cams, np.zeros(8, int), np.arange(8.0), uv, *shape.T)
    assert np.all(got[[2, 5]] == 0.0) and np.all(np.abs(got[[0, 1, 3, 4, 6, 7]]) > 0)
