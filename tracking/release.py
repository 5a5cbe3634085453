"""Where free flight begins in one camera's pixel track: the thrower's release.

Before release the disc is in the hand: swung on an arc of ~0.7 m radius at up to its release
speed, its centripetal acceleration (v^2 / r, ~150 m/s^2 at 10 m/s) is ten times anything it
meets in flight (gravity, lift, drag: ~1-2 g). In the image the difference survives any
projection: fitted over short windows, the held disc's acceleration is far from the flight's.

Method: a quadratic in time is fitted to ``u`` and ``v`` over every window of ``W``
consecutive detections (:data:`WINDOW_S` of footage, 6 to 20 detections: the acceleration's
noise falls as ``W^-2.5``); the flight's acceleration and its scatter are the median and
robust spread over the track's second half (free flight by construction: a throw is filmed for
longer than its swing). A window is *driven* where its acceleration is off the flight's by
more than :data:`K_SIGMA` spreads, by more than three times the flight's own magnitude and,
given the disc's image length ``L``, by more than a flying disc can accelerate at all (twice
:data:`MAX_ACCEL_LENGTHS` lengths / s^2, as :func:`driven`): near a camera the flight's
perspective alone bends the image track far more than it does later. A hold spans the driven
windows (without gaps of more than 5 frames or 0.05 s) from one within the track's first ``W``
(the swing's slow start may not show) to the last one in its first half, at least two, within
:data:`MAX_HOLD_S` of the track's start, followed by ``W`` clean windows; free flight starts
there, refined by extrapolating the flight that follows backwards to the first detection off
it. Tracks of fewer than ``4 W`` windows are taken as flight throughout. A disturbance later
in the flight (a bounce, a partly hidden disc) is not a release.

:func:`flight_start` checks a track's first few detections against the flight extrapolated
back (the held disc a look back reached); :func:`fits_on_flight` puts the known disc's fits
between a hold and the flight to the same test.
"""

from __future__ import annotations

import numpy as np

WINDOW_S = 0.08  # s of detections per acceleration fit (6 to 20 detections)
MAX_ACCEL_LENGTHS = 110.0  # a flying disc's largest image acceleration, its lengths / s^2 (3 g / 0.27 m)
MAX_HOLD_S = 0.4  # s: a swing is shorter (0.29 s at 10 m/s on a 0.7 m arc over 120 degrees)
START_CHECKED = 4  # a track's first detections checked against its flight (flight_start)
START_OFF = 0.08  # of the disc's length: how far off its flight a track's start is cut
K_SIGMA = 8.0  # robust spreads off the flight's acceleration that make a window driven


def window_accelerations(t: np.ndarray, uv: np.ndarray, window: int) -> np.ndarray:
    """Acceleration (px/s^2, per image axis) of a quadratic fitted to each window of
    ``window`` consecutive detections, (n - window + 1, 2); times ``t`` in s, ``uv`` px."""
    n = len(t)
    out = np.empty((max(0, n - window + 1), 2))
    for i in range(len(out)):
        ts = t[i:i + window] - t[i]
        A = np.column_stack([np.ones(window), ts, 0.5 * ts**2])
        coef, *_ = np.linalg.lstsq(A, uv[i:i + window], rcond=None)
        out[i] = coef[2]
    return out


