"""Video reading (PyAV, container timestamps) and the bad inputs of the ``track`` command."""

from __future__ import annotations

import json
from fractions import Fraction
from pathlib import Path

import av
import cv2
import numpy as np
import pytest

from tracking.camera import Camera
from tracking.cli import main
from tracking.rig import Rig, save_rig
from tracking.video import iter_frames, probe_video

W, H = 160, 96


def _background(seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    tex = cv2.resize(rng.uniform(40, 110, (H // 8, W // 8)).astype(np.float32), (W, H),
                     interpolation=cv2.INTER_CUBIC)
    return np.clip(tex, 0, 255).astype(np.uint8)


def write_h264(path: Path, frames: list[np.ndarray], *, pts: list[int] | None = None,
               time_base: Fraction = Fraction(1, 1200), rate: int = 120) -> None:
    """Encode grey frames as H.264 MP4 (libx264) with explicit presentation timestamps."""
    with av.open(str(path), mode="w") as c:
        s = c.add_stream("libx264", rate=rate)
        s.width, s.height, s.pix_fmt = frames[0].shape[1], frames[0].shape[0], "yuv420p"
        s.codec_context.time_base = time_base
        s.time_base = time_base
        for k, img in enumerate(frames):
            f = av.VideoFrame.from_ndarray(cv2.cvtColor(img, cv2.COLOR_GRAY2RGB), format="rgb24")
            f.pts = pts[k] if pts is not None else k * int(1 / (rate * time_base))
            f.time_base = time_base
            for p in s.encode(f):
                c.mux(p)
        for p in s.encode():
            c.mux(p)


def moving_disc_frames(n: int, *, leave_at: int | None = None) -> list[np.ndarray]:
    """A bright ellipse moving right over a textured background (cv2-drawn)."""
    bg = _background()
    out = []
    for k in range(n):
        img = bg.copy()
        u = 20 + 4.0 * k
        if leave_at is not None and k >= leave_at:
            u = W + 50
        cv2.ellipse(img, (int(u * 16), int(48 * 16)), (12 * 16, 5 * 16), 10, 0, 360, 240, -1,
                    cv2.LINE_AA, 4)
        out.append(img)
    return out


def run_cli(args: list[str], capsys) -> tuple[int, str, str]:
    rc = main(args)
    cap = capsys.readouterr()
    return rc, cap.out, cap.err


def assert_one_line_error(rc: int, err: str, *words: str) -> None:
    assert rc != 0
    lines = [ln for ln in err.strip().splitlines() if ln.strip() and "frame/s" not in ln]
    assert len(lines) == 1 and lines[0].startswith("error: "), err
    assert "Traceback" not in err
    for w in words:
        assert w in lines[0], lines[0]


# ---------------------------------------------------------------- reading


def test_variable_frame_rate_timestamps_come_from_the_container(tmp_path):
    # irregular pts (VFR phone footage): the reader must report pts * time_base, not k / fps
    pts = [0, 10, 20, 35, 45, 70, 80, 90, 100, 125, 130, 140]
    path = tmp_path / "vfr.mp4"
    write_h264(path, moving_disc_frames(len(pts)), pts=pts)
    t = np.array([f.t for f in iter_frames(path)])
    np.testing.assert_allclose(t, np.array(pts) / 1200.0, atol=1e-9)
    assert not np.allclose(np.diff(t), np.diff(t)[0])  # really not constant


def test_frames_stream_with_constant_shape(tmp_path):
    path = tmp_path / "cfr.mp4"
    write_h264(path, moving_disc_frames(30))
    info = probe_video(path)
    assert (info.width, info.height) == (W, H)
    frames = list(iter_frames(path))
    assert [f.index for f in frames] == list(range(30))
    assert all(f.image.shape == (H, W) and f.image.dtype == np.uint8 for f in frames)
    # the decoded luma keeps the drawn disc: bright-pixel centroid at its centre in frame 10
    vv, uu = np.nonzero(frames[10].image > 180)
    assert abs(uu.mean() - 60) < 1 and abs(vv.mean() - 48) < 1


# ---------------------------------------------------------------- bad input


def _rig(tmp_path: Path, n: int = 1, size=(W, H)) -> Path:
    cams = [Camera.look_at(f"cam{i}", position=(0, -10 + i, 1), target=(0, 0, 1), hfov_deg=60,
                           image_size=size) for i in range(n)]
    p = tmp_path / f"rig{n}_{size[0]}.json"
    save_rig(Rig(tuple(cams)), p)
    return p


@pytest.mark.parametrize("kind", ["missing", "random", "text", "zero", "truncated"])
def test_unreadable_videos_fail_with_one_line(kind, tmp_path, capsys):
    path = tmp_path / "bad.mp4"
    if kind == "random":
        path.write_bytes(np.random.default_rng(0).integers(0, 256, 20000, dtype=np.uint8).tobytes())
    elif kind == "text":
        path.write_text("this is not a video\n" * 100)
    elif kind == "zero":
        with av.open(str(path), mode="w") as c:
            s = c.add_stream("libx264", rate=120)
            s.width, s.height, s.pix_fmt = W, H, "yuv420p"
    elif kind == "truncated":
        good = tmp_path / "good.mp4"
        write_h264(good, moving_disc_frames(40))
        data = good.read_bytes()
        path.write_bytes(data[: len(data) // 2])
    out = tmp_path / "out"
    rc, _, err = run_cli([str(path), "--out", str(out)], capsys)
    assert_one_line_error(rc, err)
    assert not out.exists()
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".out")]  # no temp left


def test_rig_camera_count_mismatch(tmp_path, capsys):
    path = tmp_path / "a.mp4"
    write_h264(path, moving_disc_frames(10))
    rc, _, err = run_cli([str(path), "--rig", str(_rig(tmp_path, 2)), "--out", str(tmp_path / "o")],
                         capsys)
    assert_one_line_error(rc, err, "2 camera")
    assert not (tmp_path / "o").exists()


def test_rig_image_size_mismatch(tmp_path, capsys):
    path = tmp_path / "a.mp4"
    write_h264(path, moving_disc_frames(10))
    rig = _rig(tmp_path, 1, size=(320, 240))
    rc, _, err = run_cli([str(path), "--rig", str(rig), "--out", str(tmp_path / "o")], capsys)
    assert_one_line_error(rc, err, "160x96", "320x240")
    assert not (tmp_path / "o").exists()


def test_disc_never_found_writes_summary_and_fails(tmp_path, capsys):
    rng = np.random.default_rng(1)
    bg = _background()
    frames = [np.clip(bg + rng.normal(0, 1.5, bg.shape), 0, 255).astype(np.uint8) for _ in range(40)]
    path = tmp_path / "empty.mp4"
    write_h264(path, frames)
    out = tmp_path / "o"
    rc, _, err = run_cli([str(path), "--out", str(out)], capsys)
    assert_one_line_error(rc, err, "never found")
    summary = json.loads((out / "track.json").read_text())
    assert summary["detections_total"] == 0 and summary["frames_read"] == {"cam0": 40}
    assert not (out / "track.csv").exists()


def test_pixel_track_without_rig_and_disc_leaving_the_frame(tmp_path, capsys):
    # the disc leaves the image after frame 20: the pixel track ends there and a gap is reported
    path = tmp_path / "leave.mp4"
    write_h264(path, moving_disc_frames(40, leave_at=20))
    out = tmp_path / "o"
    rc, stdout, err = run_cli([str(path), "--out", str(out)], capsys)
    assert rc == 0, err
    assert "3D needs --rig" in err
    rows = (out / "measurements.csv").read_text().strip().splitlines()
    assert rows[0].startswith("t,camera,frame,u,v,major,minor,angle")
    frames = [int(r.split(",")[2]) for r in rows[1:]]
    assert frames == list(range(20))  # every in-view frame detected, nothing after
    u = np.array([float(r.split(",")[3]) for r in rows[1:]])
    np.testing.assert_allclose(u, 20 + 4.0 * np.arange(20), atol=0.6)  # 160x96 H.264
    summary = json.loads((out / "track.json").read_text())
    assert summary["mode"] == "pixels"
    assert any(g.get("at_end") and g["from_frame"] == 19 for g in summary["gaps"])


def test_existing_output_needs_overwrite(tmp_path, capsys):
    path = tmp_path / "a.mp4"
    write_h264(path, moving_disc_frames(12))
    out = tmp_path / "o"
    out.mkdir()
    rc, _, err = run_cli([str(path), "--out", str(out)], capsys)
    assert_one_line_error(rc, err, "--overwrite")


@pytest.mark.parametrize("width", [160, 256])  # padded rows (a copy) / unpadded (a view)
def test_held_frames_stay_intact_while_later_frames_decode(tmp_path, width):
    # the luma array may view the decoded frame's own buffer: frames kept while the decoder
    # goes on (the background model holds up to 25) must keep their content
    drawn = [cv2.resize(f, (width, H)) for f in moving_disc_frames(40)]
    path = tmp_path / f"w{width}.mp4"
    write_h264(path, drawn)
    held = list(iter_frames(path))
    one_by_one = []
    for k in range(0, 40, 13):
        for f in iter_frames(path, threads=False):
            if f.index == k:
                one_by_one.append(f.image.copy())
                break
    for k, img in zip(range(0, 40, 13), one_by_one, strict=True):
        np.testing.assert_array_equal(held[k].image, img)
    assert held[0].image.shape == (H, width)
    assert not np.array_equal(held[0].image, held[39].image)  # really different frames
