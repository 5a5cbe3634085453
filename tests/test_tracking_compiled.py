"""The compiled forward pass used for noise estimation is the same filter as the reference one.

:meth:`TrackSmoother.run_fast` (numba, :mod:`tracking.fast_filter`) runs the passes of the
likelihood search (batched by :mod:`tracking.fast_batch`) and the one that feeds the RTS smoother;
:meth:`TrackSmoother.run` (numpy, the camera model's ``cv2.projectPoints``) is the readable
reference. On real footage (rendered, H.264 through PyAV, detected by the real front end) both
must give the same log-likelihood, filtered states, covariances (relative) and gate decisions,
to 1e-9. Likewise the compiled raw 3D points and rough-start points (:mod:`tracking.fast_points`)
against :func:`tracking.triangulate.refine_point`, and the found noise is a likelihood maximum.
"""

from __future__ import annotations

import numpy as np
import pytest

from dynamics import REFERENCE_THROW
from synthetic_video import render_throw, single_rig, stereo_rig
from tracking import Camera
from tracking.back_end import make_smoother
from tracking.fast_filter import camera_arrays, predict_major_points, project_points
from tracking.pipeline import detect_all, resolve_inputs
from tracking.smoother import NoiseModel
from tracking.triangulate import predict_major

TOL = 1e-9


def _smoother(tmp, rig, seed):
    render_throw(REFERENCE_THROW, rig, tmp, duration=0.3, noise=2.0, blur=True, seed=seed,
                 write_rrd=False)
    paths, rig = resolve_inputs([], tmp / "rig.json")
    meas, _ = detect_all(paths, rig)
    return make_smoother(meas, rig)[0]


@pytest.fixture(scope="module")
def mono_sm(tmp_path_factory):
    return _smoother(tmp_path_factory.mktemp("cmono") / "clip", single_rig(resolution=(640, 360)), 21)


@pytest.fixture(scope="module")
def stereo_sm(tmp_path_factory):
    return _smoother(tmp_path_factory.mktemp("cstereo") / "clip", stereo_rig(resolution=(640, 360)), 22)


def _assert_same(ref, fast):
    ll_r, X_r, P_r, used_r = ref
    ll_f, X_f, P_f, used_f = fast
    assert np.isfinite(ll_r)
    assert abs(ll_r - ll_f) <= TOL, (ll_r, ll_f)
    assert np.max(np.abs(X_r - X_f)) <= TOL
    # covariances: to 1e-9 of each step's largest entry (the diffuse prior's are ~400)
    scale = np.max(np.abs(P_r), axis=(1, 2))
    assert np.all(np.max(np.abs(P_r - P_f), axis=(1, 2)) <= TOL * scale)
    assert used_r == used_f


# the third scales the errors per camera and axis: v_0 0.4x u_0, camera 1's u 2.5x, v 1.2x (a
# single camera uses only v_0); the fourth adds rig error states (0.7 px, 0.15 s)
NOISES = [NoiseModel(0.3, 20.0, 0.2, 0.02, 1.0), NoiseModel(0.05, 5.0, 0.5, 0.1, 0.5),
          NoiseModel(0.2, 10.0, 0.15, 0.03, 0.8, (0.4, 2.5, 1.2)),
          NoiseModel(0.2, 10.0, 0.15, 0.03, 0.8, (0.4, 2.5, 1.2), sigma_rig=0.7, tau_rig=0.15)]


@pytest.mark.parametrize("noise", NOISES, ids=["noise-a", "noise-b", "noise-c-axis-scale",
                                               "noise-d-rig"])
@pytest.mark.parametrize("which", ["mono_sm", "stereo_sm"])
def test_compiled_pass_equals_reference(which, noise, request):
    sm = request.getfixturevalue(which)
    assert len(sm.groups) >= 30
    for kw in ({"gate": True}, {"gate": False}):
        _assert_same(sm.run(noise, **kw), sm.run_fast(noise, **kw))
    used = sm.run(noise, gate=True)[3]
    fast = sm.run_fast(noise, gate=False, fixed=used)
    _assert_same(sm.run(noise, gate=False, fixed=used), fast)
    # the likelihood-only variant of the search (no per-step posteriors stored): same number
    assert sm.run_fast(noise, gate=False, fixed=used, states=False)[0] == fast[0]


