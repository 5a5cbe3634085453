"""``track``: follow the disc in video and write its 3D track with honest sigma.

Examples::

    track cam0.mp4 cam1.mp4 --rig rig.json --out run1
    track --rig rig.json --out run1                 # videos named in the rig
    track --example                                 # the built-in example footage
    track --detections dets.csv --rig rig.json --out run2 [--fps 120]
"""

from __future__ import annotations

import argparse
import sys
import warnings
from pathlib import Path

from dynamics.cliutil import Parser, run_main
from dynamics.userwarnings import print_warnings


def _parser() -> argparse.ArgumentParser:
    p = Parser(
        prog="track", description="Track a flying disc in video: detection, 3D recovery from a "
        "calibrated rig, Kalman/RTS smoothing with noise estimated from the data.")
    p.add_argument("videos", nargs="*", metavar="VIDEO",
                   help="one video per rig camera, in rig order (default: the rig's videos)")
    p.add_argument("--rig", help="rig JSON (cameras: K, dist, R, t, fps, ...); without it only the "
                   "pixel track is written")
    p.add_argument("--out", help="output folder (default: ./track_out, or ./track_example)")
    p.add_argument("--example", action="store_true", help="track the built-in example footage")
    p.add_argument("--detections", metavar="FILE",
                   help="2D detections CSV (measurements.csv layout: t,camera,u,v required) instead "
                   "of videos")
    p.add_argument("--fps", type=float, help="frame rate for frame-indexed --detections, frames/s")
    p.add_argument("--seed", type=int, default=0, help="random seed (used by --fit)")
    p.add_argument("--overwrite", action="store_true", help="replace an existing output folder")
    p.add_argument("--fit", action="store_true", help="fit the aerodynamic model to the track "
                   "(needs the inference package)")
    p.add_argument("--attitude", action="store_true", help="with --fit: fit the measured "
                   "attitude (phi, theta) too (on rendered footage the moments' coverage is in its "
                   "band but CM0, CMa lean one way: docs/attitude.md)")
    p.add_argument("--no-rrd", action="store_true", help="skip track.rrd")
    p.add_argument("--disc-px", metavar="MIN:MAX", help="the disc's plausible full length in the "
                   "video(s), px (e.g. 20:90; default: from the rig, 2-150 m away, or from the "
                   "image size)")
    p.add_argument("--size-systematic", type=float, default=None, metavar="FRACTION",
                   help="single camera: relative error of the disc's apparent size common to the "
                   "clip, in every sigma (default 0.03)")
    p.add_argument("--rig-error", type=float, default=None, metavar="PX",
                   help="two or more cameras: the rig's calibration error (px per camera "
                   "coordinate, e.g. its reprojection RMS) that sigma includes at least (default: "
                   "the RMS of the rig's rig_error_px, which calibrate pose writes, and what the "
                   "cameras' disagreement shows)")
    return p


def _disc_px(text: str | None) -> tuple[float, float] | None:
    """``MIN:MAX`` (px) -> (MIN, MAX); checked by :func:`tracking.track`."""
    if text is None:
        return None
    try:
        lo, hi = (float(x) for x in text.split(":"))
    except ValueError:
        raise ValueError(f"--disc-px must be MIN:MAX in px (e.g. 20:90), got {text!r}") from None
    return lo, hi


def _run(args: argparse.Namespace) -> int:
    from .pipeline import track

    videos = list(args.videos)
    rig = args.rig
    out = args.out
    if args.example:
        if videos or args.detections:
            raise ValueError("--example takes no VIDEO or --detections")
        try:
            from synthetic_video import example_dir
        except ImportError:
            raise ValueError("--example needs synthetic_video.example_dir (built-in footage)") from None
        ex = Path(example_dir())
        if not (ex / "rig.json").is_file():
            raise ValueError(f"the built-in example footage is missing ({ex / 'rig.json'})")
        rig = rig or ex / "rig.json"
        out = out or "track_example"
    extra = None
    if args.attitude and not args.fit:
        raise ValueError("--attitude goes with --fit (the track always measures the attitude)")
    if args.fit:
        try:
            from inference import run_fit
        except ImportError:
            raise ValueError("--fit needs the inference package (inference.run_fit)") from None

        def extra(track_result, folder: Path, rec) -> None:
            # Footage mode: the fit goes into the same output folder (fit/) and the same
            # recording (track.rrd) as the track, before the folder is renamed into place.
            # Its warnings are printed here, except the track's own (the track prints those).
            with warnings.catch_warnings(record=True) as caught:
                warnings.simplefilter("always", RuntimeWarning)
                post = run_fit(track_result, out_dir=folder / "fit", recording=rec,
                               seed=args.seed, progress=True, attitude=args.attitude)
            print_warnings(post.warnings, caught, skip_source="track")
    out = out or "track_out"
    tr = track(videos, rig=rig, out=out, progress=True, detections=args.detections, fps=args.fps,
               overwrite=args.overwrite, recording=not args.no_rrd, extra=extra,
               disc_px=_disc_px(args.disc_px),
               **({} if args.size_systematic is None else {"size_systematic": args.size_systematic}),
               **({} if args.rig_error is None else {"rig_error": args.rig_error}))
    s = tr.summary
    print_warnings(s.get("warnings", []))
    if s.get("mode") == "pixels":
        print(f"note: {s['message']}", file=sys.stderr)
        print(f"wrote {out}: pixel track of {s['detections_total']} detections")
        return 0
    print(f"wrote {out}: {len(tr)} samples, {len(tr.raw_t)} raw 3D points, "
          f"rms reprojection {s['rms_reprojection_px']:.3f} px, "
          f"median sigma {1000 * float(__import__('numpy').median(tr.sigma)):.1f} mm, "
          f"dropped {s['dropped_outliers']} outlier(s), {len(s['gaps'])} gap(s)"
          + (f"; fit in {Path(out) / 'fit'}" if args.fit else ""))
    att = s.get("attitude")
    if att and att["median_raw_sigma_deg"]["phi"] is not None:
        print(f"attitude: {att['raw_samples']} raw samples, median sigma phi "
              f"{att['median_raw_sigma_deg']['phi']:.2f} deg, theta "
              f"{att['median_raw_sigma_deg']['theta']:.2f} deg (attitude.csv)")
    return 0


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``track`` command; returns the exit status (2 on bad input)."""
    return run_main(lambda: _run(_parser().parse_args(argv)))
