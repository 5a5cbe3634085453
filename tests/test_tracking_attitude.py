"""The disc's attitude from its ellipses (``tracking.attitude``), against independent truths.

Truths: the renderer's rim polygons (their area moments) for the shape model; the exact cones
of :func:`tracking.disc_centroid.circle_normals` for the mirror branch; the dense Gaussian of all
measurements stacked for the compiled filter's likelihood; and the render's ``truth.csv``
(``phi, theta`` per frame) for the tracked attitude.
"""

from __future__ import annotations

import csv
import dataclasses
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
from rrdcheck import assert_rrd_verifies

from dynamics import REFERENCE_THROW, Disc
from dynamics.recording import TRACK_SMOOTHED, disc_normal_path, disc_path, disc_rim_path, plot_path
from inference import TrackData
from synthetic_video import render_throw, single_rig, stereo_rig
from synthetic_video.disc_image import pixel_truth
from tracking import Track, track
from tracking.attitude import attitude_noise_warning, mirror_angles
from tracking.attitude_fast import forward
from tracking.attitude_filter import AttitudeFilter, AttitudeNoise
from tracking.attitude_shape import ShapeModel, disc_normal, measured_shape, normal_angles, shape_vector
from tracking.disc_centroid import circle_normals, ellipse_moments
from tracking.track_result import ATTITUDE_CSV, TRACK_HEADER

RADIUS = Disc().radius


def _states(rng: np.random.Generator, k: int, *, tilt: float = 0.4) -> np.ndarray:
    """k discs 5-14 m down the stereo rig's range, tilted up to ``tilt`` rad (phi, theta)."""
    s = np.zeros((k, 12))
    s[:, 0] = rng.uniform(1.0, 13.0, k)
    s[:, 1] = rng.uniform(-1.5, 0.5, k)
    s[:, 2] = rng.uniform(0.5, 2.0, k)
    s[:, 6:8] = rng.uniform(-tilt, tilt, (k, 2))
    return s


def _truth_angles(folder: Path, times: np.ndarray) -> np.ndarray:
    with (folder / "truth.csv").open(newline="") as fh:
        truth = {round(float(r["t"]), 6): (float(r["phi"]), float(r["theta"])) for r in csv.DictReader(fh)}
    return np.array([truth[round(float(t), 6)] for t in times])


# ---------------------------------------------------------------- geometry


def test_shape_model_matches_the_renderers_rim_polygons_open_and_edge_on() -> None:
    """The predicted shape vector equals the one of the renderer's rim polygon (its exact area
    moments), for open discs and for discs whose plane passes within 0.1 deg of the camera."""
    rng = np.random.default_rng(5)
    for cam in stereo_rig(resolution=(1280, 720)).cameras:
        s = _states(rng, 20)
        # edge-on: tilt the disc about the line of sight's perpendicular until its plane holds the camera
        for j in range(5):
            ray = s[j, 0:3] - cam.center
            n = np.cross(ray, [0.0, 0.0, 1.0])
            n = np.cross(n, ray)
            n /= np.linalg.norm(n)
            a = np.radians(0.02 * (j + 1))
            n = n * np.cos(a) + np.sin(a) * ray / np.linalg.norm(ray)
            s[j, 6], s[j, 7] = (float(v) for v in normal_angles(n))
        truth = pixel_truth(cam, s, 2 * RADIUS)
        T, tr = measured_shape(cam, np.column_stack([truth["u"], truth["v"]]), truth["major"],
                               truth["minor"], truth["angle"])
        w_poly = shape_vector(T, tr)
        model = ShapeModel([cam], np.zeros(len(s), int), s[:, 0:3], RADIUS)
        w = model.predict(s[:, 6:8], np.tile([0.0, 1.0], (len(s), 1)))
        np.testing.assert_allclose(w, w_poly, atol=3e-6)   # the 96-gon is exact to ~1e-6
        assert np.all(np.linalg.norm(w[:5], axis=1) > 1 - 1e-5)      # edge-on: nearly a segment
        # blur and squash change the shape as their closed-form derivatives say
        im = np.tile([0.3, 0.95], (len(s), 1))
        w0, _, dimg = model.jacobian(s[:, 6:8], im)
        for i, h in ((0, 1e-4), (1, 1e-5)):
            step = im.copy()
            step[:, i] += h
            np.testing.assert_allclose((model.predict(s[:, 6:8], step) - w0) / h, dimg[:, :, i],
                                       atol=1e-4)


