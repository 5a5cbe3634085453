"""The flight chosen from one camera's tracklets at the end of the clip, and its fits added.

Each tracklet's hold is split off (:func:`tracking.release.free_flight_start`, else
:func:`tracking.release.flight_start` on its first detections: the held disc a look back
reached), and a tracklet that accelerates as no flying disc can (a hand's swing, a body
followed: :func:`tracking.release.driven`) is dropped; so are tracklets that end before the
release a deep look back saw and stopped ones no later tracklet continues
(:func:`tracking.tracklets.drop_stopped`); then the longest chain of tracklets that continue
each other without single jumps off it (:mod:`tracking.tracklets`). All of this is of the
measured detections alone. The known disc's fits of the chain's own tracklets are added
afterwards (:func:`tracking.fit_walk.with_fits`): none before a hold's last detection, and
between it and the flight's first only those on the flight
(:func:`tracking.release.fits_on_flight`), none before the deep look back's release.
"""

from __future__ import annotations

import numpy as np

from .fit_walk import fitted, with_fits
from .hypothesis import Detection, median
from .release import driven, fits_on_flight, flight_start, free_flight_start
from .tracklets import drop_jumps, drop_stopped, flight_chain

__all__ = ["choose_flight"]


def choose_flight(detections: list[Detection], *, max_accel: float, released: int,
                  stopped: set[int], n_near: int
                  ) -> tuple[list[Detection], list[Detection], int]:
    """The flight of one camera's ``detections`` (measured and fitted, any order).

    Parameters
    ----------
    detections : list of Detection
        Every detection of the clip with its tracklet (fits: ``minor`` nan).
    max_accel : float
        A flying disc's largest image acceleration, its own lengths / s^2.
    released : int
        The first frame after a held disc a deep look back stopped at (-1: none): no flight
        ends before it, no fit is before it.
    stopped : set of int
        Tracklets whose lock was dropped because what they followed stopped flying.
    n_near : int
        Measured detections a fit's polynomial of the flight is fitted to
        (:func:`tracking.fit_walk.with_fits`).

    Returns
    -------
    flight : list of Detection
        The flight's detections in frame order, fits included.
    held : list of Detection
        The tracklets' holds (the disc in the hand), not in ``flight``.
    dropped : int
        Measured detections neither in the flight nor held.
    """
    dets = sorted(detections, key=lambda d: d.frame)
    fits = [d for d in dets if fitted(d)]
    dets = [d for d in dets if not fitted(d)]
    pieces: dict[int, list[Detection]] = {}
    for d in dets:
        pieces.setdefault(d.tracklet, []).append(d)
    flights, held = [], []
    for piece in sorted(pieces.values(), key=lambda p: p[0].frame):
        # a tracklet that begins in the hand: its hold is not flight; one that accelerates
        # as no flying disc can (a hand's swing, a body followed) is not the disc's
        t, uv = np.array([d.t for d in piece]), np.array([[d.blob.u, d.blob.v] for d in piece])
        major = np.array([d.blob.major for d in piece])
        k = free_flight_start(t, uv, major, accel_lengths=max_accel) or flight_start(t, uv, major)
        if k:  # no fit before a hold's end (the disc beside the hand may still be held);
            # between its last detection and the flight's first only those on the flight
            own = piece[0].tracklet
            between = [f for f in fits if f.tracklet == own
                       and piece[k - 1].frame < f.frame < piece[k].frame]
            j = fits_on_flight(t[k:], uv[k:], major[k:], np.array([f.t for f in between]),
                               np.array([[f.blob.u, f.blob.v] for f in between]))
            keep = {f.frame for f in between[j:]}
            fits = [f for f in fits if f.tracklet != own or f.frame > piece[k].frame
                    or f.frame in keep]
        held.extend(piece[:k])
        if not driven(t[k:], uv[k:], median([d.blob.major for d in piece[k:]]),
                      accel_lengths=max_accel):
            flights.append(piece[k:])
    # the deep look back saw the disc still in the hand before this frame: no flight there
    flights = [p for p in flights if p[-1].frame >= released]
    flights = drop_stopped(flights, [p[0].tracklet in stopped for p in flights])
    kept = drop_jumps(flight_chain(flights))
    flight = with_fits(kept, [f for f in fits if f.frame >= released], n_near=n_near)
    return flight, held, len(dets) - len(kept) - len(held)
