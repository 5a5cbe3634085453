"""Association of per-frame blobs into one disc track per camera, gated by a pixel Kalman filter.

Each camera is tracked in the image with a constant-acceleration Kalman filter (filterpy) on
``(u, v)``.

Search mode (no lock): the frame's coarse candidates (:mod:`tracking.candidates`), ranked, and
at most :data:`MAX_MEASURED` sub-pixel measurements per frame; every disc-like blob that is
most of its coarse component (not a part of a person) starts or extends a hypothesis. A
hypothesis (:class:`tracking.hypothesis.Hypothesis`) is confirmed as the disc after
:data:`CONFIRM_HITS` gated hits (the fourth and later ones tests of the constant-acceleration
prediction: a limb or a shadow that jerks about fails them) that move at least
:data:`MIN_SPEED_PX` per frame between any two of them (a ghost of the background, a flag, a
limb that stops does not move), turning by less than 60 degrees between steps (a flickering
speck or a swinging arm turns back), fast for their size (:func:`min_relative_speed`: a walking
person's head is not), with a consistent size; among several the one with the largest score
(contrast x sqrt(area)) wins, the disc rather than its shadow.

On confirmation the track is followed backwards through the last :data:`BACKTRACK`
frames of the search (the disc beside the thrower's hand right after release, or too faint
for the whole-frame search, is found where the track says it was). Once the lock has
:data:`DEEP_FIT` detections (or ends), the tracklet is followed backwards again from them,
through the frames without a detection before it (:data:`DEEP_FRAMES` kept), coasting over a
person who hid the disc for up to :data:`COAST_S`, and ending at the held disc: the deep
look back (a camera facing the thrower sees the disc fly off in front of the thrower's
body, where the search never confirms it).

After each look back, the frames it looked through before every measured detection of the
tracklet that has none before it are walked backwards with the known disc's fit
(:mod:`tracking.fit_walk`), then those after every one that has none after it forwards: beside
the follow-through hand, and beside a person about to hide the disc, no blob of it is measured.
When a lock is lost (and at the clip's end) the frames after its last detection are walked
forwards the same way. The fits enter neither the look backs nor the lock nor the choice of the
flight; :meth:`DiscAssociator.finish` chooses the flight (:mod:`tracking.flight_choice`) and
adds those within :data:`tracking.fit_walk.FIT_GATE_PX` of the measured flight's polynomial,
none before a hold's last detection and between it and the flight's first only those on the
flight (:func:`tracking.release.fits_on_flight`).

Locked mode: detection runs at full resolution only in a region of interest around the
prediction; a blob is accepted if its Mahalanobis distance ``d^2 = r^T S^-1 r`` is inside the
gate (chi-square, 2 dof), its size agrees with the track's and its colour with the disc's
learned colour; outside the gate but within :data:`WIDE_GATE_CHI2`, the one blob of the disc's
size and colour is taken as a manoeuvre (a bounce, the release) and the filter's motion
estimate is widened. A lock is dropped after ``max_misses`` frames without an accepted blob (the
disc left the view or is hidden): a gap; and when what it follows stops flying (slower than
half the confirmation's relative speed, or more than two manoeuvres, over the last
:data:`tracking.hypothesis.FLYING_WINDOW` detections).

The measurement noise of the gate grows with the blob (``max(sigma_px, 0.03 major)``): the
centroid of a large, blurred, irregular blob on real footage wanders by a few pixels.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import replace

from .background import Foreground
from .camera_track import CameraTrack
from .candidates import BLUR_ALLOWANCE, box_around, coarse_candidates
from .detect import Blob, measure_blobs
from .fit_walk import fit_gaps, fitted
from .flight_choice import choose_flight
from .hypothesis import (
    CONFIRM_HITS,
    GATE_CHI2,
    MIN_SPEED_PX,
    SIZE_TOL,
    Detection,
    Hypothesis,
)
from .release import MAX_ACCEL_LENGTHS
from .tracklets import extrapolated, link_tolerance

WIDE_GATE_CHI2 = 100.0  # locked: a lone blob of the disc's size and colour within 10 sigma
MIN_DISC_SPEED = 4.0  # m/s: slower than this a blob is not taken for a flying disc
MIN_OF_COMPONENT = 0.5  # a search blob's major axis over its coarse component's extent
MAX_TENTATIVE = 12  # hypotheses followed at once in search mode
MAX_CANDIDATES = 8  # coarse candidates measured per frame in search mode
MAX_MEASURED = 12  # sub-pixel blob measurements per frame (the expensive step)
FALLBACK_SIZE_TOL = 0.25  # the same for the second looks (lower thresholds, colour key)
LOCKED_SENSITIVITY = 0.5  # threshold scale of the second look for a faint disc where expected
BACKTRACK = 30  # search-mode frames kept to look back from a newly confirmed track
DEEP_FRAMES = 64  # frames without a detection kept for a tracklet's deep look back (at 1080p
# each frame's decoded planes are ~3.1 MB: ~200 MB per camera)
DEEP_FIT = 24  # a tracklet's first detections its deep look back starts from
COAST_S = 0.3  # s: the deep look back goes on without a blob this long until it finds one
HELD_SHORT = 0.1  # -log(major / track's): a disc this much shorter is not taken by the deep look
# back, and two in a row end it (the hand that still holds the disc hides part of it)
SEARCH_MISSES = 1  # frames a search hypothesis may go without a blob (the disc unmeasured)
JUNK_FRAMES = 12  # frames a place where something failed to fly is measured last
JUNK_PX = 6.0  # px: the least radius of such a place
KEY_BRIDGE_PX = 11  # px: the last keyed look closes its outline over gaps this wide (a thin
# disc flying back through where it was held while the background model's samples were taken)


def min_relative_speed(diameter: float, *, min_speed: float = MIN_DISC_SPEED) -> float:
    """Image speed in blob lengths per second below which a blob is not a flying disc, 1/s.

    A disc of diameter ``d`` (m) at range ``Z`` flying at ``v`` (m/s) across the view moves
    ``f v / Z`` px/s while its major axis is at most ``f d / Z`` px: at least ``v / d`` of its
    lengths per second, ``0.7 v / d`` allowing a flight 45 degrees off the image plane. A
    walking person's head (0.2 m at 1.5 m/s) makes ~7.5, a disc thrown at 4 m/s or more
    ~10.4 (the default) and up.
    """
    return 0.7 * min_speed / diameter


class DiscAssociator:
    """Feed frames in time order; collects the disc's detections for one camera.

    Parameters
    ----------
    camera_name : str
    size_range : (float, float)
        Plausible full major axis of the disc, px (from the rig and a range of distances, or
        ``--disc-px``).
    sigma_px, q_px : float
        Smallest pixel noise (px) and white-jerk spectral density (px^2/s^5) of the gating
        filter.
    max_misses : int
        Frames without a gated blob after which the lock is dropped.
    min_rel_speed : float
        Image speed, in the blob's own lengths per second, a hypothesis must reach to be
        confirmed (:func:`min_relative_speed`).
    max_accel : float
        Largest image acceleration of the disc in flight, its own lengths per s^2
        (:func:`tracking.release.driven`): a tracklet that accelerates more is not kept.
    """

    def __init__(self, camera_name: str, *, size_range: tuple[float, float] = (4.0, 1e9),
                 sigma_px: float = 1.0, q_px: float = 1e7, max_misses: int = 6,
                 min_rel_speed: float = 0.0, max_accel: float = MAX_ACCEL_LENGTHS) -> None:
        self.min_rel_speed = float(min_rel_speed)
        self.max_accel = float(max_accel)
        self.result = CameraTrack(camera=camera_name)
        self.size_range = size_range
        self.sigma_px, self.q_px, self.max_misses = sigma_px, q_px, max_misses
        self.locked: Hypothesis | None = None
        self.tentative: list[Hypothesis] = []
        self._budget = MAX_MEASURED
        self._recent: deque[tuple[int, float, Foreground]] = deque(maxlen=BACKTRACK)
        # every frame without a detection, for the deep look back of the next tracklet, and the
        # frames before the current tracklet's first detection it has still to look through
        self._undetected: deque[tuple[int, float, Foreground]] = deque(maxlen=DEEP_FRAMES)
        self._pending: list[tuple[int, float, Foreground]] = []
        self._released = -1  # the first frame after a held disc a deep look back stopped at
        self._junk: deque[tuple[int, float, float, float]] = deque()  # (frame, u, v, radius)
        self._tracklet = 0
        self._stopped: set[int] = set()  # tracklets whose lock was dropped for not flying

    # ------------------------------------------------------------------ per frame
    def process(self, index: int, t: float, fg: Foreground) -> None:
        """Detect and associate in one frame (``t`` flight time, s)."""
        self.result.frames_read += 1
        self.result.last_frame = index
        self._budget = MAX_MEASURED
        lock = self.locked
        if lock is not None:
            self._process_locked(index, t, fg)
        else:
            self._process_search(index, t, fg)
        if not (self.result.detections and self.result.detections[-1].frame == index):
            self._undetected.append((index, t, fg))
        if lock is not None and self.locked is None and lock.misses:
            self._fit_ahead()  # the lock lost (a person hides the disc, or it left the view)
        if self._pending and (self.locked is None or len(self.locked.dets) >= DEEP_FIT):
            self._deep_look_back()  # enough of the tracklet to extrapolate, or its lock ended
        used = MAX_MEASURED - self._budget
        self.result.measured += used
        self.result.max_measured = max(self.result.max_measured, used)

    def _blobs(self, fg: Foreground, box, *, size_range=None, sensitivity: float = 1.0,
               split: bool = False, key=None, bridge: int = 0) -> list[Blob]:
        """Measured blobs in ``box`` within the per-frame budget, border blobs left out."""
        if self._budget <= 0:
            self.result.skipped_candidates += 1
            return []
        lo, hi = size_range or self.size_range
        blobs = measure_blobs(fg, box, min_major=lo, max_major=hi, max_blobs=self._budget,
                              sensitivity=sensitivity, split=split, key=key, bridge=bridge)
        self._budget -= len(blobs)
        good = [b for b in blobs if not b.touches_border]
        self.result.rejected_blobs += len(blobs) - len(good)
        return good

    def _process_locked(self, index: int, t: float, fg: Foreground) -> None:
        h = self.locked
        h.predict(t)
        best = self._find(h, fg)
        if best is not None:
            h.accept(Detection(index, t, best, self._tracklet))
            self.result.detections.append(h.dets[-1])
            if not h.still_flying(self.min_rel_speed):
                # what the lock follows has slowed to a walk or keeps jerking about: not a
                # disc in flight (a person's hand confirmed by a fast swing); search again
                self.locked, self.tentative = None, []
                self._stopped.add(self._tracklet)
            return
        h.misses += 1
        if h.misses >= self.max_misses:
            self.locked = None  # lost: the disc is searched for again
            self.tentative = []

    def _find(self, h: Hypothesis, fg: Foreground, *, manoeuvre: bool = True,
              near: tuple[float, float, float] | None = None) -> Blob | None:
        """The disc near a followed hypothesis' prediction (after ``h.predict``), or None.

        Measured at full resolution in a region of interest around the prediction (or within
        ``near = (u, v, radius)``, px, where that is all that may be taken: then only with the
        full thresholds and with the key, as the whole disc after a coast is), for the track's
        own size (a person the disc passes is not measured), with blobs that are not
        ellipse-like split by contrast class (the disc touching the thrower's hand).
        """
        u, v, radius = near or (*h.kf.x[:2], h.gate_radius())
        half = radius + 0.75 * h.major + 6.0
        ref = h.major
        size = (ref * math.exp(-SIZE_TOL), ref * math.exp(SIZE_TOL)) if math.isfinite(ref) else None
        key = h.chroma()
        passes = [(1.0, None, 0), (LOCKED_SENSITIVITY, None, 0)]
        if key:
            passes.append((LOCKED_SENSITIVITY, key, 0))
            passes.append((LOCKED_SENSITIVITY, key, KEY_BRIDGE_PX))
        if near is not None:  # after a coast the whole disc: no look at half thresholds or bridged
            passes = passes[::2]
        for n, (sensitivity, k, bridge) in enumerate(passes):
            # a faint disc (its contrast near the threshold) is looked for again with lower
            # thresholds: in the small region where it is expected, a few false pixels are
            # harmless; then by its learned colour alone (beside a hand of another colour),
            # last with the keyed outline closed over gaps of KEY_BRIDGE_PX (the disc cut in
            # two where the background model saw it held). These second looks take only a blob
            # inside the gate and close to the track's size
            blobs = self._blobs(fg, box_around(u, v, half), size_range=size,
                                sensitivity=sensitivity, split=True, key=k, bridge=bridge)
            if n:
                blobs = [b for b in blobs if h.size_ok(b, tol=FALLBACK_SIZE_TOL)]
            best = self._choose(h, blobs, manoeuvre=manoeuvre and n == 0)
            self.result.rejected_blobs += len(blobs) - (best is not None)
            if best is not None:
                return best
        return None

    def _look_back(self, dets: list[Detection], frames, *, deep: bool = False,
                   coast_s: float = 0.0) -> list[Detection]:
        """Detections in the frames before ``dets[0]`` (a track's first detections, in frame
        order), found by following them backwards in time through ``frames`` ((index, t,
        Foreground), in time order): the disc was there, but beside the thrower's hand, in
        front of the thrower or too faint for the whole-frame search. Only blobs inside the
        gate are taken (no manoeuvre: the release, seen backwards, is where the disc's motion
        ends and the hand's begins); after a frame without a blob, only within
        :data:`FALLBACK_SIZE_TOL` of the track's size (:meth:`Hypothesis.size_ok`: the gate
        grown by the misses reaches the follow-through hand, and its pieces beside the disc
        pass the lock's ``SIZE_TOL``). The look ends after ``max_misses`` frames in a row
        without a blob; with ``coast_s`` > 0 it goes on without one for up to ``coast_s`` (s)
        before the first detection it finds (a person hid the disc). ``deep`` (the deep look
        back): ``frames`` may have holes (frames with detections of another tracklet, frames
        no longer kept), and the look ends at the first; a blob shorter than the track by more
        than :data:`HELD_SHORT` is not taken, and two in a row right before a detection end
        the look (the disc partly hidden by the hand that still holds it: the release, seen
        backwards; ``_released`` keeps the frame after them); after ``max_misses`` misses the
        disc is looked for only within :func:`tracking.tracklets.link_tolerance` of ``dets``'
        polynomial extrapolated back (:func:`tracking.tracklets.extrapolated`), and the blobs
        before the one found there are compared with its length, not with ``dets``' (the
        disc's range, and so its image length, changed over the coast). Each looked-back
        frame has its own measurement budget."""
        first = dets[0]
        back = Hypothesis.through(dets[::-1], step=-1, sigma_px=self.sigma_px, q_px=self.q_px)
        found: list[Detection] = []
        expected = first.frame - 1
        held_from = None  # the first frame after a shorter disc just before a detection
        for index, t, fg in reversed(frames):
            if index >= first.frame:
                continue
            if deep:
                if index != expected:
                    break
                expected -= 1
            back.predict(-t)
            self._budget = MAX_MEASURED
            # after a coast only the whole disc within the tracklets' link tolerance of the
            # tracklet's quadratic extrapolated back is taken: only there is it looked for
            coasted = deep and back.misses >= self.max_misses
            near = ((*extrapolated(dets, t), link_tolerance(back.major, first.t - t))
                    if coasted else None)
            blob = self._find(back, fg, manoeuvre=False, near=near)
            self.result.lookback_measured += MAX_MEASURED - self._budget
            if deep and blob is not None:
                short = math.log(blob.major / back.major) < -HELD_SHORT
                if short and held_from is not None:
                    # two frames in a row before a detection shorter than the flying disc:
                    # part of it hidden by the hand that holds it (the release, seen backwards)
                    self._released = max(self._released, held_from)
                    break
                held_from = found[-1].frame if short and found and back.misses == 0 else None
                if short or (coasted and not math.hypot(blob.u - near[0], blob.v - near[1]) < near[2]):
                    blob = None
            elif deep:
                held_from = None
            if blob is not None and back.misses and not back.size_ok(blob, tol=FALLBACK_SIZE_TOL):
                blob = None  # a piece of the hand beside the disc, taken in the gate grown by misses
            if blob is None:
                back.misses += 1
                coasting = not found and first.t - t <= coast_s
                if back.misses >= self.max_misses and not coasting:
                    break
                continue
            back.accept(Detection(index, -t, blob))
            if coasted:
                # the disc found after a coast is the length the blobs before it are compared
                # with, not the tracklet's beyond the coast: its range, and so its image
                # length, changed over the coast
                back.majors[:] = [blob.major]
            found.append(Detection(index, t, blob))
        return found[::-1]

    def _deep_look_back(self) -> None:
        """Follow the current tracklet backwards from its first :data:`DEEP_FIT` detections
        through the frames without a detection before it (:data:`DEEP_FRAMES` at most, kept
        since the tracklet before it), coasting over up to :data:`COAST_S` without a blob: a
        camera facing the thrower sees the disc fly off in front of the thrower's body (part
        of the thrower's foreground, never a search candidate) and a person may hide it after
        that, so the search confirms it only later."""
        frames, self._pending = self._pending, []
        own = sorted((d for d in self.result.detections if d.tracklet == self._tracklet),
                     key=lambda d: d.frame)
        if not own or not frames:
            return
        budget = self._budget
        fit = [d for d in own if not fitted(d)][:DEEP_FIT]
        found = self._look_back(fit, frames, deep=True, coast_s=COAST_S)
        found = sorted(found + self._fit_gaps(found + own, frames), key=lambda d: d.frame)
        self._budget = budget
        if not found:
            return
        found = [replace(d, tracklet=self._tracklet) for d in found]
        self.result.detections.extend(found)

    def _fit_gaps(self, dets: list[Detection], frames, *, back: bool = True) -> list[Detection]:
        """The walks of fits (:func:`tracking.fit_walk.fit_gaps`, from up to :data:`DEEP_FIT`
        measured detections) through ``frames``: back before ``dets``' measured detections
        without one before them (with ``back``), then forward after those without one after
        them, up to the frames the walks back fitted."""
        def walk(have: list[Detection], step: int) -> list[Detection]:
            return fit_gaps(have, frames, n_from=DEEP_FIT, sigma_px=self.sigma_px, q_px=self.q_px,
                            sensitivity=LOCKED_SENSITIVITY, step=step)
        behind = walk(dets, -1) if back else []
        return behind + walk(dets + behind, 1)

    def _fit_ahead(self) -> None:
        """The walk of fits forward (:meth:`_fit_gaps`) from the current tracklet's last
        detection through the frames after it (all without a detection, kept since its
        confirmation: :data:`DEEP_FRAMES` at most), when its lock is lost or the clip ends
        (beside a person about to hide it the disc's outline merges with the person's). The
        frames the lock coasted through before it took the disc again are not walked."""
        own = [d for d in self.result.detections if d.tracklet == self._tracklet]
        if not own:
            return
        last = max(d.frame for d in own)
        fits = self._fit_gaps(own, [f for f in self._undetected if f[0] > last], back=False)
        self.result.detections.extend(replace(d, tracklet=self._tracklet) for d in fits)

    @staticmethod
    def _choose(h: Hypothesis, blobs: list[Blob], *, manoeuvre: bool = True) -> Blob | None:
        """The blob the locked track takes: the gated one of the disc's size and colour
        nearest the prediction, else the only one of them within the wide gate (a manoeuvre:
        a bounce, a gust, the filter's acceleration still settling; the motion is re-learnt
        from it on)."""
        like = [(h.innovation(b), i) for i, b in enumerate(blobs) if h.size_ok(b) and h.colour_ok(b)]
        gated = [c for c in like if c[0] < GATE_CHI2]
        if gated:
            return blobs[min(gated)[1]]
        wide = [c for c in like if c[0] < WIDE_GATE_CHI2]
        if manoeuvre and len(wide) == 1:
            h.manoeuvre()
            return blobs[wide[0][1]]
        return None

    def _process_search(self, index: int, t: float, fg: Foreground) -> None:
        self._recent.append((index, t, fg))
        for h in self.tentative:
            h.predict(t)
        # (a hypothesis of one detection has no prediction yet: its second blob is among the
        # frame's best candidates or it ends)
        near = [(float(h.kf.x[0]), float(h.kf.x[1]), h.gate_radius())
                for h in self.tentative if len(h.dets) > 1]
        while self._junk and self._junk[0][0] < index - JUNK_FRAMES:
            self._junk.popleft()
        cands, n_all = coarse_candidates(fg, size_range=self.size_range, near=near,
                                         avoid=[j[1:] for j in self._junk],
                                         max_candidates=MAX_CANDIDATES)
        self.result.skipped_candidates += n_all - len(cands)
        blobs: list[Blob] = []
        lo, hi = self.size_range
        for c in cands:
            # a blob must be most of its coarse component: a sliver of a person's outline, a
            # hand or a face is part of something larger, a flying disc is on its own
            least = max(lo, MIN_OF_COMPONENT * c.extent - 2 * fg.bg.low_scale)
            blobs.extend(self._blobs(fg, c.box, size_range=(least, BLUR_ALLOWANCE * hi)))
        used: set[int] = set()
        # the longest hypotheses choose first
        for h in sorted(self.tentative, key=lambda h: -len(h.dets)):
            cand = [(h.innovation(b), i) for i, b in enumerate(blobs)
                    if i not in used and h.size_ok(b)]
            cand = [c for c in cand if c[0] < GATE_CHI2 or len(h.dets) == 1]
            if len(h.dets) == 1:  # second point: any plausible displacement (< 3 majors / frame)
                cand = [c for c in cand if math.hypot(blobs[c[1]].u - h.kf.x[0],
                                                      blobs[c[1]].v - h.kf.x[1]) < 3 * h.major + 10]
            if cand:
                _, i = min(cand)
                used.add(i)
                h.accept(Detection(index, t, blobs[i]))
            else:
                h.misses += 1
        # a hypothesis that missed more than once, or can no longer be confirmed, ends; where
        # it failed to fly is remembered for a while (its blob is measured last from then on)
        kept = []
        for h in self.tentative:
            if h.misses > SEARCH_MISSES:
                continue
            if h.viable(self.min_rel_speed):
                kept.append(h)
                continue
            b = h.dets[-1].blob
            self._junk.append((index, b.u, b.v, max(JUNK_PX, 0.5 * b.major)))
        self.tentative = kept
        for i, b in enumerate(blobs):
            if i not in used and len(self.tentative) < MAX_TENTATIVE:
                self.tentative.append(Hypothesis(Detection(index, t, b), sigma_px=self.sigma_px,
                                                  q_px=self.q_px))
        # a flying disc moves: a blob that stays put (a person's limb, a flag, a ghost of the
        # background) is not confirmed; among the moving ones the strongest wins
        confirmed = [h for h in self.tentative
                     if len(h.dets) >= CONFIRM_HITS and h.misses == 0 and h.speed() >= MIN_SPEED_PX
                     and h.straight() and h.relative_speed() >= self.min_rel_speed]
        if confirmed:
            h = max(confirmed, key=lambda h: h.score())
            self.locked, self.tentative = h, []
            used = MAX_MEASURED - self._budget
            earlier = self._look_back(h.dets, self._recent)
            earlier = sorted(earlier + self._fit_gaps(earlier + h.dets, self._recent),
                             key=lambda d: d.frame)
            self._budget = MAX_MEASURED - used
            self._recent.clear()
            self._tracklet += 1
            dets = [replace(d, tracklet=self._tracklet) for d in earlier + h.dets]
            self.result.detections.extend(dets)
            start = min(d.frame for d in dets if not fitted(d))  # the deep look back's
            self._pending = [f for f in self._undetected if f[0] < start]
            self._undetected.clear()

    def finish(self) -> CameraTrack:
        """Keep the flight's chain of tracklets without jumps off it
        (:mod:`tracking.tracklets`) with its fits, and return the camera's track."""
        if self.locked is not None:
            self._fit_ahead()
        if self._pending:
            self._deep_look_back()
        flight, held, dropped = choose_flight(self.result.detections, max_accel=self.max_accel,
                                              released=self._released, stopped=self._stopped,
                                              n_near=DEEP_FIT)
        self.result.detections, self.result.dropped_tracklets = flight, dropped
        self.result.held.extend(held)
        return self.result