def test_mirror_branch_is_the_cones_other_circle() -> None:
    """:func:`mirror_angles` of the true attitude is, to leading order in the disc's apparent size,
    the other candidate normal of its exact image cone; the normal and angles round-trip."""
    rng = np.random.default_rng(6)
    cam = single_rig(resolution=(1920, 1080))[0]
    s = _states(rng, 30)
    n = disc_normal(s[:, 6], s[:, 7])
    np.testing.assert_allclose(np.column_stack(normal_angles(n)), s[:, 6:8], atol=1e-12)
    truth = pixel_truth(cam, s, 2 * RADIUS)
    p = cam.normalised(np.column_stack([truth["u"], truth["v"]]))
    Fi = np.linalg.inv(cam.K)[:2, :2]
    M = Fi @ ellipse_moments(truth["major"], truth["minor"], truth["angle"]) @ Fi.T
    cand = circle_normals(p, M) @ cam.R                                   # (k, 2, 3) world
    other = np.where((np.abs(np.einsum("kad,kd->ka", cand, n)).argmax(1) == 0)[:, None], cand[:, 1],
                     cand[:, 0])
    m = disc_normal(*mirror_angles(s[:, 6:8], s[:, 0:3] - cam.center).T)
    err = np.degrees(np.arccos(np.clip(np.abs(np.einsum("kd,kd->k", m, other)), 0, 1)))
    assert err.max() < 1.0                      # apparent radius ~1 deg: the next order is ~r/Z
    sep = np.degrees(np.arccos(np.clip(np.abs(np.einsum("kd,kd->k", m, n)), 0, 1)))
    assert np.median(sep) > 10 * np.median(err)


