"""The walks of the known disc's fits away from a tracklet's measured detections.

Beside the follow-through hand the disc's pieces merge with the hand's, and beside a person
about to hide it with the person's: no blob of it is measured, and the look backs
(:meth:`tracking.associate.DiscAssociator._look_back`) and the lock stop there. From each
measured detection of a tracklet with none in the frame before it (``step`` -1) or after it
(``step`` +1) the frames are walked that way with the known disc's fit
(:func:`tracking.disc_fit.fit_known_disc`: the track's own length, width, direction and colour
key about where its filter expects the disc), each fit updating that filter, until
:data:`FIT_MISSES` frames in a row have none or a detection is reached (:func:`fit_gaps`).
The fits enter neither the look backs nor the lock nor the choice of the flight;
:func:`with_fits` adds to the chosen flight those within :data:`FIT_GATE_PX` of its measured
polynomial. A fit carries no shape: its ``minor`` is nan (:func:`fitted`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from .background import Foreground
from .detect import Blob
from .disc_fit import fit_known_disc
from .hypothesis import CONFIRM_HITS, GATE_CHI2, KEY_DETECTIONS, Detection, Hypothesis, median
from .tracklets import extrapolated

__all__ = ["FIT_GATE_PX", "FIT_MISSES", "fit_gaps", "fit_known", "fitted", "with_fits"]

FIT_GATE_PX = 4.0  # px: a fitted detection this far off its flight's measured polynomial is dropped
FIT_MISSES = 2  # frames in a row without a fit that end a walk of fits


def fitted(d: Detection) -> bool:
    """Whether a detection is a known disc's fit (:func:`tracking.disc_fit.fit_known_disc`:
    no shape measured, ``minor`` nan)."""
    return not math.isfinite(d.blob.minor)


def fit_known(h: Hypothesis, fg: Foreground, *, sensitivity: float) -> Blob | None:
    """The disc of ``h``'s own length, width, direction, coverage and colour key fitted
    about its prediction (after ``h.predict``; :func:`tracking.disc_fit.fit_known_disc` at
    threshold scale ``sensitivity``), taken inside the gate; None without a key or measured
    detections."""
    key = h.chroma()
    own = [d.blob for d in h.dets if not fitted(d)][-KEY_DETECTIONS:]
    if key is None or not own or not math.isfinite(h.major):
        return None
    # the direction's mean over the detections, on doubled angles (0 and 180 deg alike)
    c = sum(math.cos(math.radians(2 * b.angle)) for b in own)
    s = sum(math.sin(math.radians(2 * b.angle)) for b in own)
    angle = 0.5 * math.degrees(math.atan2(s, c))
    blob = fit_known_disc(fg, float(h.kf.x[0]), float(h.kf.x[1]), h.gate_radius(),
                          length=h.major, width=median([b.minor for b in own]), angle=angle,
                          area=median([b.area for b in own]), key=key, sensitivity=sensitivity)
    return blob if blob is not None and h.innovation(blob) < GATE_CHI2 else None


def fit_gaps(dets: list[Detection], frames: Sequence[tuple[int, float, Foreground]], *,
             n_from: int, sigma_px: float, q_px: float, sensitivity: float, step: int = -1
             ) -> list[Detection]:
    """The disc fitted (:func:`fit_known`) in the frames of ``frames`` ((index, t,
    Foreground), time order) beside ``dets``' measured detections (a tracklet's, any
    order): with ``step`` -1 before each one that has no detection in the frame before it,
    with ``step`` +1 after each one with none in the frame after it. Followed away from it
    (backwards in time for -1, forwards for +1) from the up to ``n_from`` measured detections
    on its other side with a filter of pixel noise ``sigma_px`` (px) and white-jerk density
    ``q_px`` (px^2/s^5), each fit updating it, through consecutive frames up to the next
    detection that way (or the end of ``frames``), ending after :data:`FIT_MISSES` frames in
    a row without a fit."""
    if step not in (-1, 1):
        raise ValueError(f"step must be -1 (backwards) or +1 (forwards), not {step!r}")
    measured = sorted((d for d in dets if not fitted(d)), key=lambda d: d.frame)
    have = {d.frame for d in dets}
    by_frame = {f[0]: f for f in frames}
    out: list[Detection] = []
    for i, d in enumerate(measured):
        if d.frame + step in have or d.frame + step not in by_frame:
            continue
        # the filter run in the walk's time (t -> step t) through the measured detections
        # behind the walk's start, ending at d
        src = measured[i:i + n_from][::-1] if step < 0 else measured[max(0, i + 1 - n_from):i + 1]
        walk = Hypothesis.through(src, step=step, sigma_px=sigma_px, q_px=q_px)
        index, misses = d.frame + step, 0
        while index in by_frame and index not in have and misses < FIT_MISSES:
            _, t, fg = by_frame[index]
            walk.predict(step * t)
            fit = fit_known(walk, fg, sensitivity=sensitivity)
            if fit is None:
                misses += 1
            else:
                walk.accept(Detection(index, step * t, fit))
                out.append(Detection(index, t, fit))
                misses = 0
            index += step
    return out


def with_fits(kept: list[Detection], fits: list[Detection], *, n_near: int) -> list[Detection]:
    """The flight's measured detections ``kept`` (frame order) with the fits of their own
    tracklets in frames without one, each within :data:`FIT_GATE_PX` of a polynomial in time
    (:func:`tracking.tracklets.extrapolated`) through the ``n_near`` measured detections
    nearest it in time (the fit agrees with the flight the measurements show)."""
    tracklets, frames = {d.tracklet for d in kept}, {d.frame for d in kept}
    if not kept:
        return kept
    out = list(kept)
    for f in fits:
        if f.tracklet not in tracklets or f.frame in frames:
            continue
        near = sorted(sorted(kept, key=lambda m: abs(m.t - f.t))[:n_near], key=lambda m: m.t)
        if len(near) < CONFIRM_HITS:
            continue
        ref = extrapolated(near, f.t)
        if math.hypot(f.blob.u - ref[0], f.blob.v - ref[1]) <= FIT_GATE_PX:
            out.append(f)
            frames.add(f.frame)
    return sorted(out, key=lambda d: d.frame)
