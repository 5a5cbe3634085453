"""The colour key of a locked track: learned from the disc's own pixels, and measuring the disc
from the pixels that are a mix of its colour and what is behind it, so a hand or a shirt
touching it does not pull its centre; and the renders' chroma sited as decoders read it.

Truth is drawn geometry (anti-aliased ellipses at 1/8 px, ``test_tracking_foreground``'s
helpers: 4:2:0 chroma at H.264's default siting), never the detector's output.
"""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest

from synthetic_video.encode import VideoWriter
from tests.test_tracking_foreground import _noisy, draw_disc, field, measure, model
from tracking.release import flight_start
from tracking.video import iter_frames

ORANGE, SKIN, SHIRT = (205, 86, 22), (205, 150, 120), (30, 62, 150)
CENTRE, AXES, ANGLE = (150.3, 96.6), (16.0, 3.0), 8.0  # a thin disc, ~32 x 6 px


@pytest.fixture(scope="module")
def scene():
    rng = np.random.default_rng(4)
    base = field(3)
    bg = model([_noisy(base, rng) for _ in range(7)])
    alone = draw_disc(base, CENTRE, AXES, ANGLE, ORANGE)
    blob = max(measure(bg, _noisy(alone, rng)), key=lambda b: b.area)
    return base, bg, rng, blob


def _key(blob) -> tuple[float, float, float, float]:
    return (*blob.key_colour, 24.0)


def test_the_key_is_the_discs_own_colour_not_its_diluted_mean(scene):
    """The thin disc's mean chroma is pulled towards the grass's by its edge; the key (its most
    coloured quarter) stays within a few DN of the orange's own chroma."""
    base, _, _, blob = scene
    yuv = cv2.cvtColor(np.array([[ORANGE]], np.uint8), cv2.COLOR_RGB2YUV)[0, 0].astype(float)
    own = math.hypot(blob.key_colour[1] - yuv[1], blob.key_colour[2] - yuv[2])
    mean = math.hypot(blob.colour[1] - yuv[1], blob.colour[2] - yuv[2])
    assert own < 8.0 and mean > own + 8.0, (blob.key_colour, blob.colour, yuv)


def test_a_disc_outlined_by_luma_has_its_colour_key(scene):
    """A disc far brighter than the grass is outlined and measured by luma; its key is still
    its own colour (else a locked track on it never takes the colour looks)."""
    base, bg, rng, _ = scene
    bright = (250, 190, 40)  # ~80 DN of luma above the grass
    blob = max(measure(bg, _noisy(draw_disc(base, CENTRE, AXES, ANGLE, bright), rng)),
               key=lambda b: b.area)
    yuv = cv2.cvtColor(np.array([[bright]], np.uint8), cv2.COLOR_RGB2YUV)[0, 0].astype(float)
    assert not blob.keyed and len(blob.key_colour) == 3
    assert math.hypot(blob.key_colour[1] - yuv[1], blob.key_colour[2] - yuv[2]) < 8.0, (blob.key_colour, yuv)
    assert abs(blob.key_colour[0] - yuv[0]) < 12.0


@pytest.mark.parametrize("other, bound", [("hand", 0.5), ("shirt", 1.5)])
def test_a_keyed_disc_is_measured_without_what_touches_it(scene, other, bound):
    """A hand (bright skin, chroma 40 DN from the orange's) touching the disc's end: the keyed
    centre is within 0.5 px of the drawn one. A dark shirt behind the disc's right half: within
    1.5 px (the chroma's blur across the shirt's edge; 2.3 px with the background model's
    colour in place of what is behind each pixel). Measured without the key the same blob is
    pulled further off."""
    base, bg, rng, blob = scene
    img = base.copy()
    tip = (CENTRE[0] + 17.5 * math.cos(math.radians(ANGLE)), CENTRE[1] + 17.5 * math.sin(math.radians(ANGLE)))
    if other == "hand":
        img = draw_disc(img, (tip[0] + 4.0, tip[1]), (7.0, 5.0), 0.0, SKIN)
    else:
        cv2.rectangle(img, (int(CENTRE[0]), 60), (int(CENTRE[0]) + 60, 140), SHIRT, -1)
    img = _noisy(draw_disc(img, CENTRE, AXES, ANGLE, ORANGE), rng)

    def err(b) -> float:
        return math.hypot(b.u - CENTRE[0], b.v - CENTRE[1])

    near = [b for b in measure(bg, img, key=_key(blob), sensitivity=0.5, split=True) if err(b) < 10]
    assert near and all(b.keyed for b in near)
    k = min(near, key=err)
    assert err(k) < bound, (k.u, k.v)
    assert abs(k.major - blob.major) < 0.15 * blob.major, (k.major, blob.major)
    plain = [b for b in measure(bg, img, sensitivity=0.5, split=True) if err(b) < 12]
    assert all(err(b) > max(1.5, err(k)) for b in plain), [err(b) for b in plain]