def free_flight_start(t: np.ndarray, uv: np.ndarray, major: np.ndarray | None = None, *,
                      accel_lengths: float = MAX_ACCEL_LENGTHS) -> int:
    """Index of the first detection in free flight (0 when the track starts in flight).

    Parameters
    ----------
    t : (n,) array
        Detection times, s (increasing).
    uv : (n, 2) array
        Detection centres, px.
    major : (n,) array, optional
        The disc's image length per detection, px (without: no bound from the disc's size).
    accel_lengths : float
        A flying disc's largest image acceleration, its lengths / s^2.
    """
    t, uv = np.asarray(t, float), np.asarray(uv, float).reshape(-1, 2)
    if len(t) < 24:
        return 0
    w = int(np.clip(round(WINDOW_S / float(np.median(np.diff(t)))), 6, 20))
    acc = window_accelerations(t, uv, w)
    if len(acc) < 4 * w:
        return 0
    late = acc[len(acc) // 2:]
    ref = np.median(late, axis=0)
    spread = 1.4826 * np.median(np.linalg.norm(late - ref, axis=1))
    off = np.linalg.norm(acc - ref, axis=1)
    driven = (off > K_SIGMA * max(spread, 1e-9)) & (off > 3.0 * np.linalg.norm(ref))
    if major is not None:
        length = np.asarray(major, float)
        bound = np.array([np.nanmedian(length[i:i + w]) for i in range(len(acc))])
        driven &= ~(off <= 2.0 * accel_lengths * bound)  # NaN lengths: no bound
    # a hold is where the track begins: driven windows from near its start (the swing's slow
    # start may not show), the last of them in the first half (a window across a long gap is
    # no evidence either way)
    dt = np.median(np.diff(t))
    near = np.array([np.max(np.diff(t[i:i + w])) < max(6.5 * dt, 0.05) for i in range(len(acc))])
    hot = np.flatnonzero(driven & near)
    if not len(hot) or hot[0] >= w:
        return 0
    early = hot[hot < len(driven) // 2]
    end = int(early[-1]) + 1  # the first window after the hold
    if len(early) < 2 or driven[end:end + w].any() or t[end] - t[0] > MAX_HOLD_S:
        return 0
    return _refine(t, uv, end + w // 2, w)


def flight_start(t: np.ndarray, uv: np.ndarray, major: np.ndarray, *,
                 checked: int = START_CHECKED) -> int:
    """Index of the first of a track's first ``checked`` detections that is on its flight (0
    when they all are): the flight after them (:func:`_refine`, a quadratic fitted to 3
    windows of 10 detections) extrapolated backwards, detection by detection, until one is off
    it by more than 3 sigmas and by more than :data:`START_OFF` of the disc's length (median
    ``major``, px; at least 2 px: a lens's distortion bends a clean track off a quadratic by
    less). A track followed back into the thrower's hand (a held disc measured together with
    the hand or partly hidden by it) is cut where it leaves the flight, however short the
    hold seen. ``t`` (s) and ``uv`` (px) as in :func:`free_flight_start`; tracks of fewer
    than ``checked + 20`` detections are not checked."""
    t, uv = np.asarray(t, float), np.asarray(uv, float).reshape(-1, 2)
    if len(t) < checked + 2 * 10:
        return 0
    return _refine(t, uv, checked, 10, floor_px=_start_floor(major))


def fits_on_flight(t: np.ndarray, uv: np.ndarray, major: np.ndarray, t_fit: np.ndarray,
                   uv_fit: np.ndarray) -> int:
    """Index of the first of the fits ``t_fit``, ``uv_fit`` (s, px; time order, all before
    ``t[0]``) from which on they lie on the flight ``t``, ``uv``, ``major`` (a track's
    detections from its first one in flight, as for :func:`flight_start`): its test, the
    quadratic fitted to the flight's first 3 windows of 10 detections extrapolated backwards,
    fit by fit from the latest, until one is off it by more than 3 sigmas and by more than
    :data:`START_OFF` of the disc's length. ``len(t_fit)`` (none on it) for a flight of fewer
    than 20 detections. A fit is so kept between a hold and the flight's first detection only
    where a measured detection would be."""
    t, uv = np.asarray(t, float), np.asarray(uv, float).reshape(-1, 2)
    t_fit, uv_fit = np.asarray(t_fit, float), np.asarray(uv_fit, float).reshape(-1, 2)
    n = len(t_fit)
    if len(t) < 2 * 10 or not n:
        return n
    return _refine(np.concatenate([t_fit, t]), np.concatenate([uv_fit, uv]), n, 10,
                   floor_px=_start_floor(major))


def _start_floor(major: np.ndarray) -> float:
    """How far off its flight a track's start is cut, px: :data:`START_OFF` of the disc's
    length (median ``major``, px), at least 2 px."""
    floor = max(2.0, START_OFF * float(np.nanmedian(np.asarray(major, float))))
    return floor if np.isfinite(floor) else 2.0


def _refine(t: np.ndarray, uv: np.ndarray, s0: int, w: int, *, floor_px: float = 0.0) -> int:
    """First detection consistent with the flight after ``s0``: a quadratic fitted to the
    ``3 w`` detections from ``s0`` is extrapolated backwards, detection by detection, until
    one is off it by more than 3 sigmas (its residual scatter and the extrapolation's) and by
    more than ``floor_px``."""
    sl = slice(s0, min(len(t), s0 + 3 * w))
    ts = t[sl] - t[s0]
    A = np.column_stack([np.ones(len(ts)), ts, 0.5 * ts**2])
    coef, *_ = np.linalg.lstsq(A, uv[sl], rcond=None)
    dof = max(1, len(ts) - 3)
    sigma = max(float(np.sqrt(np.sum((uv[sl] - A @ coef) ** 2) / (2 * dof))), 0.05)
    cov = np.linalg.inv(A.T @ A)
    k = s0
    while k > 0:
        tk = t[k - 1] - t[s0]
        a = np.array([1.0, tk, 0.5 * tk * tk])
        s_pred = sigma * np.sqrt(1.0 + a @ cov @ a)
        if np.linalg.norm(uv[k - 1] - a @ coef) > max(3.0 * s_pred * np.sqrt(2.0), floor_px):
            break
        k -= 1
    return k


def driven(t: np.ndarray, uv: np.ndarray, major: float, *,
           accel_lengths: float = MAX_ACCEL_LENGTHS) -> bool:
    """Whether a pixel track accelerates more than a flying disc can: a hand's swing or a body
    the association followed, not a flight.

    A disc's major axis is its diameter ``d`` at its range ``Z`` (``f d / Z`` px, however
    tilted), so an acceleration of ``a`` m/s^2 across the view is at most ``a / d`` of its
    lengths per s^2 in the image; a flight's (gravity, lift, drag) stays under 3 g,
    ``accel_lengths`` (110 for a 0.27 m disc). The swing's centripetal acceleration is ~15 g.
    Driven: the acceleration of a quadratic fitted to the track (the median over windows of
    :data:`WINDOW_S` for a long track: a bounce moves only a few) exceeds twice the bound by
    three of its standard errors (from the fit's residuals).

    Parameters
    ----------
    t, uv : arrays
        Detection times (s, increasing) and centres (px), as for :func:`free_flight_start`.
    major : float
        The disc's length in the image, px (median major axis).
    """
    t, uv = np.asarray(t, float), np.asarray(uv, float).reshape(-1, 2)
    n = len(t)
    if n < 5 or not np.isfinite(major) or major <= 0:
        return False
    w = int(np.clip(round(WINDOW_S / float(np.median(np.diff(t)))), 6, 20))
    starts = [0] if n < 2 * w else range(0, n - w + 1, max(1, w // 2))
    size = n if n < 2 * w else w
    excess = []
    for i in starts:
        ts = t[i:i + size] - t[i]
        A = np.column_stack([np.ones(size), ts, 0.5 * ts**2])
        coef, *_ = np.linalg.lstsq(A, uv[i:i + size], rcond=None)
        res = uv[i:i + size] - A @ coef
        sigma = float(np.sqrt(np.sum(res**2) / (2 * max(1, size - 3))))
        sigma_a = max(sigma, 0.1) * float(np.sqrt(np.linalg.inv(A.T @ A)[2, 2]))
        excess.append(float(np.hypot(*coef[2])) - 3.0 * sigma_a)
    return float(np.median(excess)) > 2.0 * accel_lengths * major