def test_compiled_filter_likelihood_is_the_dense_gaussian() -> None:
    """The filter pass's log-likelihood equals the Gaussian log-density of all measurements
    stacked, with their joint covariance built from the state-space model directly."""
    rng = np.random.default_rng(7)
    K, C = 7, 2
    t = np.cumsum(rng.uniform(0.006, 0.012, K))
    k = np.repeat(np.arange(K), C)[1:]                                   # one time has one camera
    cam = np.tile(np.arange(C), K)[1:]
    J = len(k)
    scale = rng.uniform(0.7, 1.3, J)
    f = AttitudeFilter(t, k, cam, C, scale, rng.normal(0, 0.2, 6), np.tile([0.4, 1.0], (C, 1)),
                       free=True)
    basis = np.array([[[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]] for a in rng.uniform(0, 6, J)])
    f.set_linearisation(rng.normal(0, 0.05, (J, 2)), rng.normal(0, 1, (J, 2, 2)),
                        rng.normal(0, 0.02, (J, 2, 2)), basis)
    noise = AttitudeNoise(sigma=(0.01, 0.02), anisotropy=1.7, fraction=0.4, tau=0.015, q=50.0,
                          slow_fraction=0.3, slow_tau=0.12, slow_fraction_tangential=0.1)
    theta = f.pack(noise)
    ll = forward(theta, f.t, f.F6, f.Q6, f.gstart, f.use, f.camera, f.scale, f.z, f.H, f.basis,
                 f.x0, f._p0(), C, np.zeros(K), False, np.empty((1, 1)), np.empty((1, 1, 1)))
    # dense: x_0 ~ N(x0, P0); x_k = F_k x_{k-1} + w_k; z_j = H_j x_{k_j} + v_j (the blurs constant,
    # the imaging parameters constant; fast and slow correlated errors)
    n = f.n
    var = np.repeat(np.asarray(noise.sigma) ** 2, 2)
    var[1::2] *= noise.anisotropy**2
    fs = np.tile([noise.slow_fraction, noise.slow_fraction_tangential], C)   # radial, tangential
    var_e = var * (1 - fs) * noise.fraction
    var_s = var * fs
    ie, islow = np.arange(6, 6 + 2 * C), np.arange(6 + 2 * C, 6 + 4 * C)
    P0 = np.diag(f._p0())
    P0[ie, ie] = var_e
    P0[islow, islow] = var_s
    Fs, Qs = [], []
    for i in range(1, K):
        F, Q = np.eye(n), np.zeros((n, n))
        phi = np.exp(-(t[i] - t[i - 1]) / noise.tau)
        phis = np.exp(-(t[i] - t[i - 1]) / noise.slow_tau)
        F[:6, :6], Q[:6, :6] = f.F6[i - 1], noise.q * f.Q6[i - 1]
        F[ie, ie], F[islow, islow] = phi, phis
        Q[ie, ie], Q[islow, islow] = (1 - phi**2) * var_e, (1 - phis**2) * var_s
        Fs.append(F)
        Qs.append(Q)
    # stacked state (K n): mean and covariance
    A = np.zeros((K * n, K * n))   # x = A (x_0, w_1, ..., w_{K-1})
    for i in range(K):
        M = np.eye(n)
        for j in range(i, -1, -1):
            A[i * n:(i + 1) * n, j * n:(j + 1) * n] = M
            if j > 0:
                M = M @ Fs[j - 1]
    B = np.zeros((K * n, K * n))
    B[:n, :n] = P0
    for i in range(1, K):
        B[i * n:(i + 1) * n, i * n:(i + 1) * n] = Qs[i - 1]
    Sx = A @ B @ A.T
    mx = A[:, :n] @ f.x0
    Hs = np.zeros((2 * J, K * n))
    R = np.zeros((2 * J, 2 * J))
    for j in range(J):
        Hs[2 * j:2 * j + 2, k[j] * n:(k[j] + 1) * n] = f.H[j]
        v = ((1 - fs[:2]) * (1 - noise.fraction) * (noise.sigma[cam[j]] * scale[j]) ** 2
             * np.array([1, noise.anisotropy**2]))
        R[2 * j:2 * j + 2, 2 * j:2 * j + 2] = basis[j] @ np.diag(v) @ basis[j].T
    S = Hs @ Sx @ Hs.T + R
    r = f.z.reshape(-1) - Hs @ mx
    dense = -0.5 * (r @ np.linalg.solve(S, r) + np.linalg.slogdet(S)[1] + len(r) * np.log(2 * np.pi))
    assert ll == pytest.approx(dense, rel=1e-9, abs=1e-8)


def _shape_errors(rng: np.random.Generator, noise: AttitudeNoise, K: int, C: int) -> np.ndarray:
    """Shape errors (K, C, 2) (radial, tangential) at 120 Hz of ``C`` cameras drawn from the
    model's recursions: per camera and component ``sigma^2 diag(1, g^2)`` split into white, fast
    and slow Gauss-Markov parts."""
    var = (np.array(noise.sigma)[:, None] * np.array([1.0, noise.anisotropy])) ** 2     # (C, 2)
    fs = noise.slow_shares()                                                         # (2,)
    shares = {"white": (1 - fs) * (1 - noise.fraction), "fast": (1 - fs) * noise.fraction, "slow": fs}
    err = np.sqrt(shares["white"] * var) * rng.standard_normal((K, C, 2))
    for name, tau in (("fast", noise.tau), ("slow", noise.slow_tau)):
        phi = np.exp(-1 / 120.0 / tau)
        e = np.zeros((K, C, 2))
        e[0] = rng.standard_normal((C, 2))
        for i in range(1, K):
            e[i] = phi * e[i - 1] + np.sqrt(1 - phi**2) * rng.standard_normal((C, 2))
        err += np.sqrt(shares[name] * var) * e
    return err


