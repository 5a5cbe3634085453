"""``tracking.checks.single_view_stretches``: the stretches of a multi-camera track that one
camera alone measured, on hand-made measurement groups (synchronised, unsynchronised, gated)."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np

from tracking.checks import single_view_stretches
from tracking.smoother import group_observations
from tracking.triangulate import Observation

FPS = 120.0


def _case(times: dict[int, np.ndarray], *, gated: set[tuple[int, int]] = frozenset()):
    obs = [Observation(t=float(t), camera=c, u=0.0, v=0.0, frame=k)
           for c, ts in times.items() for k, t in enumerate(ts)]
    groups = group_observations(obs)
    used = [[(o.camera, o.frame) not in gated for o in g] for g in groups]
    cams = [SimpleNamespace(name=f"cam{c}", fps=FPS) for c in range(len(times))]
    return SimpleNamespace(cameras=cams, groups=groups), SimpleNamespace(used=used)


def test_late_second_camera_gives_one_stretch_of_the_first():
    t = np.arange(60) / FPS
    sm, res = _case({0: t, 1: t[24:]})
    (s,) = single_view_stretches(sm, res)
    assert s["camera"] == "cam0" and s["samples"] == 24
    assert np.isclose(s["t_start"], 0.0) and np.isclose(s["t_end"], 23 / FPS)


def test_unsynchronised_cameras_half_a_frame_apart_share_every_time():
    t = np.arange(60) / FPS
    sm, res = _case({0: t, 1: t + 0.5 / FPS})
    assert single_view_stretches(sm, res) == []


def test_gated_measurements_do_not_count_and_one_camera_has_no_stretches():
    t = np.arange(40) / FPS
    sm, res = _case({0: t, 1: t}, gated={(1, k) for k in range(10, 25)})
    (s,) = single_view_stretches(sm, res)
    assert s["samples"] == 15 and np.isclose(s["t_start"], 10 / FPS)
    sm1, res1 = _case({0: t})
    assert single_view_stretches(sm1, res1) == []


def test_shared_with_another_at_mixed_frame_rates():
    """A 240 fps camera beside a 120 fps one: every second 240 fps sample coincides with a 120 fps
    one, the others lie half a 120 fps frame from one (within 0.75 frames: shared); a stretch
    where the 120 fps camera has nothing is not."""
    from tracking.checks import shared_with_another

    t0 = np.arange(48) / 240.0
    t1 = np.arange(12) / 120.0  # up to 0.092 s; cam0 runs on to 0.196 s
    t = np.concatenate([t0, t1])
    cam = np.array([0] * len(t0) + [1] * len(t1))
    shared = shared_with_another(t, cam, 120.0)
    assert shared[len(t0):].all()
    late = t0 > t1[-1] + 0.75 / 120.0
    assert not shared[:len(t0)][late].any() and shared[:len(t0)][~late].all()
