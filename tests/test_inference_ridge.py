"""The ridge straightening of footage mode (:mod:`inference.ridge`): an exact, volume-preserving
reparametrisation whose bend is the curvature of the posterior's profile."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np

from inference import RidgeTransform, ShearedPosterior, build_posterior, optimize, profile_ridge
from inference.fitting import starting_points
from inference.synthetic import synthetic_track


class Banana:
    """A toy posterior whose ridge x1 = b x0^2 + c x0 is curved, with a free third parameter."""

    def __init__(self, b: float, c: float) -> None:
        self.b, self.c = b, c
        self.priors = SimpleNamespace(low=np.full(3, -10.0), high=np.full(3, 10.0))

    def residuals(self, x):
        x = np.atleast_2d(x)
        r = np.column_stack([x[:, 0] / 1.0, (x[:, 1] - self.b * x[:, 0] ** 2 - self.c * x[:, 0]) / 0.01,
                             (x[:, 2] - 0.5 * x[:, 0]) / 0.1])
        return r, np.ones(len(x), dtype=bool)

    def __call__(self, x):
        r, _ = self.residuals(x)
        return -0.5 * np.sum(r * r, axis=1)


def test_profile_recovers_the_bend_and_the_shear_straightens_it():
    post = Banana(b=0.7, c=0.3)
    # the Laplace widths at the optimum (x1 is correlated with x0 through the slope c)
    sd = np.array([1.0, np.hypot(0.3, 0.01), np.hypot(0.5, 0.1)])
    ridge = profile_ridge(post, np.zeros(3), sd, 0)
    assert ridge is not None
    np.testing.assert_allclose(ridge.bend, [0.0, 0.7, 0.0], atol=1e-6)
    # in the sampler's coordinates the ridge is a straight line: the density along the line
    # y1 = c y0 is flat in the thin direction (the toy is exactly Gaussian there)
    sheared = ShearedPosterior(post, ridge)
    y0 = np.linspace(-3, 3, 13)
    y = np.column_stack([y0, 0.3 * y0, 0.5 * y0])
    np.testing.assert_allclose(sheared(y), -0.5 * y0**2, atol=1e-9)


def test_shear_is_an_exact_volume_preserving_inverse():
    rng = np.random.default_rng(0)
    ridge = RidgeTransform(index=2, centre=1.5, bend=np.array([0.3, -2.0, 0.0, 5.0]))
    x = rng.normal(size=(50, 4))
    np.testing.assert_allclose(ridge.from_sampler(ridge.to_sampler(x)), x, atol=1e-13)
    np.testing.assert_array_equal(ridge.to_sampler(x)[:, 2], x[:, 2])
    # unit Jacobian determinant (so the posterior density needs no correction)
    h = 1e-6
    for p in x[:5]:
        J = np.column_stack([(ridge.to_sampler(p + h * e) - ridge.to_sampler(p - h * e)) / (2 * h)
                             for e in np.eye(4)])
        assert abs(np.linalg.det(J) - 1.0) < 1e-8


def test_profile_gives_up_when_the_search_box_is_hit():
    post = Banana(b=0.7, c=0.3)
    assert profile_ridge(post, np.zeros(3), np.array([1.0, 0.01, 0.1]), 0) is None


def test_footage_posterior_is_bent_along_the_spin():
    """On the thesis track the profile over the spin moves the lateral parameters on a curve."""
    lp, _, _, centre = build_posterior(synthetic_track(seed=3, sigma=0.01))
    opt = optimize(lp, starting_points(lp, start=None, centre=centre))
    sd = np.sqrt(np.diag(opt.cov))
    k = lp.names.index("dgamma0")
    ridge = profile_ridge(lp, opt.x, sd, k)
    assert ridge is not None and ridge.bend[k] == 0.0
    # the bend over +-2 sigma of the spin, in units of each parameter's marginal width: far more
    # than the ridge's thickness (conditional widths are ~1 % of the marginal ones)
    shift = np.abs(ridge.bend) * (2 * sd[k]) ** 2 / sd
    assert shift[lp.names.index("vy0")] > 0.05 and shift[lp.names.index("phi0")] > 0.02, shift