def test_noise_search_recovers_the_slow_shape_error() -> None:
    """Shapes of a still disc from two cameras with white, fast (12 ms) and slow (0.2 s)
    Gauss-Markov errors drawn from their recursions, the slow share 0.4 of the radial component
    and 0.05 of the tangential one: the innovation-likelihood search finds both slow shares and
    the time constant, and the fast ones."""
    rng = np.random.default_rng(11)
    C, K = 2, 480
    t = np.arange(K) / 120.0
    k, cam = np.repeat(np.arange(K), C), np.tile(np.arange(C), K)
    J = len(k)
    truth = AttitudeNoise(sigma=(0.01, 0.015), anisotropy=1.5, fraction=0.5, tau=0.012, q=1e-6,
                          slow_fraction=0.4, slow_tau=0.2, slow_fraction_tangential=0.05)
    f = AttitudeFilter(t, k, cam, C, np.ones(J), np.zeros(6), np.tile([0.4, 1.0], (C, 1)), free=False)
    basis = np.array([[[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]] for a in rng.uniform(0, 6, J)])
    H = rng.normal(0, 1, (J, 2, 2))
    z = np.einsum("jab,jb->ja", basis, _shape_errors(rng, truth, K, C)[k, cam])  # still disc at 0
    f.set_linearisation(z, H, np.zeros((J, 2, 2)), basis)
    est, _ = f.estimate_noise(AttitudeNoise(sigma=(0.02, 0.02), anisotropy=1.0, fraction=0.3,
                                            tau=0.02, q=100.0))
    assert 0.12 < est.slow_tau < 0.33, est
    assert abs(est.slow_fraction - truth.slow_fraction) < 0.15, est
    assert est.slow_fraction_tangential < 0.15, est
    assert abs(est.fraction - truth.fraction) < 0.15 and 0.006 < est.tau < 0.025, est
    np.testing.assert_allclose(est.sigma, truth.sigma, rtol=0.15)
    assert est.anisotropy == pytest.approx(truth.anisotropy, rel=0.1)
    # inside its range nothing is named; the slow time constant at its edge is, in the warning too
    assert f.at_bounds(est) == []
    edge = f.at_bounds(dataclasses.replace(est, slow_tau=0.5))
    assert [(b["parameter"], b["side"]) for b in edge] == [("slow_tau_s", "upper")]
    assert "slow_tau_s 0.5 at its upper bound" in attitude_noise_warning(edge)["message"]
    # on a clip shorter than the range the cap is the clip's span: an error constant over the
    # clip, not named; its lower edge still follows the range
    short = AttitudeFilter(t[:48], k[:96], cam[:96], C, np.ones(96), np.zeros(6),
                           np.tile([0.4, 1.0], (C, 1)), free=False)
    span = float(t[47] - t[0])
    assert short.at_bounds(dataclasses.replace(est, slow_tau=span)) == []
    assert [(b["parameter"], b["side"]) for b in short.at_bounds(
        dataclasses.replace(est, sigma=(1.0, 0.015), slow_tau=span))] == [("sigma_shape[0]", "upper")]


