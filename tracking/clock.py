"""The rig's clocks checked against the disc's image tracks, inside ``track``.

A camera's ``time_offset`` that is wrong by ``e`` s moves its image of the disc by ``e`` times
the image speed along the motion. Where the motion crosses the cameras' epipolar lines (the
flight rises and falls across a horizontal baseline) that shows as an epipolar distance, so
one clip measures the offset: :func:`tracking.calibrate.time_offset.estimate_offset` (the
``calibrate time-offset`` estimate: Sampson distances, coarse grid + Brent) on the measurements
``track`` already has, each camera against the rig's first.

Its standard deviation from the detections' scatter (``std_data``) misses an error of the disc's
image centres common to the clip that moves the pairs across the epipolar lines (the
centroid's perspective shift, blur, the codec, a textured background). On twelve right-rig
renders (the plain scene at 640x360, 720p and 1080p, the built-in example, the field scene at
720p and 1080p) it moved the offset by ``b / sensitivity_px_s`` with ``b`` 0.002-0.19 px,
larger where the detections scatter more: ``b`` over the detections' epipolar scatter
``noise_px = f hypot(sigma_A, sigma_B)`` (each camera's
:meth:`~tracking.calibrate.time_offset.ImageTrack.noise`, ``f`` camera B's focal length) was
0.04-0.87, RMS 0.41, so ``b = SYSTEMATIC_RATIO noise_px``. For the standard sideline rig,
whose flight runs nearly along the epipolar lines, that is 2.5 ms at 640x360, 1.3 ms on the
720p example, 0.6 ms at 1080p and ~4 ms on the field scene. The offset's uncertainty is
``S = hypot(std_data, b / sensitivity_px_s)``.

The perspective shifts that correct the estimate's centres take the disc's normal from the
cameras' detections at one time; for the estimate, detections within half a frame of each
other count as one time (a clock off by a fraction of a frame would otherwise leave each camera
alone at its times, its normal guessed, which moved the estimate by up to 0.5 ms).

A turned camera or a focal length also moves its image across the epipolar lines, and the
offset absorbs much of that (a 0.2 deg tilt reads as tens of ms), but not all: only a clock
leaves the pairs as close to their epipolar lines as the detections allow. The offset is taken
as the explanation only where the RMS distance at it is at most ``RESIDUAL_MAX`` times
``noise_px``. On the right rigs and wrong clocks of three renders (640x360, 720p, 1080p) that
ratio was 0.53-0.74; a 0.2-1 deg turn of cam1 or its focal length 3 % off gave 1.1-29, a focal
length 1 % off 0.89-1.85 (below 1 its offset stayed within ``S``).

Where the estimate explains the disagreement and differs from the rig's offset by more than
``SIGNIFICANCE`` S and more than ``FLOOR_FRAMES`` frame intervals, the rig's clock is wrong:
``track`` warns (``rig_time_offset``), re-times that camera's measurements with the measured
offset, and carries the measured offset's own uncertainty into sigma as that camera's clock
error in pixels (``clock_px``: ``S`` times the disc's image speed, / sqrt 2 per coordinate, as
``calibrate time-offset`` adds ``time_px`` to ``rig_error_px``). The measured offset, not the
rig's, because the rig's is off by many ``S`` (its error would stay in the track as a bias
sigma does not hold); its remaining error is one number for the clip, which the rig error
term's slowly varying states (:mod:`tracking.noise_fit`) carry as a correlated error. Elsewhere
the rig's offset is kept and nothing changes.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from typing import Any

from dynamics.userwarnings import warning

from .back_end import centroid_shifts
from .calibrate.files import time_error_px
from .calibrate.time_offset import estimate_offset, image_tracks
from .rig import Rig

#: the image centres' clip-common error across the epipolar lines over the detections'
#: epipolar scatter (RMS over right-rig renders, see the module docstring)
SYSTEMATIC_RATIO = 0.4
#: an offset this many standard deviations from the rig's is a wrong clock
SIGNIFICANCE = 3.0
#: and at least this many frame intervals from it
FLOOR_FRAMES = 0.1
#: search half-width around the rig's offset, s
MAX_OFFSET_S = 0.1
#: the largest RMS epipolar distance at the measured offset, over the detections' noise, for
#: which the offset explains the cameras' disagreement (see the module docstring)
RESIDUAL_MAX = 1.0


@dataclass
class ClockCheck:
    """The clocks of a rig against a clip's measurements.

    Attributes
    ----------
    measurements : list
        The measurements, those of a camera whose offset was applied re-timed (``t`` + shift).
    rig : Rig
        The rig with the applied offsets.
    cameras : dict
        Per camera but the reference: ``estimate_s, std_s`` (``S``, s), ``std_data_s,
        std_systematic_s, systematic_px, rig_s, shift_s, applied, explained, clock_px, pairs,
        rms_px, noise_px, sensitivity_px_ms`` (or ``error`` where no estimate could be made),
        for ``track.json``'s ``consistency.time_offset``.
    warnings : list of dict
        ``rig_time_offset`` entries.
    clock_px : dict
        Per camera, the applied offset's uncertainty as an image error, px per coordinate (0
        where nothing was applied).
    """

    measurements: list
    rig: Rig
    cameras: dict[str, dict[str, Any]] = field(default_factory=dict)
    warnings: list[dict] = field(default_factory=list)
    clock_px: dict[str, float] = field(default_factory=dict)

    @property
    def applied(self) -> bool:
        """True if any camera's offset was replaced by the measured one."""
        return any(c.get("applied") for c in self.cameras.values())

    def summary(self) -> dict[str, Any]:
        """``consistency.time_offset`` of ``track.json``."""
        return {"reference": self.rig.names[0], "cameras": self.cameras,
                "systematic_ratio": SYSTEMATIC_RATIO, "significance": SIGNIFICANCE,
                "floor_frames": FLOOR_FRAMES}


