"""camera-sweep grid, seeds, direct-mode data and bad input (no fits: fast)."""

import json

import numpy as np
import pytest

from dynamics import REFERENCE_THROW, simulate
from synthetic_video.sweep import (
    SweepConfig,
    build_config,
    camera_times,
    direct_observation,
    expand,
    load_sweep_file,
    parse_targets,
    run_seed,
)
from synthetic_video.sweep.cli import main


def test_grid_size_and_seeds_depend_on_grid_values_not_on_the_rest_of_the_grid():
    small = SweepConfig(fps=(100.0, 30.0), sigma_cm=(5.0,), replicas=2)
    big = SweepConfig(fps=(300.0, 100.0, 60.0, 30.0), sigma_cm=(2.0, 5.0), replicas=3)
    s, b = expand(small), expand(big)
    assert len(s) == 2 * 1 * 2 and len(b) == 4 * 2 * 3
    assert len({x.seed for x in b}) == len(b)  # every run its own seed
    seeds_big = {x.run_id: x.seed for x in b}
    for x in s:  # the same run in a bigger grid draws the same seed
        assert seeds_big[x.run_id] == x.seed
    other = expand(SweepConfig(fps=(100.0, 30.0), sigma_cm=(5.0,), replicas=2, seed=1))
    assert all(a.seed != c.seed for a, c in zip(s, other, strict=True))
    assert run_seed(0, "fps=100|sigma=5cm", 0) == s[0].seed


def test_camera_timestamps_are_k_over_fps_not_a_decimated_path():
    t = camera_times(7.0, 3.0)  # 7 fps does not divide 300 fps: not a subset of a 300 Hz path
    assert t.shape == (22,)
    np.testing.assert_allclose(t, np.arange(22) / 7.0, rtol=0, atol=0)
    fine = camera_times(300.0, 3.0)
    assert not np.all(np.isin(np.round(t, 12), np.round(fine, 12)))


def test_direct_observation_samples_the_flight_at_the_camera_times_with_the_stated_noise():
    cfg = SweepConfig(fps=(300.0,), sigma_cm=(5.0,))
    obs = direct_observation(cfg, fps=300.0, sigma_cm=5.0, rng=np.random.default_rng(3))
    ref = simulate(REFERENCE_THROW, np.arange(0, 901) / 300.0, method="reference")
    # only frames with the disc in the air: the reference throw lands at ~2.16 s
    assert 2.15 < ref.landing_time < 2.18
    assert obs.n_frames == len(ref) == int(np.floor(ref.landing_time * 300)) + 1
    np.testing.assert_allclose(obs.truth, ref.positions, atol=1e-6)  # compiled vs scipy DOP853
    resid = obs.positions - obs.truth
    assert abs(resid.std() / 0.05 - 1) < 0.08  # 1950 draws: 8 % is > 4 standard errors
    assert abs(resid.mean()) < 4 * 0.05 / np.sqrt(resid.size)
    assert np.all(obs.sigma == 0.05)


def test_settings_round_trip_through_sweep_json_form():
    from synthetic_video.sweep import CameraSetup
    from synthetic_video.sweep.grid import config_from_json

    video = SweepConfig(mode="video", fps=(60.0, 30.0), sigma_cm=(), replicas=2,
                        setups=(CameraSetup(rig="single", resolution=(1280, 720), exposure=0.001),
                                CameraSetup(rig="stereo", sensor_noise=4.0)))
    for cfg in (SweepConfig(), video):
        assert config_from_json(json.loads(json.dumps(cfg.to_json()))) == cfg
    assert [s.name for s in video.setups] == ["single_1280x720_exp0.001", "stereo_noise4"]


def test_targets_default_and_override():
    t = parse_targets(["CL0=0.02", "PD0=0.1"], ("CL0", "CLa", "CD0"))  # seed spelling accepted
    assert t == {"CL0": 0.02, "CLa": 0.05, "CD0": 0.1}
    with pytest.raises(ValueError, match="not a free parameter"):
        parse_targets(["CDa=0.1"], ("CL0",))