def test_smoothed_sigma_is_honest_under_the_noise_model() -> None:
    """Shapes of a still disc (attitude 0) from two steady views, roll moving them radially and
    pitch tangentially, the radial error mostly slow and the tangential one white and fast, 40
    draws: smoothed with the true noise, the attitude's normalised errors have an RMS of 1 in
    both angles. Smoothed as if the slow share were the
    same for both components (their mean) roll's sigma is too narrow and pitch's too wide;
    without the slow error roll's is too narrow."""
    rng = np.random.default_rng(3)
    C, K, R = 2, 72, 40
    t = np.arange(K) / 120.0
    k, cam = np.repeat(np.arange(K), C), np.tile(np.arange(C), K)
    J = len(k)
    truth = AttitudeNoise(sigma=(0.006, 0.008), anisotropy=1.2, fraction=0.5, tau=0.01, q=1e-6,
                          slow_fraction=0.7, slow_tau=0.3, slow_fraction_tangential=0.0)
    shared = dataclasses.replace(truth, slow_fraction=0.35, slow_fraction_tangential=0.35)
    absent = dataclasses.replace(truth, slow_fraction=0.0)
    f = AttitudeFilter(t, k, cam, C, np.ones(J), np.zeros(6), np.tile([0.4, 1.0], (C, 1)), free=False)
    z = {"truth": [], "shared": [], "absent": []}
    for _ in range(R):
        # a steady view per camera: roll moves the shape radially (how open), pitch tangentially
        views = np.array([[[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]] for a in rng.uniform(0, 6, C)])
        basis = views[cam]
        H = basis * rng.uniform(0.5, 1.5, (C, 2))[cam][:, None, :]     # columns: d w / d(phi, theta)
        f.set_linearisation(np.einsum("jab,jb->ja", basis, _shape_errors(rng, truth, K, C)[k, cam]),
                            H, np.zeros((J, 2, 2)), basis)
        for name, noise in (("truth", truth), ("shared", shared), ("absent", absent)):
            xs, Ps, _ = f.smooth(noise)
            z[name].append(xs[:, :2] / np.sqrt(np.einsum("kii->ki", Ps[:, :2, :2])))
    rms = {n: np.sqrt(np.mean(np.concatenate(v) ** 2, axis=0)) for n, v in z.items()}
    print("smoothed z RMS (phi, theta):", rms)
    assert np.all((rms["truth"] > 0.8) & (rms["truth"] < 1.2)), rms
    assert rms["shared"][0] > 1.1 and rms["shared"][1] < 0.7, rms    # roll narrow, pitch wide
    assert rms["absent"][0] > 1.5, rms


# ---------------------------------------------------------------- rendered footage


@pytest.fixture(scope="module")
def open_stereo(tmp_path_factory):
    """The stereo rig raised to 12 m (both cameras see the disc 22-54 deg open), 1080p, 120 fps,
    0.4 s with sensor noise and blur; tracked into a folder (files and recording)."""
    tmp = tmp_path_factory.mktemp("att_open")
    clip = tmp / "clip"
    render_throw(REFERENCE_THROW, stereo_rig(height=12.0), clip, duration=0.4, noise=2.0, blur=True,
                 seed=3, write_rrd=False)
    out = tmp / "track"
    return clip, out, track(rig=clip / "rig.json", out=out)


@pytest.fixture(scope="module")
def edge_on_mono(tmp_path_factory):
    """The standard single camera (3 m up: the disc is 1-5 deg open to it), 960x540, 0.5 s."""
    tmp = tmp_path_factory.mktemp("att_mono")
    clip = tmp / "clip"
    render_throw(REFERENCE_THROW, single_rig(resolution=(960, 540)), clip, duration=0.5, noise=2.0,
                 blur=True, seed=4, write_rrd=False)
    return clip, track(rig=clip / "rig.json", recording=False)


def test_open_stereo_attitude_is_accurate_and_honest(open_stereo):
    """Seen 20-54 deg open by two 1080p cameras: RMS error of phi and theta well under 2 deg, and
    the raw attitudes' normalised errors have a std in [0.7, 1.4] (the smoothed ones, correlated
    in time, are not overconfident)."""
    clip, _, tr = open_stereo
    e = tr.attitude - _truth_angles(clip, tr.t)
    er = tr.raw_attitude - _truth_angles(clip, tr.raw_attitude_t)
    print("open stereo: RMS deg", np.degrees(np.sqrt(np.mean(e**2, 0))),
          "raw", np.degrees(np.sqrt(np.mean(er**2, 0))), "raw z std", (er / tr.raw_attitude_sigma).std(0))
    assert len(tr.raw_attitude_t) >= 0.95 * len(tr.t)
    assert np.all(np.degrees(np.sqrt(np.mean(e**2, 0))) <= 1.0)
    assert np.all(np.degrees(np.sqrt(np.mean(er**2, 0))) <= 2.0)
    assert 0.7 <= float(np.std(er / tr.raw_attitude_sigma)) <= 1.4
    assert float(np.sqrt(np.mean((e / tr.attitude_sigma) ** 2))) <= 2.0
    # both cameras' imaging parameters are estimated (two cameras), within the rendered range
    assert not tr.summary["attitude"]["held_imaging"] and tr.raw_attitude_common is None
    assert tr.summary["attitude"]["branch_weight"] is None  # two cameras: no mirror branch
    for v in tr.summary["attitude"]["imaging"].values():
        assert 0.0 < v["blur_px2"] < 1.0 and 0.85 < v["squash"] < 1.1


