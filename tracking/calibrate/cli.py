"""``calibrate``: build a rig from your own cameras -- intrinsics, pose in the field, time offsets.

Examples::

    calibrate intrinsics board0.mp4 --board checkerboard:9x6:0.04 --name cam0 --out cam0.json
    calibrate pose --intrinsics cam0.json --points points.csv --video throw0.mp4 --out rig.json
    calibrate pose --intrinsics cam1.json --points points.csv --video throw1.mp4 --out rig.json
    calibrate time-offset --rig rig.json                     # detects the disc in the rig's videos
    calibrate time-offset --rig rig.json --detections run/measurements.csv --out synced.json
    calibrate board-image --board charuco:8x6:0.04:0.03:DICT_5X5_100 --out board.png

Each step writes its rig file (``cam0.json``, ``rig.json``), a report ``NAME.calibrate.json``
(residuals, uncertainties, frames used) and a recording ``NAME.calibrate.rrd`` beside it.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

import numpy as np

from dynamics.cliutil import Parser, atomic_output_files, run_main


def _add_common(p: argparse.ArgumentParser) -> None:
    p.add_argument("--no-rrd", action="store_true", help="do not write NAME.calibrate.rrd")
    p.add_argument("--quiet", action="store_true", help="no progress bar")


def _parser() -> argparse.ArgumentParser:
    p = Parser(prog="calibrate", description=__doc__.split("\n\n")[0],
               epilog=__doc__.split("Examples::")[1], formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = p.add_subparsers(dest="command", required=True, parser_class=Parser, metavar="STEP")
    i = sub.add_parser("intrinsics", help="K and distortion from a clip of a board moved in front of "
                       "the camera")
    i.add_argument("video", metavar="VIDEO", help="the board clip (same video mode as the throw)")
    i.add_argument("--board", required=True, help="checkerboard:COLSxROWS:SQUARE_M (inner corners) or "
                   "charuco:COLSxROWS:SQUARE_M:MARKER_M:DICT[:legacy] (squares)")
    i.add_argument("--out", required=True, help="camera file to write (a rig file with this camera)")
    i.add_argument("--name", default="cam0", help="camera name (default cam0)")
    i.add_argument("--fisheye", action="store_true", help="wide lenses: start from OpenCV's fisheye "
                   "model (k3 is then estimated)")
    i.add_argument("--k3", action="store_true", help="also estimate k3 (default: k3 = 0)")
    i.add_argument("--max-views", type=int, default=40, help="most board views used (default 40)")
    i.add_argument("--step", type=int, default=1, help="look at every STEP-th frame (default 1)")
    i.add_argument("--blur-tolerance", type=float, default=1.2,
                   help="reject views whose edges are wider than this times the sharp ones' (default 1.2)")
    i.add_argument("--overwrite", action="store_true", help="replace an existing --out")
    _add_common(i)
    q = sub.add_parser("pose", help="a camera's pose in the field from >= 4 surveyed points")
    q.add_argument("--intrinsics", required=True, help="camera or rig file with the camera's K and dist")
    q.add_argument("--points", default=None, help="CSV camera,u,v,X,Y,Z (pixels; field metres, z up)")
    q.add_argument("--board", default=None, help="a ChArUco board lying face up on the ground, seen in "
                   "--frame of --video: its corners join the points (spec as for intrinsics)")
    q.add_argument("--board-at", default=None, metavar="X,Y,Z[,YAW]",
                   help="field position (m) of the board's origin corner and the direction of its x "
                   "axis from the field's x towards y (deg, default 0)")
    q.add_argument("--out", required=True, help="rig file: created, or the camera added / replaced")
    q.add_argument("--camera", default=None, help="camera name in the rig and in the points file; with "
                   "an intrinsics file of one camera it names that camera (default: its name), with "
                   "several it chooses one")
    q.add_argument("--video", default=None, help="this camera's throw video: sets fps and video in the "
                   "rig, and the clicked points are refined to the targets' centres in --frame")
    q.add_argument("--frame", type=int, default=0, help="frame of --video the points were clicked in")
    q.add_argument("--no-refine", action="store_true", help="use the clicked pixels as they are")
    q.add_argument("--search", type=int, default=4, help="refinement search radius, px (default 4)")
    _add_common(q)
    t = sub.add_parser("time-offset", help="time offsets of unsynchronised cameras from the disc's tracks")
    t.add_argument("videos", nargs="*", metavar="VIDEO", help="one throw video per rig camera, in rig "
                   "order (default: the rig's videos)")
    t.add_argument("--rig", required=True, help="rig file with every camera's pose")
    t.add_argument("--detections", default=None, help="a track run's measurements.csv (made with this "
                   "rig) instead of detecting in the videos")
    t.add_argument("--reference", default=None, help="camera whose time_offset is kept (default: the first)")
    t.add_argument("--max-offset", type=float, default=2.0, help="search +- this many seconds around the "
                   "rig's offsets (default 2)")
    t.add_argument("--out", default=None, help="rig file to write (default: --rig, updated in place)")
    _add_common(t)
    b = sub.add_parser("board-image", help="a printable image of a board")
    b.add_argument("--board", required=True, help="board spec, as for intrinsics")
    b.add_argument("--out", required=True, help="PNG file")
    b.add_argument("--pixels-per-square", type=int, default=200, help="default 200")
    b.add_argument("--overwrite", action="store_true", help="replace an existing --out")
    return p


def _refuse_existing(path: Path, overwrite: bool) -> None:
    if path.exists() and not overwrite:
        raise ValueError(f"{path} exists; pass --overwrite to replace it")


def _bar(args: argparse.Namespace, total: int | None, desc: str):
    from tqdm import tqdm

    return tqdm(total=total, desc=desc, unit="frame", file=sys.stderr, disable=args.quiet, leave=False)


def _write(out: Path, rig, report: dict, *, no_rrd: bool, record) -> None:
    """Write the rig file, its report and (``record(path)``) its recording, all or nothing."""
    from ..rig import save_rig
    from . import files

    targets = [out, files.report_path(out)] + ([] if no_rrd else [files.recording_path(out)])
    with atomic_output_files(*targets) as tmp:
        save_rig(rig, tmp[0])
        files.write_json(tmp[1], report)
        if not no_rrd:
            record(tmp[2])


def _print_warnings(warns: list[dict]) -> None:
    for w in warns:
        print(f"warning: {w['message']}", file=sys.stderr)


def _intrinsics(args: argparse.Namespace) -> int:
    from ..rig import Rig
    from ..video import probe_video
    from . import files, rrlog
    from .boards import Board
    from .intrinsics import calibrate_intrinsics

    out = Path(args.out)
    _refuse_existing(out, args.overwrite)
    board = Board.parse(args.board)
    info = probe_video(args.video)
    with _bar(args, info.n_frames or None, f"calibrate {args.name}") as bar:
        res = calibrate_intrinsics(args.video, board, name=args.name, fisheye=args.fisheye, k3=args.k3,
                                   max_views=args.max_views, step=args.step,
                                   blur_tolerance=args.blur_tolerance, on_frame=lambda _k: bar.update(1))
    entry = files.intrinsics_summary(res)
    report = {"intrinsics": {res.camera.name: entry}}
    report["warnings"] = warns = files.collect_warnings(report)
    _write(out, Rig((res.camera,)), report, no_rrd=args.no_rrd,
           record=lambda path: rrlog.write_intrinsics_recording(path, res, Path(args.video).resolve()))
    _print_warnings(warns)
    s = res.std
    print(f"wrote {out}: {res.camera.name} {info.width}x{info.height}, fx {res.camera.K[0, 0]:.1f} "
          f"+- {s['fx']:.1f} px, cx {res.camera.K[0, 2]:.1f} +- {s['cx']:.1f}, cy {res.camera.K[1, 2]:.1f} "
          f"+- {s['cy']:.1f} px, RMS {res.rms_px:.3f} px over {len(res.views)} views "
          f"({res.report['rejected_blurred']} blurred rejected)")
    return 0


def _pose(args: argparse.Namespace) -> int:
    from ..rig import Rig, load_rig
    from ..video import iter_frames, probe_video
    from . import files, rrlog
    from .pose import PointSet, board_on_ground, read_points, refine_points, solve_pose

    intr = load_rig(args.intrinsics)
    name = args.camera
    if len(intr) == 1:  # one camera's intrinsics: --camera names it in the rig (one phone model)
        name = name or intr.names[0]
        cam = intr[0].with_(name=name)
        intr_name = intr.names[0]
    else:
        if name is None:
            raise ValueError(f"{args.intrinsics} holds cameras {', '.join(intr.names)}: choose one "
                             "with --camera")
        if name not in intr.names:
            raise ValueError(f"camera {name!r} is not in {args.intrinsics} (it has "
                             f"{', '.join(intr.names)})")
        cam, intr_name = intr[name], name
    if args.points is None and args.board is None:
        raise ValueError("give --points (clicked surveyed points) and/or --board with --board-at")
    ground = _ground_board(args) if args.board is not None else None
    if args.points is not None:
        points = read_points(args.points)
        if name not in points:
            raise ValueError(f"{args.points} has no rows for camera {name!r} (it has "
                             f"{', '.join(sorted(points))})")
        pts = points[name]
    else:
        pts = PointSet(name, np.zeros((0, 2)), np.zeros((0, 3)))
    out = Path(args.out)
    rig = load_rig(out) if out.exists() else None
    if rig is not None and name in rig.names:
        cam = cam.with_(time_offset=rig[name].time_offset)  # a pose does not change the clock
    video_rel = frame_time = frame = None
    dropped: list[int] = []
    if args.video is not None:
        info = probe_video(args.video)
        if (info.width, info.height) != cam.image_size:
            raise ValueError(f"video {args.video} is {info.width}x{info.height} but the intrinsics of "
                             f"{name} are for {cam.width}x{cam.height}: calibrate with a board clip "
                             "filmed in the same video mode")
        if info.fps == info.fps and info.fps > 0:
            cam = cam.with_(fps=info.fps, exposure=min(cam.exposure, 1.0 / info.fps))
        for fr in iter_frames(args.video):
            if fr.index == args.frame:
                frame = fr
                break
        if frame is None:
            raise ValueError(f"video {args.video} has no frame {args.frame}")
        frame_time = cam.time_offset + frame.t
        video_rel = os.path.relpath(Path(args.video).resolve(), out.resolve().parent)
        cam = cam.with_(video=video_rel)
        if not args.no_refine and len(pts.uv):
            uv, ok = refine_points(frame.image, pts.uv, search=args.search)
            dropped = [ln for ln, k in zip(pts.lines, ok, strict=True) if not k]
            if ok.sum() < 4 <= len(ok):
                raise ValueError(f"camera {name!r}: no target corner found near {len(dropped)} of the "
                                 f"{len(ok)} clicked points (lines {', '.join(map(str, dropped))} of "
                                 f"{args.points}), leaving fewer than 4; click closer to the targets' "
                                 "centres, or use --no-refine")
            pts = PointSet(name, uv[ok], pts.xyz[ok], tuple(ln for ln, k in zip(pts.lines, ok, strict=True)
                                                              if k))
    if ground is not None:
        if frame is None:
            raise ValueError("--board needs --video (the frame the board lies in)")
        found = ground[0].detect(frame.image)
        if found is None:
            raise ValueError(f"no {ground[0].spec} board found in frame {args.frame} of {args.video}")
        on = board_on_ground(ground[0], *found, camera=name, origin=ground[1], yaw_deg=ground[2])
        pts = PointSet(name, np.vstack([pts.uv, on.uv]), np.vstack([pts.xyz, on.xyz]),
                       pts.lines + (0,) * len(on.uv))
    pose = solve_pose(cam, pts)
    cams = [c for c in rig] if rig is not None else []
    cams = [pose.camera if c.name == name else c for c in cams] + \
        ([pose.camera] if name not in [c.name for c in cams] else [])
    new_rig = Rig(tuple(cams), base_dir=out.resolve().parent)
    entry = files.pose_summary(pose, refined=args.video is not None and not args.no_refine,
                               dropped=dropped, video=video_rel,
                               frame=args.frame if args.video is not None else None,
                               frame_time=frame_time)
    warns = entry["warnings"]
    report = files.load_report(out) if rig is not None else {}
    report.setdefault("pose", {})[name] = entry
    intr_entry = files.load_report(args.intrinsics).get("intrinsics", {}).get(intr_name)
    if intr_entry is not None:
        report.setdefault("intrinsics", {})[name] = intr_entry
    report["warnings"] = files.collect_warnings(report)
    _write(out, new_rig, report, no_rrd=args.no_rrd,
           record=lambda path: rrlog.write_rig_recording(path, new_rig, files.jsonable(report)))
    _print_warnings(warns)
    c = pose.camera.center
    print(f"wrote {out}: {name} at ({c[0]:.3f}, {c[1]:.3f}, {c[2]:.3f}) m +- "
          f"{1000 * max(pose.std_centre_m):.0f} mm, {pose.std_rotation_deg:.3f} deg; "
          f"{len(pts.xyz)} points, RMS {pose.rms_px:.2f} px")
    return 0


def _ground_board(args: argparse.Namespace):
    """``(Board, origin (3,), yaw deg)`` of ``--board`` / ``--board-at``."""
    from .boards import Board

    board = Board.parse(args.board)
    if board.kind != "charuco":
        raise ValueError("a board on the ground must be a ChArUco board: a checkerboard's corners "
                         "read the same after a half turn, so its origin is ambiguous")
    try:
        vals = [float(v) for v in (args.board_at or "").split(",")]
    except ValueError:
        vals = []
    if len(vals) not in (3, 4) or not all(np.isfinite(vals)):
        raise ValueError(f"--board-at must be X,Y,Z or X,Y,Z,YAW (m, m, m, deg), got {args.board_at!r}")
    return board, np.array(vals[:3]), vals[3] if len(vals) == 4 else 0.0


def _time_offset(args: argparse.Namespace) -> int:
    from ..outputs import read_detections
    from ..pipeline import detect_all, resolve_inputs
    from ..rig import Rig, load_rig
    from . import files, rrlog
    from .time_offset import estimate_time_offsets

    rig = load_rig(args.rig)
    out = Path(args.out) if args.out is not None else Path(args.rig)
    if args.reference is not None and args.reference not in rig.names:
        raise ValueError(f"reference camera {args.reference!r} is not in {args.rig} "
                         f"({', '.join(rig.names)})")
    if len(rig) < 2:
        raise ValueError(f"{args.rig} has one camera; time offsets are between two or more")
    if args.detections is not None:
        if args.videos:
            raise ValueError("give VIDEOs or --detections, not both")
        meas = read_detections(args.detections, rig=rig, fps=None)
    else:
        paths, rig = resolve_inputs(args.videos, rig)
        meas, _ = detect_all(paths, rig, progress=not args.quiet)
    report = files.load_report(args.rig)
    new_rig, results = estimate_time_offsets(rig, meas, reference=args.reference,
                                             max_offset=args.max_offset,
                                             pose_cov=files.pose_covariances(report))
    reference = args.reference or rig.names[0]
    entry = files.offset_summary(results, reference=reference)
    warns = entry["warnings"]
    report["time_offset"] = entry
    report["warnings"] = files.collect_warnings(report)
    # videos are relative to the rig file: re-anchored at the written file's folder
    folder = out.resolve().parent
    new_rig = Rig(tuple(c.with_(video=os.path.relpath(rig.video_path(c), folder)) if c.video else c
                        for c in new_rig), base_dir=folder)
    _write(out, new_rig, report, no_rrd=args.no_rrd,
           record=lambda path: rrlog.write_rig_recording(path, new_rig, files.jsonable(report)))
    _print_warnings(warns)
    print(f"wrote {out}: " + "; ".join(
        f"{r.camera} time_offset {r.time_offset:+.5f} s +- {1000 * r.std:.2f} ms (shift "
        f"{1000 * r.shift:+.2f} ms, {r.pairs} pairs, {r.rms_px:.2f} px RMS)" for r in results))
    return 0


def _board_image(args: argparse.Namespace) -> int:
    import cv2

    from .boards import Board

    out = Path(args.out)
    _refuse_existing(out, args.overwrite)
    if out.suffix.lower() != ".png":
        raise ValueError(f"--out must be a .png file, got {out}")
    board = Board.parse(args.board)
    img, _ = board.image(pixels_per_square=args.pixels_per_square)
    with atomic_output_files(out) as tmp:
        if not cv2.imwrite(str(tmp[0]) + ".png", img):
            raise ValueError(f"could not write {out}")
        os.replace(str(tmp[0]) + ".png", tmp[0])
    x0, y0, x1, y1 = board.squares_extent
    print(f"wrote {out}: {img.shape[1]}x{img.shape[0]} px; print it so that a square is "
          f"{1000 * board.square:g} mm ({1000 * (x1 - x0):g} x {1000 * (y1 - y0):g} mm of squares) "
          "and glue it flat")
    return 0


def _run(args: argparse.Namespace) -> int:
    return {"intrinsics": _intrinsics, "pose": _pose, "time-offset": _time_offset,
            "board-image": _board_image}[args.command](args)


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``calibrate``; returns the exit status (0 ok, 2 bad input)."""
    return run_main(lambda: _run(_parser().parse_args(argv)))


if __name__ == "__main__":
    sys.exit(main())