def test_compiled_gate_rejects_the_same_outliers(stereo_sm, tmp_path):
    """Measurements moved by 40 px are gated out identically (per camera, and to the track end)."""
    from tracking.smoother import TrackSmoother
    from tracking.triangulate import Observation

    moved = []
    for k, g in enumerate(stereo_sm.groups):
        moved.append([Observation(t=o.t, camera=o.camera, u=o.u + (40.0 if k % 7 == 3 and o.camera == 1
                                                                    else 0.0),
                                  v=o.v, major=o.major, direction=o.direction, frame=o.frame)
                      for o in g])
    sm = TrackSmoother(stereo_sm.cameras, moved, diameter=stereo_sm.diameter, use_size=False)
    noise = NOISES[0]
    ref, fast = sm.run(noise, gate=True), sm.run_fast(noise, gate=True)
    _assert_same(ref, fast)
    dropped = [(k, i) for k, u in enumerate(ref[3]) for i, kept in enumerate(u) if not kept]
    assert dropped and all(k % 7 == 3 for k, _ in dropped)


def test_compiled_projection_equals_camera_project():
    cam = Camera.look_at("d", position=(0.5, -8.0, 1.5), target=(0.0, 0.0, 1.0), hfov_deg=60.0)
    cam = cam.with_(dist=np.array([-0.12, 0.03, 1e-3, -5e-4, 2e-3]), K=cam.K + [[0, 0, 3.0], [0, 40, -2.0],
                                                                               [0, 0, 0]])
    rng = np.random.default_rng(0)
    X = rng.uniform([-3, -2, 0], [3, 4, 3], size=(200, 3))
    X[0] = cam.center - 2.0 * cam.R[2]  # behind the camera
    c = camera_arrays([cam])
    uv = project_points(0, X, c["R"], c["t"], c["intr"], c["dist"])
    ref = cam.project(X)
    assert np.array_equal(np.isnan(uv), np.isnan(ref)) and np.isnan(ref[0]).all()
    ok = ~np.isnan(ref[:, 0])
    assert np.max(np.abs(uv[ok] - ref[ok])) <= 1e-9 * np.max(np.abs(ref[ok]))
    for direction in [(1.0, 0.0), (0.6, 0.8), (float("nan"), float("nan"))]:
        m = predict_major_points(0, X[1:], direction[0], direction[1], 0.27, c["R"], c["t"],
                                 c["intr"], c["dist"], c["Rown"], c["centre"])
        m_ref = predict_major(cam, X[1:], direction, 0.27)
        assert np.max(np.abs(m - m_ref)) <= 1e-9 * np.max(m_ref)


# ---------------------------------------------------------------- noise search and raw points


@pytest.mark.parametrize("which", ["mono_sm", "stereo_sm"])
def test_batched_passes_equal_single_passes(which, request):
    """One call of fast_batch.forward_many gives each row's single-pass log-likelihood, exactly,
    and per-time terms that sum to it."""
    sm = request.getfixturevalue(which)
    used = sm.run_fast(NOISES[0], gate=True)[3]
    flat = sm._flatten(used)
    plain = [nz for nz in NOISES if not nz.has_rig]
    for batch in ([sm._pack(nz) for nz in plain] + [sm._pack(NOISES[0]) + 1e-6],
                  [sm._pack(NOISES[3]), sm._pack(NOISES[3]) + 1e-6]):  # with rig error states
        thetas = np.array(batch)
        ll, terms = sm._loglik_many(thetas, flat)
        for th, got, tk in zip(thetas, ll, terms, strict=True):
            want = sm.run_fast(sm._unpack(th), gate=False, fixed=used, states=False)[0]
            assert np.isfinite(want) and got == want
            assert abs(tk.sum() - want) <= 1e-9 * max(1.0, abs(want))
        # times without a kept measurement contribute nothing
        none = np.array([not any(u) for u in used])
        assert np.all(terms[:, none] == 0.0)