def check_clocks(meas: Sequence[Any], rig: Rig) -> ClockCheck:
    """Each camera's time offset against the rig's first camera, from the measurements.

    Parameters
    ----------
    meas : sequence of Measurement
        2D detections, ``t`` flight time under ``rig``, s.
    rig : Rig
        Two or more cameras.

    Returns
    -------
    ClockCheck
        ``measurements`` and ``rig`` unchanged where every clock agrees (see the module
        docstring).
    """
    out = ClockCheck(measurements=list(meas), rig=rig, clock_px={c.name: 0.0 for c in rig})
    ref = rig.names[0]
    fps = min(c.fps for c in rig)
    # detections within half a frame share the disc's normal for the perspective shift
    shifts = centroid_shifts([replace(m, t=round(m.t * fps) / fps) for m in meas], rig)
    tracks = image_tracks(rig, meas, shifts=shifts)
    new = {}
    for cam in rig.cameras[1:]:
        try:
            r = estimate_offset(rig, tracks, cam.name, reference=ref, max_offset=MAX_OFFSET_S)
        except ValueError as e:  # too few detections that pair up: nothing to check
            out.cameras[cam.name] = {"error": str(e)}
            continue
        # the detections' own epipolar scatter, px (camera B's focal length, as the distances)
        noise = float(0.5 * (cam.K[0, 0] + cam.K[1, 1])) * math.hypot(tracks[ref].noise(rig[ref].fps),
                                                               tracks[cam.name].noise(cam.fps))
        sens = r.sensitivity_px_s
        b = SYSTEMATIC_RATIO * noise
        std_sys = b / sens if sens > 0 and math.isfinite(b) else math.inf
        std = math.hypot(r.std_data, std_sys)
        explained = bool(r.rms_px <= RESIDUAL_MAX * noise)
        applied = bool(explained and abs(r.shift) > SIGNIFICANCE * std
                       and abs(r.shift) > FLOOR_FRAMES / cam.fps)
        clock = time_error_px(meas, r.camera, std) if applied else 0.0
        out.cameras[r.camera] = {
            "estimate_s": r.time_offset, "std_s": std, "std_data_s": r.std_data,
            "std_systematic_s": std_sys, "systematic_px": b, "rig_s": cam.time_offset,
            "shift_s": r.shift, "applied": applied, "clock_px": clock, "pairs": r.pairs,
            "rms_px": r.rms_px, "noise_px": noise, "explained": explained,
            "sensitivity_px_ms": sens / 1000.0}
        if applied:
            new[r.camera] = r.shift
            out.clock_px[r.camera] = clock
            out.warnings.append(warning(
                "rig_time_offset",
                f"{r.camera}'s clock looks {1000 * r.shift:+.1f} +- {1000 * std:.1f} ms off the "
                f"rig's (time_offset {cam.time_offset:+.5f} s, measured {r.time_offset:+.5f} s "
                f"against {ref}): run calibrate time-offset; the track uses the measured offset, "
                f"sigma includes its uncertainty ({clock:.2g} px)",
                camera=r.camera, shift_s=r.shift, std_s=std, time_offset_s=r.time_offset,
                rig_time_offset_s=cam.time_offset, clock_px=clock))
    if new:
        out.measurements = [replace(m, t=m.t + new[m.camera]) if m.camera in new else m for m in meas]
        out.rig = Rig(tuple(c.with_(time_offset=c.time_offset + new.get(c.name, 0.0)) for c in rig),
                      base_dir=rig.base_dir)
    return out