def test_rendered_chroma_sits_where_decoders_read_it(tmp_path):
    """A colour edge (grey above luma row 33, orange from it) written by the field scene's
    encoder (``sited_chroma``) and decoded: the chroma's half-way crossing, with sample ``i`` at luma row
    ``2 i + 0.5`` (H.264's default siting), is at the edge (v = 32.5) within 0.25 px, and
    likewise a vertical edge's along u (sample ``j`` at column ``2 j``). Point-sampled chroma
    (each 2x2 block's top-left pixel) puts both 0.5-1 px off."""
    w, h = 96, 64
    img = np.full((h, w, 3), 128, np.uint8)
    img[33:, :48] = ORANGE
    img[:, 49:] = ORANGE
    with VideoWriter(tmp_path / "edge.mp4", (w, h), 30.0, crf=0, sited_chroma=True) as vw:
        vw.write(img)
    frame = next(iter_frames(tmp_path / "edge.mp4", colour=True))
    v_plane = frame.planes[1].astype(float)
    col = v_plane[:, 8]  # down a column left of the vertical edge
    half = 0.5 * (col[2] + col[-3])
    i = int(np.flatnonzero(np.diff(np.sign(col - half)))[0])
    crossing = 2 * (i + (half - col[i]) / (col[i + 1] - col[i])) + 0.5
    assert abs(crossing - 32.5) < 0.25, crossing
    row = v_plane[4, :]  # along a row above the horizontal edge
    half = 0.5 * (row[2] + row[-3])
    j = int(np.flatnonzero(np.diff(np.sign(row - half)))[0])
    crossing = 2 * (j + (half - row[j]) / (row[j + 1] - row[j]))
    assert abs(crossing - 48.5) < 0.25, crossing


def test_a_track_followed_back_into_the_hand_starts_at_the_flight():
    """A flight (a quadratic in time, 0.3 px noise) whose first three detections are the held
    disc pulled 6 px off the flight's backward extrapolation: they are cut (a 40 px disc);
    a clean flight is not, nor the same start of a 100 px disc (within 8 % of its length)."""
    rng = np.random.default_rng(2)
    t = np.arange(40) / 120.0
    uv = np.column_stack([100 + 1200 * t - 300 * t**2, 50 + 200 * t + 400 * t**2])
    uv += rng.normal(0, 0.3, uv.shape)
    major = np.full(len(t), 40.0)
    assert flight_start(t, uv, major) == 0
    held = uv.copy()
    held[:3, 0] += 6.0
    assert flight_start(t, held, major) == 3
    assert flight_start(t, held, np.full(len(t), 100.0)) == 0  # 6 px is within 8 % of 100