def test_edge_on_single_camera_gives_a_wide_sigma_not_a_wrong_angle(edge_on_mono):
    """One camera seeing the disc nearly edge-on cannot tell how far, or to which side, it leans:
    the attitude's sigma is wide there and the truth stays inside it."""
    clip, tr = edge_on_mono
    e = tr.attitude - _truth_angles(clip, tr.t)
    er = tr.raw_attitude - _truth_angles(clip, tr.raw_attitude_t)
    z, zr = e / tr.attitude_sigma, er / tr.raw_attitude_sigma
    print("edge-on mono: RMS deg", np.degrees(np.sqrt(np.mean(e**2, 0))), "sigma deg",
          np.degrees(np.median(tr.attitude_sigma, 0)), "max |z|", np.abs(z).max(), np.abs(zr).max())
    assert np.degrees(np.median(tr.attitude_sigma[:, 0])) >= 1.0           # wide
    assert np.mean(np.abs(z) < 3) >= 0.99 and np.mean(np.abs(zr) < 3) >= 0.99
    assert tr.summary["attitude"]["held_imaging"]
    # edge-on the two branches nearly coincide, so the flight's motion hardly prefers either:
    # both are kept, mixed
    print("branch weight", tr.summary["attitude"]["branch_weight"])
    assert 0.3 < tr.summary["attitude"]["branch_weight"] < 0.7
    common = tr.raw_attitude_common
    assert common is not None and common.shape[:2] == (len(tr.raw_attitude_t), 2)


def test_attitude_files_read_back(open_stereo):
    """track.csv holds the smoothed attitude, attitude.csv the raw one with its full covariance;
    both read back through Track.from_csv and TrackData.from_csv."""
    _, out, tr = open_stereo
    with (out / "track.csv").open() as fh:
        assert tuple(fh.readline().strip().split(",")) == TRACK_HEADER
    back = Track.from_csv(out / "track.csv", out / "measurements.csv")
    np.testing.assert_allclose(back.attitude, tr.attitude, rtol=1e-7, atol=1e-9)
    np.testing.assert_allclose(back.attitude_sigma, tr.attitude_sigma, rtol=1e-7)
    np.testing.assert_allclose(back.raw_attitude, tr.raw_attitude, rtol=1e-7, atol=1e-9)
    np.testing.assert_allclose(back.raw_attitude_cov, tr.raw_attitude_cov, rtol=1e-6, atol=1e-14)
    assert back.raw_attitude_correlation["tau_s"] == pytest.approx(tr.raw_attitude_correlation["tau_s"])
    assert (out / ATTITUDE_CSV).is_file()
    data = TrackData.from_csv(out / "track.csv", out / "measurements.csv")
    assert data.raw_attitude is not None and len(data.raw_attitude) == len(tr.raw_attitude_t)
    assert data.raw_attitude.correlation.fraction == pytest.approx(tr.raw_attitude_correlation["fraction"])


def test_recording_shows_the_disc_and_its_normal(open_stereo):
    _, out, _ = open_stereo
    rerun = shutil.which("rerun")
    assert rerun is not None
    assert_rrd_verifies(out / "track.rrd")
    printed = subprocess.run([rerun, "rrd", "print", str(out / "track.rrd")], capture_output=True,
                             text=True, timeout=120).stdout
    for entity in (disc_path(TRACK_SMOOTHED), disc_rim_path(TRACK_SMOOTHED),
                   disc_normal_path(TRACK_SMOOTHED), plot_path("attitude", "phi_deg"),
                   plot_path("attitude", "sigma_theta_deg")):
        assert entity in printed, entity
    assert "Arrows3D" in printed and "Transform3D" in printed
