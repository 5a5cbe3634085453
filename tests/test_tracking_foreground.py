"""The colour background model and blob measurement against drawn truth, and bounded cost.

Frames are drawn with OpenCV at 8x sub-pixel precision (anti-aliased ellipses with known
centres), or by the renderer's disc painter (body and rim, motion blur), and compressed to
4:2:0 like video (chroma averaged over 2x2 blocks); truth is the drawn geometry, never the
detector's output.
"""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest

from dynamics import Disc
from synthetic_video import DiscPainter, render_background
from synthetic_video.disc_image import pixel_truth
from synthetic_video.timing import subframe_offsets
from tracking import Camera
from tracking.associate import MAX_MEASURED, Detection, DiscAssociator
from tracking.background import BackgroundModel
from tracking.camera_track import CameraTrack
from tracking.detect import measure_blobs
from tracking.detect_video import deblurred_axes

W, H = 320, 192
SHIFT = 3  # fractional bits of the drawing coordinates


def to_yuv420(rgb: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """BT.601 luma (h, w) and 4:2:0 chroma (2, h/2, w/2), uint8, sited as H.264's default:
    each sample at an even column (a [1, 2, 1] / 4 filter across it), halfway between its
    two rows (their mean)."""
    yuv = cv2.cvtColor(rgb, cv2.COLOR_RGB2YUV).astype(np.float32)
    y = np.clip(yuv[..., 0] + 0.5, 0, 255).astype(np.uint8)
    c = 0.5 * (yuv[0::2, :, 1:] + yuv[1::2, :, 1:])
    c = cv2.filter2D(c, -1, np.array([[0.25, 0.5, 0.25]], np.float32), borderType=cv2.BORDER_REPLICATE)
    return y, np.clip(np.moveaxis(c[:, 0::2], -1, 0) + 0.5, 0, 255).astype(np.uint8)


def field(seed: int = 0, *, sky: bool = False) -> np.ndarray:
    """Textured green ground (RGB), optionally a blue sky above row H/2."""
    rng = np.random.default_rng(seed)
    tex = cv2.resize(rng.uniform(-1, 1, (H // 8, W // 8)).astype(np.float32), (W, H),
                     interpolation=cv2.INTER_CUBIC)
    img = np.array([70.0, 120.0, 50.0])[None, None] * (1 + 0.08 * tex[..., None])
    if sky:
        img[: H // 2] = np.array([150.0, 175.0, 215.0])
    return np.clip(img, 0, 255).astype(np.uint8)


def draw_disc(img: np.ndarray, centre: tuple[float, float], axes: tuple[float, float],
              angle: float, rgb: tuple[int, int, int]) -> np.ndarray:
    out = img.copy()
    c = tuple(int(round(x * (1 << SHIFT))) for x in centre)
    a = tuple(int(round(x * (1 << SHIFT))) for x in axes)
    cv2.ellipse(out, c, a, angle, 0, 360, rgb, -1, cv2.LINE_AA, SHIFT)
    return out


def model(frames: list[np.ndarray]) -> BackgroundModel:
    planes = [to_yuv420(f) for f in frames]
    return BackgroundModel([p[0] for p in planes], chroma=[p[1] for p in planes])


def measure(bg: BackgroundModel, frame: np.ndarray, **kw):
    y, c = to_yuv420(frame)
    return measure_blobs(bg.compare(y, c), (0, 0, W, H), min_major=4, **kw)


def _noisy(img: np.ndarray, rng: np.random.Generator, sigma: float = 1.5) -> np.ndarray:
    return np.clip(img + rng.normal(0, sigma, img.shape), 0, 255).astype(np.uint8)


@pytest.fixture(scope="module")
def ground():
    rng = np.random.default_rng(1)
    base = field(0)
    return base, model([_noisy(base, rng) for _ in range(7)])


def test_a_disc_with_the_grounds_luma_is_found_by_its_colour(ground):
    """An orange disc whose luma equals the grass's (a luma-only detector sees nothing) is found
    and measured by colour: centre within 0.3 px, major axis within 10 % of the drawn one."""
    base, bg = ground
    y_grass = float(cv2.cvtColor(base, cv2.COLOR_RGB2YUV)[..., 0].mean())
    # orange of the grass's luma: Y = 0.299 R + 0.587 G + 0.114 B
    r, b = 200.0, 20.0
    g = (y_grass - 0.299 * r - 0.114 * b) / 0.587
    frame = draw_disc(base, (150.3, 96.6), (16, 9), 20, (int(r), int(round(g)), int(b)))
    dy = np.abs(cv2.cvtColor(frame, cv2.COLOR_RGB2YUV)[..., 0].astype(int) - cv2.cvtColor(
        base, cv2.COLOR_RGB2YUV)[..., 0].astype(int))
    assert dy.max() <= bg.thr_y  # invisible in luma
    blobs = measure(bg, frame)
    assert len(blobs) == 1, blobs
    assert math.hypot(blobs[0].u - 150.3, blobs[0].v - 96.6) < 0.3
    assert abs(blobs[0].size / 32.0 - 1) < 0.1


def test_contrast_changing_sign_across_the_disc():
    """A grey disc across the horizon, brighter than the grass and darker than the sky: centre
    within 0.3 px and size within 7 % (the outline's anti-aliased edge adds ~1 px) although its
    luma contrast changes sign inside it (split in two, each half would be half the size)."""
    rng = np.random.default_rng(2)
    base = field(3, sky=True)
    bg = model([_noisy(base, rng) for _ in range(7)])
    frame = draw_disc(base, (160.4, H / 2 + 0.3), (14, 14), 0, (130, 130, 130))
    blobs = measure(bg, frame)
    assert len(blobs) == 1, [(b.u, b.v, b.major) for b in blobs]
    assert math.hypot(blobs[0].u - 160.4, blobs[0].v - (H / 2 + 0.3)) < 0.3
    assert abs(blobs[0].size / 28.0 - 1) < 0.07


def test_a_shadow_is_not_part_of_the_disc(ground):
    """A white disc with a dark shadow of the grass's own colour touching it below: one blob,
    centred on the disc to 1.5 px (its lower edge mixes with the shadow, not the grass, and is
    under-weighted), not pulled ~4 px towards the shadow as the two together would be."""
    base, bg = ground
    shade = (base.astype(np.float32) * 0.6).astype(np.uint8)
    mask = draw_disc(np.zeros_like(base), (120.0, 108.0), (18, 6), 0, (255, 255, 255))[..., 0] > 127
    frame = base.copy()
    frame[mask] = shade[mask]
    frame = draw_disc(frame, (120.2, 98.4), (18, 7), 0, (245, 245, 240))
    blobs = [b for b in measure(bg, frame) if b.major > 10]
    assert len(blobs) == 1
    assert math.hypot(blobs[0].u - 120.2, blobs[0].v - 98.4) < 1.5


def test_exposure_and_shake_are_not_foreground(ground):
    """A frame 15 % brighter (auto-exposure) and shifted by (1.3, -0.8) px (a tripod in wind):
    the gain and shift are measured and nothing is foreground; the disc drawn into that frame
    is measured at its drawn centre less the shift (the background's image frame)."""
    base, bg = ground
    M = np.float32([[1, 0, 1.3], [0, 1, -0.8]])
    moved = cv2.warpAffine(base, M, (W, H), flags=cv2.INTER_CUBIC, borderMode=cv2.BORDER_REFLECT)
    bright = np.clip(moved.astype(np.float32) * 1.15, 0, 255).astype(np.uint8)
    y, c = to_yuv420(bright)
    fg = bg.compare(y, c)
    assert fg.gain == pytest.approx(1.15, abs=0.02)
    assert fg.shift == pytest.approx((1.3, -0.8), abs=0.15)
    assert not fg.coarse_mask()[2:-2, 2:-2].any()
    frame = draw_disc(bright, (200.5, 70.2), (12, 8), 0, (250, 250, 250))
    blobs = measure(bg, frame)
    assert len(blobs) == 1
    assert math.hypot(blobs[0].u - (200.5 - fg.shift[0]), blobs[0].v - (70.2 - fg.shift[1])) < 0.3


def test_swaying_edges_are_background():
    """A dark branch edge that sways by up to 1 px across the samples stays background in a
    frame where it is at its extreme."""
    rng = np.random.default_rng(4)

    def scene(x: float) -> np.ndarray:
        img = field(5, sky=True)
        pts = np.array([[x, 0], [x + 40, 0], [x + 40, H // 2], [x, H // 2]]) * (1 << SHIFT)
        cv2.fillConvexPoly(img, pts.astype(np.int32), (30, 60, 30), cv2.LINE_AA, SHIFT)
        return img

    bg = model([_noisy(scene(100 + 0.6 * math.sin(k)), rng) for k in range(9)])
    y, c = to_yuv420(_noisy(scene(101.0), rng))
    assert not bg.compare(y, c).coarse_mask().any()


def test_cost_per_frame_is_bounded_whatever_the_clutter():
    """Hundreds of moving specks and blobs per frame: the association measures at most
    MAX_MEASURED blobs per frame (counted), leaves the rest of the coarse candidates
    unmeasured, and confirms nothing (no speck moves like a flying disc)."""
    rng = np.random.default_rng(7)
    base = field(6)
    bg = model([_noisy(base, rng) for _ in range(7)])
    assoc = DiscAssociator("cam0", size_range=(4, 60), min_rel_speed=10.4)
    for k in range(12):
        frame = base.copy()
        for _ in range(150):
            u, v = rng.uniform(5, W - 5), rng.uniform(5, H - 5)
            frame = draw_disc(frame, (u, v), (rng.uniform(1.5, 5), rng.uniform(1.5, 5)),
                              rng.uniform(0, 180), tuple(int(x) for x in rng.integers(0, 255, 3)))
        y, c = to_yuv420(frame)
        assoc.process(k, k / 120.0, bg.compare(y, c))
    res = assoc.finish()
    assert res.frames_read == 12
    assert 0 < res.max_measured <= MAX_MEASURED
    assert res.measured <= 12 * MAX_MEASURED
    assert res.skipped_candidates > 12 * 10  # most candidates were never measured
    assert res.lookback_measured == 0 and not res.detections


@pytest.mark.parametrize("turn", [45.0, -45.0])
def test_blur_correction_keeps_a_moving_discs_direction(turn):
    """The renderer's disc (bright body, orange rim band), tilted ~60 deg to the line of sight
    (19 x 9 px), moving 4 px per exposure at ``turn`` deg to its major axis: after
    ``deblurred_axes`` (image velocity from the neighbouring frames) its major axis points
    within 0.25 deg of the truth ellipse's, as the sharp disc's does, and its axes are the sharp
    disc's within 0.5 %. The coverage is linear in the image, so blur adds exactly
    ``l l^T / 12`` to its moments; normalising each rim pixel by its nearest core pixel (which
    blur mixes with the rim) turned it by 1.7-2.4 deg here."""
    cam = Camera.look_at("c", position=(0.0, -9.0, 4.0), target=(0.0, 0.0, 1.5), hfov_deg=40,
                         image_size=(480, 320), exposure=1 / 250)
    dt, diameter = 1 / 120, Disc().diameter
    back = render_background(cam, seed=0)
    y, c = to_yuv420(back)
    bg = BackgroundModel([y] * 5, chroma=[c] * 5)
    state = np.zeros(12)
    state[:3], state[6], state[7] = (0.0, 0.0, 1.5), 0.25, -0.15
    truth = pixel_truth(cam, state[None], diameter)
    major_dir = (truth["angle"][0] - 90.0) % 180.0
    # world velocity in the x-z plane whose image velocity is 1000 px/s along major_dir + turn
    jac = np.column_stack([(cam.project((state[:3] + 1e-4 * e)[None])[0]
                            - cam.project(state[None, :3])[0]) / 1e-4 for e in np.eye(3)[[0, 2]]])
    a = math.radians(major_dir + turn)
    wx, wz = np.linalg.solve(jac, 1000.0 * np.array([math.cos(a), math.sin(a)]))
    painter = DiscPainter(cam, diameter)

    def blob(t: float, offsets: np.ndarray):
        states = np.repeat(state[None], len(offsets), axis=0)
        states[:, [0, 2]] += (t + offsets)[:, None] * [wx, wz]
        img = back.copy()
        (x0, y0, x1, y1), pix = painter.paint(back, states)
        img[y0:y1, x0:x1] = pix
        found = measure_blobs(bg.compare(*to_yuv420(img), register=False), (0, 0, 480, 320),
                              min_major=4)
        assert len(found) == 1
        return found[0]

    blurred = [Detection(frame=k, t=k * dt, blob=blob(k * dt, subframe_offsets(cam.exposure, 32)))
               for k in (-1, 0, 1)]
    major, minor, angle, _ = deblurred_axes(CameraTrack("c", detections=blurred), cam.exposure)[1]
    sharp = blob(0.0, np.zeros(1))

    def off(deg: float) -> float:
        return abs((deg - major_dir + 90.0) % 180.0 - 90.0)

    assert off(blurred[1].blob.angle) > 1.0  # the blur turns the measured ellipse
    assert off(sharp.angle) < 0.25 and off(angle) < 0.25, (off(sharp.angle), off(angle))
    assert major == pytest.approx(sharp.major, rel=0.005)
    assert minor == pytest.approx(sharp.minor, rel=0.005)