def _swung_through(base: np.ndarray, rng: np.random.Generator, width: int):
    """A background model whose samples saw the held disc in a vertical band at the disc's
    centre (an orange bar ``width`` px wide in 4 of its 7 samples, 1 px further right each
    time): there its envelope includes the orange."""
    samples = []
    for i in range(7):
        img = base.copy()
        if i % 2 == 0:
            x = int(CENTRE[0]) + i - 3
            cv2.rectangle(img, (x - width // 2, 60), (x + width // 2, 140), ORANGE, -1)
        samples.append(_noisy(img, rng))
    return model(samples)


def test_a_disc_cut_where_the_model_saw_it_held_is_bridged(scene):
    """Where the background model's samples saw the disc held (field scene, 1080p seed 8 cam1:
    frames 0-14 hold it at u 1719-1732, where it flies back through in frames 46-50), the
    flying disc's pixels there are inside the model's envelope and not foreground: its keyed
    outline is cut in two (no blob of its size). Closed over 11 px (``bridge``) it is one
    blob, centred within 0.5 px of the drawn disc, its length within 5 % of the whole disc's,
    flagged ``bridged`` (its outline joined from pieces: ``track`` takes its centre only); a
    disc not cut is measured the same with or without the bridge, and not flagged."""
    base, _, rng, blob = scene
    img = _noisy(draw_disc(base, CENTRE, AXES, ANGLE, ORANGE), rng)

    def near(bg, bridge: int) -> list:
        return [b for b in measure(bg, img, key=_key(blob), sensitivity=0.5, split=True, bridge=bridge)
                if math.hypot(b.u - CENTRE[0], b.v - CENTRE[1]) < 20]

    cut = _swung_through(base, rng, 9)
    assert all(abs(math.log(b.major / blob.major)) > 0.25 for b in near(cut, 0))
    joined = near(cut, 11)
    assert len(joined) == 1 and joined[0].keyed and joined[0].bridged, joined
    b = joined[0]
    assert math.hypot(b.u - CENTRE[0], b.v - CENTRE[1]) < 0.5, (b.u, b.v)
    assert abs(b.major - blob.major) < 0.05 * blob.major, (b.major, blob.major)
    whole = _swung_through(base, rng, 3)
    (a,), (c,) = near(whole, 0), near(whole, 11)
    assert math.hypot(a.u - c.u, a.v - c.v) < 0.01 and abs(a.major - c.major) < 0.01
    assert not a.bridged and not c.bridged  # nothing joined: its outline is whole


def test_a_keyed_disc_beside_other_foreground_is_partial(scene):
    """A keyed blob whose surroundings are mostly foreground (the disc crossing in front of a
    shirt: what is behind it is not the background model, and a part of the disc in front of
    such a thing may be missing from its outline) is ``partial``, its size not trusted for a
    single camera's depth; the same disc on the grass is not, and neither is any blob measured
    without the key."""
    base, bg, rng, blob = scene

    def keyed(img: np.ndarray, **kw) -> list:
        return [b for b in measure(bg, img, sensitivity=0.5, split=True, **kw)
                if math.hypot(b.u - CENTRE[0], b.v - CENTRE[1]) < 10]

    alone = _noisy(draw_disc(base, CENTRE, AXES, ANGLE, ORANGE), rng)
    (a,) = keyed(alone, key=_key(blob))
    assert a.keyed and not a.partial
    shirt = base.copy()
    cv2.rectangle(shirt, (int(CENTRE[0]) - 40, 70), (int(CENTRE[0]) + 40, 125), SHIRT, -1)
    img = _noisy(draw_disc(shirt, CENTRE, AXES, ANGLE, ORANGE), rng)
    front = keyed(img, key=_key(blob))
    assert front and all(b.keyed and b.partial for b in front), front
    assert not any(b.partial for b in keyed(img)) and not any(b.partial for b in keyed(alone))


def test_a_detection_without_size_gives_no_depth(tmp_path):
    """measurements.csv's empty ``size`` (a partial blob's) reads back as no size, and a single
    camera's observation of it carries no apparent size (centre only); a file without a
    ``size`` column takes ``major`` as the size."""
    from synthetic_video import single_rig
    from tracking.back_end import make_smoother
    from tracking.outputs import read_detections

    rig = single_rig(resolution=(640, 360))
    rows = ["t,camera,u,v,major,minor,angle,size"] + [
        f"{k / 120:.6f},cam0,{300 + 3 * k},{150 + k},20,5,90,{'' if k == 2 else 21}" for k in range(6)]
    (tmp_path / "with.csv").write_text("\n".join(rows) + "\n")
    (tmp_path / "without.csv").write_text("\n".join(r.rsplit(",", 1)[0] for r in rows) + "\n")
    meas = read_detections(tmp_path / "with.csv", rig=rig, fps=None)
    assert [math.isnan(m.size) for m in meas] == [k == 2 for k in range(6)]
    obs = [o for group in make_smoother(meas, rig)[1] for o in group]
    assert [math.isnan(o.major) for o in obs] == [k == 2 for k in range(6)]
    assert all(m.size == m.major == 20 for m in read_detections(tmp_path / "without.csv", rig=rig, fps=None))