def test_sweep_file_toml_and_json(tmp_path):
    toml = tmp_path / "s.toml"
    toml.write_text('fps = [60, 30]\nsigma_cm = [1, 5]\nreplicas = 2\nfree = ["CL0"]\n'
                    '[target]\nCL0 = 0.1\n[throw]\nvx = 12.0\n')
    cfg, targets = build_config(load_sweep_file(toml))
    assert cfg.fps == (60.0, 30.0) and cfg.sigma_cm == (1.0, 5.0) and cfg.replicas == 2
    assert targets == {"CL0": 0.1} and cfg.throw["vx"] == 12.0 and cfg.throw["z"] == 1.0
    js = tmp_path / "s.json"
    js.write_text(json.dumps({"fps": [10], "frames_per_second": 3}))
    with pytest.raises(ValueError, match="unknown key.*frames_per_second"):
        load_sweep_file(js)


@pytest.mark.parametrize("argv, needle", [
    (["--fps"], "expected at least one argument"),
    (["--fps", "30", "-5"], "fps must be finite and > 0"),
    (["--fps", "0"], "fps must be finite and > 0"),
    (["--sigma-cm", "-1"], "sigma_cm must be finite and > 0"),
    (["--free", ""], "no free parameters"),
    (["--free", "CL0,Cxx"], "unknown coefficient"),
    (["--rig", "stereo"], "apply to mode video only"),
    (["--mode", "video", "--sigma-cm", "5"], "--sigma-cm applies to --mode direct only"),
    (["--fps", "30", "30"], "fps values repeat"),
    (["--replicas", "0"], "replicas must be an integer >= 1"),
    (["--target", "CL0"], "must look like P=V"),
    (["--walkers", "4"], "walkers must be an integer >= 2 x 4"),
    (["--throw", "/nonexistent/throw.json"], "does not exist"),
])
def test_bad_input_is_one_error_line_and_exit_2(argv, needle, tmp_path, capsys):
    code = main([*argv, "--out", str(tmp_path / "o"), "--no-progress"])
    err = capsys.readouterr().err.strip()
    assert code == 2
    assert err.startswith("error: ") and needle in err and "\n" not in err and "Traceback" not in err
    assert not (tmp_path / "o").exists()


def test_throw_file_json_and_csv(tmp_path):
    from synthetic_video.sweep.cli import build_parser, settings_from_args

    js = tmp_path / "t.json"
    js.write_text(json.dumps({**REFERENCE_THROW.as_dict(), "z": 1.2, "vx": 12.0, "theta": -0.2,
                              "dgamma": 40.0}))
    cfg, _ = build_config(settings_from_args(build_parser().parse_args(["--throw", str(js)])))
    got = [cfg.throw[k] for k in ("z", "vx", "theta", "dgamma", "vy")]
    assert got == [1.2, 12.0, -0.2, 40.0, 0.0]
    traj = simulate(REFERENCE_THROW, [0.0, 0.5])
    traj.to_csv(tmp_path / "t.csv")
    cfg, _ = build_config(settings_from_args(build_parser().parse_args(["--throw", str(tmp_path / "t.csv")])))
    assert cfg.throw == pytest.approx(REFERENCE_THROW.as_dict())
    bad = tmp_path / "b.json"
    bad.write_text(json.dumps({"speed": 3}))
    with pytest.raises(ValueError, match="missing field"):
        settings_from_args(build_parser().parse_args(["--throw", str(bad)]))


def test_unknown_sweep_file_key_and_different_sweep_in_out_dir(tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text("fps = [30]\ncolour = 'red'\n")
    assert main(["--config", str(bad), "--out", str(tmp_path / "a")]) == 2
    assert "unknown key(s) colour" in capsys.readouterr().err
    # an out dir holding another sweep is refused (settings compared via sweep.json)
    from synthetic_video.sweep import RunStore, row_columns

    cfg = SweepConfig(fps=(30.0,), sigma_cm=(5.0,))
    RunStore(tmp_path / "b", cfg, row_columns(cfg))
    assert main(["--fps", "60", "--out", str(tmp_path / "b"), "--no-progress"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("error: ") and "different settings (fps)" in err and "\n" not in err
