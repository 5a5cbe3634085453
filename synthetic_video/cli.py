"""``render-throw``: film a simulated throw with a camera rig (H.264 MP4s + truth + rerun file).

Examples
--------
::

    render-throw --out footage                       # stereo rig, reference throw, 3 s at 120 fps
    render-throw --out f --rig single --fps 240 --resolution 1280x720 --noise 3
    render-throw --out f --rig myrig.json --throw x=0,z=1.2,vx=12,theta=-0.2,dgamma=60
    render-throw --out f --markers --distortion=-0.1,0.04,0,0,0   # survey targets, a lens
    render-throw --out boards --board checkerboard:9x6:0.04 --fps 30 --duration 8
                                                    # a board clip per camera (calibrate's input)
"""

from __future__ import annotations

import argparse
import math
import sys
import warnings
from pathlib import Path

from dynamics import REFERENCE_THROW
from dynamics.cliutil import Parser, run_main
from dynamics.state import parse_throw
from tracking.rig import Rig, load_rig

from .render import render_throw
from .rigs import RIG_NAMES, standard_rig


def _parser() -> argparse.ArgumentParser:
    p = Parser(prog="render-throw", description=__doc__.split("\n\n")[0],
                epilog=__doc__.split("::")[1], formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", required=True, help="output folder (must not exist or be empty)")
    p.add_argument("--fps", type=float, default=None, help="frame rate, frames/s (default 120; "
                   "with a rig FILE: overrides every camera's fps)")
    p.add_argument("--duration", type=float, default=3.0, help="clip length, s (default 3)")
    p.add_argument("--rig", default="stereo",
                   help=f"standard rig ({'|'.join(RIG_NAMES)}) or a rig JSON file (default stereo)")
    p.add_argument("--resolution", default=None, help="WxH pixels for a standard rig (default 1920x1080)")
    p.add_argument("--coefficients", default="seed", help="aerodynamic coefficient set (default seed)")
    p.add_argument("--throw", default=None,
                   help="initial state as name=value pairs, e.g. x=0,z=1,vx=10,theta=-0.25,dgamma=50 "
                   "(unlisted fields: 0, z = 1 m; default: the reference throw)")
    p.add_argument("--noise", type=float, default=2.0, help="sensor noise sigma, DN (default 2)")
    p.add_argument("--exposure", type=float, default=None,
                   help="shutter time, s (default min(0.002, 1/fps); with a rig FILE: overrides)")
    p.add_argument("--no-blur", action="store_true", help="no motion blur (instantaneous shutter)")
    p.add_argument("--distractors", type=int, default=0, help="people walking in the far field")
    p.add_argument("--rolling-shutter", type=float, default=0.0, help="row readout time, s (default 0)")
    p.add_argument("--crf", type=int, default=18, help="libx264 CRF 0-51 (default 18)")
    p.add_argument("--preset", default="ultrafast", help="libx264 preset (default ultrafast)")
    p.add_argument("--markers", action="store_true",
                   help="flat survey targets on the ground, with their truth in markers.csv")
    p.add_argument("--distortion", default=None, metavar="K1,K2,P1,P2,K3",
                   help="lens distortion of every camera of a standard rig (OpenCV coefficients)")
    p.add_argument("--board", default=None, metavar="SPEC",
                   help="instead of a throw: a clip per camera of this calibration board waved in "
                   "front of it (OUT/<camera>/board.mp4 with its truth), e.g. checkerboard:9x6:0.04")
    p.add_argument("--seed", type=int, default=0, help="seed of texture, distractors, noise")
    p.add_argument("--overwrite", action="store_true", help="replace a non-empty output folder")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    return p


def _resolution(text: str) -> tuple[int, int]:
    w, sep, h = text.lower().partition("x")
    try:
        size = (int(w), int(h))
    except ValueError:
        size = None
    if not sep or size is None or size[0] <= 0 or size[1] <= 0:
        raise ValueError(f"--resolution must be WxH in pixels (e.g. 1920x1080), got {text!r}")
    return size


def _distortion(text: str) -> list[float]:
    try:
        values = [float(v) for v in text.split(",")]
    except ValueError:
        values = []
    if len(values) != 5 or not all(math.isfinite(v) for v in values):
        raise ValueError(f"--distortion must be five numbers k1,k2,p1,p2,k3, got {text!r}")
    return values


def _build_rig(args: argparse.Namespace) -> Rig:
    if args.fps is not None and not (math.isfinite(args.fps) and args.fps > 0):
        raise ValueError(f"--fps must be > 0 frames/s, got {args.fps:g}")
    if args.exposure is not None and not (math.isfinite(args.exposure) and args.exposure >= 0):
        raise ValueError(f"--exposure must be >= 0 s, got {args.exposure:g}")
    if args.rig in RIG_NAMES:
        size = _resolution(args.resolution) if args.resolution is not None else (1920, 1080)
        fps = 120.0 if args.fps is None else args.fps
        rig = standard_rig(args.rig, fps=fps, resolution=size, exposure=args.exposure)
        if args.distortion is not None:
            rig = Rig(tuple(c.with_(dist=_distortion(args.distortion)) for c in rig))
        return rig
    path = Path(args.rig)
    if not path.suffix == ".json" and not path.exists():
        standard_rig(args.rig)  # raises: unknown rig name, listing the known ones
    if args.resolution is not None or args.distortion is not None:
        raise ValueError("--resolution and --distortion apply to standard rigs only (a rig file fixes "
                         "K, dist and image_size)")
    rig = load_rig(path)
    cams = []
    for cam in rig:
        fps = cam.fps if args.fps is None else args.fps
        exposure = cam.exposure if args.exposure is None else args.exposure
        cams.append(cam.with_(fps=fps, exposure=min(exposure, 1.0 / fps) if args.exposure is None
                              else exposure, video=None))
    return Rig(tuple(cams))


def _run(args: argparse.Namespace) -> int:
    rig = _build_rig(args)
    if args.board is not None:
        return _run_board(args, rig)
    throw = REFERENCE_THROW if args.throw is None else parse_throw(args.throw)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        result = render_throw(
            throw, rig, args.out, duration=args.duration, coefficients=args.coefficients,
            noise=args.noise, blur=not args.no_blur, seed=args.seed, overwrite=args.overwrite,
            progress=not args.quiet, distractors=args.distractors,
            rolling_shutter=args.rolling_shutter, crf=args.crf, preset=args.preset,
            markers=args.markers or None,
        )
    for w in caught:
        print(f"warning: {w.message}", file=sys.stderr)
    frames = ", ".join(f"{k} {v} frames ({result.visible_frames[k]} with the disc)"
                       for k, v in result.n_frames.items())
    print(f"wrote {result.out}: {frames}", file=sys.stderr)
    return 0


def _run_board(args: argparse.Namespace, rig: Rig) -> int:
    """``--board``: one board clip per camera, OUT/<camera>/ (see synthetic_video.board)."""
    from dynamics.cliutil import atomic_output_dir

    from .board import render_board

    if args.markers or args.throw is not None:
        raise ValueError("--board renders a calibration clip: --markers and --throw do not apply")
    with atomic_output_dir(args.out, overwrite=args.overwrite) as tmp:
        for cam in rig:
            res = render_board(cam, tmp / cam.name, board=args.board, duration=args.duration,
                               noise=args.noise, blur=not args.no_blur,
                               seed=args.seed + rig.names.index(cam.name), crf=args.crf,
                               preset=args.preset, progress=not args.quiet)
            print(f"{cam.name}: {len(res.blur_px)} frames, board whole in {int(res.in_view.sum())}",
                  file=sys.stderr)
    print(f"wrote {args.out}: a board clip per camera ({', '.join(rig.names)})", file=sys.stderr)
    return 0


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``render-throw``; returns the exit status (0 ok, 2 bad input)."""
    return run_main(lambda: _run(_parser().parse_args(argv)))


if __name__ == "__main__":
    sys.exit(main())
