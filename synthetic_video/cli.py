"""``render-throw``: film a simulated throw with a camera rig (H.264 MP4s + truth + rerun file).

Examples
--------
::

    render-throw --out footage                       # stereo rig, reference throw, 3 s at 120 fps
    render-throw --out f --rig single --fps 240 --resolution 1280x720 --noise 3
    render-throw --out f --rig myrig.json --throw x=0,z=1.2,vx=12,theta=-0.2,dgamma=60
    render-throw --out f --scene field --resolution 1280x720 --camera-height 1.2
    render-throw --out f --scene field --lighting night --bitrate 8000 --people 3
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

from .field import DISC_COLOURS, LIGHTINGS, STYLES, FieldScene
from .render import SCENES, render_throw
from .rigs import RIG_NAMES, standard_rig

#: Field-scene options: CLI dest -> FieldScene knob.
_FIELD_KNOBS = {"lighting": "lighting", "hold": "hold", "style": "style", "people": "people",
                "jitter": "jitter", "flicker": "flicker", "mains_hz": "mains_hz",
                "drift": "exposure_drift", "sway": "foliage_sway", "stripes": "stripe_contrast",
                "tree_cover": "tree_cover", "disc_colour": "disc"}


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
    p.add_argument("--bitrate", type=float, default=None,
                   help="cap each video's bitrate, kbit/s, as a phone does (default: no cap)")
    p.add_argument("--camera-height", type=float, default=None,
                   help="standard rig: camera height, m (default 3; ~1.2 puts the horizon behind the flight)")
    p.add_argument("--markers", action="store_true",
                   help="flat survey targets on the ground, with their truth in markers.csv")
    p.add_argument("--distortion", default=None, metavar="K1,K2,P1,P2,K3",
                   help="lens distortion of every camera of a standard rig (OpenCV coefficients)")
    p.add_argument("--board", default=None, metavar="SPEC",
                   help="instead of a throw: a clip per camera of this calibration board waved in "
                   "front of it (OUT/<camera>/board.mp4 with its truth), e.g. checkerboard:9x6:0.04")
    p.add_argument("--seed", type=int, default=0, help="seed of texture, distractors, noise")
    f = p.add_argument_group("field scene (with --scene field; defaults: docs/scenes.md)")
    f.add_argument("--scene", choices=SCENES, default="clean",
                   help="clean (uniform sunlit field, default) or field (real-world effects)")
    f.add_argument("--lighting", choices=LIGHTINGS, default=None,
                   help="day (default) or night (floodlit, flicker 0.3, white disc)")
    f.add_argument("--hold", type=float, default=None, help="s of the clip before release (default 0.5)")
    f.add_argument("--no-thrower", action="store_true", help="no thrower: the clip starts at release")
    f.add_argument("--style", choices=STYLES, default=None, help="throw of the right-handed thrower")
    f.add_argument("--people", type=int, default=None, help="people crossing in front of the flight")
    f.add_argument("--jitter", type=float, default=None, help="camera shake, rms px per axis (default 0.4)")
    f.add_argument("--flicker", type=float, default=None, help="light modulation depth 0-1")
    f.add_argument("--mains-hz", type=float, default=None, help="mains frequency, Hz (default 50)")
    f.add_argument("--drift", type=float, default=None, help="auto-exposure drift, rms log gain")
    f.add_argument("--sway", type=float, default=None, help="tree-top sway amplitude, degrees")
    f.add_argument("--stripes", type=float, default=None, help="mowing-stripe contrast (fraction)")
    f.add_argument("--tree-cover", type=float, default=None, help="fraction of the horizon with trees")
    f.add_argument("--disc-colour", default=None,
                   help=f"disc colour: {'|'.join(DISC_COLOURS)} or R,G,B (default orange; night: white)")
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
        height = {} if args.camera_height is None else {"height": args.camera_height}
        rig = standard_rig(args.rig, fps=fps, resolution=size, exposure=args.exposure, **height)
        if args.distortion is not None:
            rig = Rig(tuple(c.with_(dist=_distortion(args.distortion)) for c in rig))
        return rig
    path = Path(args.rig)
    if not path.suffix == ".json" and not path.exists():
        standard_rig(args.rig)  # raises: unknown rig name, listing the known ones
    given = [o for o, v in (("--resolution", args.resolution), ("--camera-height", args.camera_height),
                            ("--distortion", args.distortion)) if v is not None]
    if given:
        raise ValueError(f"{', '.join(given)} apply to standard rigs only "
                         "(a rig file fixes K, dist, image_size and the pose)")
    rig = load_rig(path)
    cams = []
    for cam in rig:
        fps = cam.fps if args.fps is None else args.fps
        exposure = cam.exposure if args.exposure is None else args.exposure
        cams.append(cam.with_(fps=fps, exposure=min(exposure, 1.0 / fps) if args.exposure is None
                              else exposure, video=None))
    return Rig(tuple(cams))


def _disc_colour(text: str) -> str | tuple[float, ...]:
    if text in DISC_COLOURS:
        return text
    try:
        rgb = tuple(float(v) for v in text.split(","))
    except ValueError:
        rgb = ()
    if len(rgb) != 3:
        raise ValueError(f"--disc-colour must be {'|'.join(DISC_COLOURS)} or R,G,B (0-255), got {text!r}")
    return rgb


def _field(args: argparse.Namespace) -> FieldScene | None:
    """The FieldScene of the field options (None for the clean scene, which refuses them)."""
    used = [dest for dest in _FIELD_KNOBS if getattr(args, dest) is not None]
    if args.scene != "field":
        if used or args.no_thrower:
            opts = [f"--{d.replace('_', '-')}" for d in used] + ["--no-thrower"] * args.no_thrower
            raise ValueError(f"{', '.join(opts)} need --scene field")
        return None
    given = {_FIELD_KNOBS[d]: getattr(args, d) for d in used}
    if args.no_thrower:
        given["thrower"] = False
    if "disc" in given:
        given["disc"] = _disc_colour(given["disc"])
    return FieldScene.night(**given) if given.get("lighting") == "night" else FieldScene(**given)


def _run(args: argparse.Namespace) -> int:
    rig = _build_rig(args)
    look = _field(args)
    if args.board is not None:
        return _run_board(args, rig, field=look is not None)
    throw = REFERENCE_THROW if args.throw is None else parse_throw(args.throw)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        result = render_throw(
            throw, rig, args.out, duration=args.duration, coefficients=args.coefficients,
            noise=args.noise, blur=not args.no_blur, seed=args.seed, overwrite=args.overwrite,
            progress=not args.quiet, distractors=args.distractors,
            rolling_shutter=args.rolling_shutter, crf=args.crf, preset=args.preset,
            scene=args.scene, field=look, bitrate=args.bitrate, markers=args.markers or None,
        )
    for w in caught:
        print(f"warning: {w.message}", file=sys.stderr)
    frames = ", ".join(f"{k} {v} frames ({result.visible_frames[k]} with the disc)"
                       for k, v in result.n_frames.items())
    print(f"wrote {result.out}: {frames}", file=sys.stderr)
    return 0


def _run_board(args: argparse.Namespace, rig: Rig, *, field: bool) -> int:
    """``--board``: one board clip per camera, OUT/<camera>/ (see synthetic_video.board)."""
    from dynamics.cliutil import atomic_output_dir

    from .board import render_board

    if args.markers or args.throw is not None or field:
        raise ValueError("--board renders a calibration clip: --markers, --throw and --scene field "
                         "do not apply")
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