@pytest.mark.parametrize("which", ["mono_sm", "stereo_sm"])
def test_compiled_raw_points_equal_reference(which, request):
    """smooth()'s compiled raw points are refine_point's (numpy, Camera.project) to 1e-9."""
    sm = request.getfixturevalue(which)
    noise = NOISES[2]
    used = sm.run_fast(noise, gate=True)[3]
    res = sm.smooth(noise, used)
    ref = {k: sm.raw_point(k, res.used[k], noise, res.states[k, :3]) for k in range(len(sm.groups))}
    ref = {k: v for k, v in ref.items() if v is not None}
    assert len(ref) >= 20 and sorted(ref) == list(res.raw_group)
    for j, k in enumerate(res.raw_group):
        X, C = ref[k]
        assert np.max(np.abs(res.raw_positions[j] - X)) <= 1e-9
        # covariances from central-difference Jacobians (step 1e-4 m): rounding of ~1e-13 px
        # becomes ~1e-9 of the entries
        assert np.max(np.abs(res.raw_cov[j] - C)) <= 1e-7 * np.max(np.abs(C))


@pytest.mark.parametrize("which", ["mono_sm", "stereo_sm"])
def test_compiled_quick_points_equal_reference(which, request):
    sm = request.getfixturevalue(which)
    ts, ps = [], []
    for g in sm.groups:
        p = sm._quick_point(g, max_rms_px=3.0)
        if p is not None:
            ts.append(g[0].t)
            ps.append(p)
        if len(ts) >= 15:
            break
    got_t, got_p = sm._quick_points(max_rms_px=3.0, count=15, chunk=8)
    assert len(ts) == 15 and got_t == ts
    assert np.max(np.abs(np.asarray(got_p) - np.asarray(ps))) <= 1e-9


def test_transition_matrices_equal_filterpy():
    from filterpy.common import Q_continuous_white_noise

    from tracking.smoother import transition_ca

    dts = np.array([1 / 120, 1 / 30, 0.0137, 0.2])
    F, Q = transition_ca(dts)
    for k, dt in enumerate(dts):
        f1 = np.array([[1.0, dt, dt * dt / 2], [0.0, 1.0, dt], [0.0, 0.0, 1.0]])
        assert np.array_equal(F[k], np.kron(f1, np.eye(3)))
        assert np.array_equal(Q[k], Q_continuous_white_noise(dim=3, dt=dt, spectral_density=1.0,
                                                              block_size=3, order_by_dim=False))


@pytest.mark.parametrize("which", ["mono_sm", "stereo_sm"])
def test_noise_estimate_is_a_likelihood_maximum(which, request):
    """A tight Nelder-Mead polish from the estimate (the kept set held, tau within its bounds)
    gains < 0.05 in log-likelihood."""
    from scipy.optimize import minimize

    from tracking.noise_fit import tau_bounds

    sm = request.getfixturevalue(which)
    noise, used = sm.estimate_noise()
    flat = sm._flatten(used)
    th0 = sm._pack(noise)
    ll0 = sm.run_fast(noise, gate=False, fixed=used)[0]
    lo, hi = tau_bounds(sm)

    def nll(th):
        if not lo - 1e-9 <= th[3] <= hi + 1e-9:
            return 1e30
        return -sm._loglik_many(th[None], flat)[0][0]

    steps = 0.3 * np.eye(len(th0))
    if th0[3] > 0.5 * (lo + hi):
        steps[3, 3] = -0.3  # tau at (or near) its upper bound: step inwards
    simplex = np.vstack([th0, th0 + steps])
    res = minimize(nll, th0, method="Nelder-Mead",
                   options={"xatol": 1e-4, "fatol": 1e-5, "maxiter": 4000, "initial_simplex": simplex})
    assert np.isfinite(ll0)
    assert -res.fun - ll0 < 0.05, (ll0, -res.fun)
