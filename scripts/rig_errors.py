"""The perturbation table of ``docs/rig_errors.md``: a clip tracked with deliberately wrong rigs.

Renders a 0.5 s stereo clip (the default sideline rig at 640x360, 120 fps, sensor noise and
blur, seed 21) and a 35-frame clip of a 640x480 rig with strong radial distortion (k1 -0.32, k2
0.10, seed 31), and takes the built-in example (720p, 2.5 s), and renders a 0.6 s 1080p clip
(seed 11) for the clock rows, tracks each with its own rig, then re-tracks the detections (by
frame index, so each camera's ``time_offset`` applies) with wrong rigs: cam1 turned about its
own axes, its focal length off, the baseline off, its clock a quarter, a half and one frame
late, another calibration's distortion. For each: the wrong camera's pixel shift (its
projection of the true flight against the true camera's, RMS per coordinate), the disagreement
the data show (the rig error measured, px), the clock's shift ``track`` measured (ms;
``(used)`` where it re-timed the camera, ``(not a clock)`` where the offset did not explain the
cameras' disagreement), the smoothed RMSE (mm), the RMS of the normalised errors against the
true flight (smoothed and raw), the largest distance of the smoothed track from a raw point in
units of ``sqrt(raw var + smoothed var)``, the warnings, and the same with the pixel shift
stated as ``rig_error``. Prints a markdown table.

Usage: ``python scripts/rig_errors.py [--work DIR]`` (renders and tracks are kept in DIR, default
a temporary folder).
"""

from __future__ import annotations

import argparse
import csv
import tempfile
from pathlib import Path

import cv2
import numpy as np

from dynamics import REFERENCE_THROW
from synthetic_video import example_dir, render_throw, stereo_rig
from synthetic_video.timing import FlightSampler
from tracking import Camera, Rig, load_rig, track

TRUTH = FlightSampler(REFERENCE_THROW)


def turned(cam: Camera, deg: float, axis: int) -> Camera:
    a = np.zeros(3)
    a[axis] = np.radians(deg)
    R = cv2.Rodrigues(a)[0] @ cam.R
    return cam.with_(R=R, t=-R @ cam.center)


def focal(cam: Camera, e: float) -> Camera:
    K = cam.K.copy()
    K[0, 0] *= 1 + e
    K[1, 1] *= 1 + e
    return cam.with_(K=K)


def cases(rig: Rig) -> dict[str, Rig]:
    out = {"right rig": rig}
    for deg in (0.2, 0.5, 1.0):
        for axis, name in ((0, "tilt"), (2, "roll"), (1, "pan")):
            out[f"cam1 {name} {deg} deg"] = Rig((rig[0], turned(rig[1], deg, axis)))
    for e in (0.01, 0.03):
        out[f"cam1 focal +{e:.0%}"] = Rig((rig[0], focal(rig[1], e)))
    c0, c1 = rig[0].center, rig[1].center
    for e in (0.02, 0.05):
        out[f"baseline +{e:.0%}"] = Rig((rig[0], rig[1].with_(t=-rig[1].R @ (c1 + e * (c1 - c0)))))
    out.update(clock_cases(rig))
    return out


def clock_cases(rig: Rig) -> dict[str, Rig]:
    """cam1's clock a quarter, a half and one frame late."""
    return {f"cam1 time +{label} frame": Rig((rig[0], rig[1].with_(time_offset=k / rig[1].fps)))
            for label, k in (("1/4", 0.25), ("1/2", 0.5), ("1", 1.0))}


def distorted_rig() -> Rig:
    cams = []
    for name, x, aim in (("cam0", 0.0, 4.5), ("cam1", 14.0, 9.5)):
        c = Camera.look_at(name, position=(x, 8.0, 3.0), target=(aim, -0.85, 0.9), hfov_deg=85.0,
                           image_size=(640, 480), fps=120.0, exposure=0.002)
        cams.append(c.with_(dist=np.array([-0.32, 0.10, 0.0, 0.0, 0.0])))
    return Rig(tuple(cams))


def distorted_cases(rig: Rig) -> dict[str, Rig]:
    def dist(k1: float, k2: float) -> list[Camera]:
        return [c.with_(dist=np.array([k1, k2, 0.0, 0.0, 0.0])) for c in rig]

    out = {"640x480 k1 -0.32: right rig": rig}
    for k1, deg in ((-0.25, 2.0), (-0.2, 3.0), (0.0, 2.0), (0.0, 0.0)):
        cams = dist(k1, 0.10 if k1 else 0.0)
        out[f"640x480: k1 {k1} k2 {0.10 if k1 else 0.0}, cam1 tilt {deg} deg"] = \
            Rig((cams[0], turned(cams[1], deg, 0)))
    return out


def frame_detections(measurements: Path, dst: Path) -> Path:
    with measurements.open() as fh:
        rows = list(csv.DictReader(fh))
    with dst.open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=[k for k in rows[0] if k != "t"], extrasaction="ignore")
        w.writeheader()
        w.writerows(rows)
    return dst


def figures(tr) -> dict[str, float]:
    z = (TRUTH.positions(tr.t) - tr.positions) / tr.sigma
    e = TRUTH.positions(tr.t) - tr.positions
    out = {"rmse_mm": 1000 * float(np.sqrt(np.mean(np.sum(e**2, axis=1)))),
           "z": float(np.sqrt(np.mean(z**2))), "z_raw": float("nan"), "raw_3": float("nan")}
    if len(tr.raw_t):
        zr = (TRUTH.positions(tr.raw_t) - tr.raw_positions) / tr.raw_sigma
        k = np.searchsorted(tr.t, tr.raw_t)
        d = np.abs(tr.positions[k] - tr.raw_positions) / np.sqrt(np.einsum("kii->ki", tr.cov[k] + tr.raw_cov))
        out["z_raw"], out["raw_3"] = float(np.sqrt(np.mean(zr**2))), float(np.max(d))
    return out


def shift_px(true: Rig, wrong: Rig, fps: float, n: int) -> float:
    """Largest camera's RMS per coordinate of the wrong camera's projection of the true flight
    against the true camera's, px (a time offset: the flight at the time the wrong rig says)."""
    t = np.arange(n) / fps
    return max(float(np.sqrt(np.mean((b.project(TRUTH.positions(t + a.time_offset))
                                      - a.project(TRUTH.positions(t + b.time_offset))) ** 2)))
               for a, b in zip(true, wrong, strict=True))


def table(clip: Path, variants: dict[str, Rig], n: int, *, work: Path | None = None) -> list[str]:
    rig = load_rig(clip / "rig.json")
    fps = rig[0].fps
    work = work or clip.parent
    ref = track([], rig=clip / "rig.json", out=work / f"{clip.name}_track", recording=False,
                overwrite=True)
    det = frame_detections(work / f"{clip.name}_track" / "measurements.csv",
                           work / f"{clip.name}_frames.csv")
    rows = []
    for name, wrong in variants.items():
        tr = ref if name.startswith("right rig") else track(detections=det, rig=wrong, fps=fps,
                                                            recording=False)
        f = figures(tr)
        shift = shift_px(rig, wrong, fps, n)
        shown = (tr.summary["consistency"]["rig_test"] or {}).get("disagreement_px")
        warn = ", ".join(w["code"] for w in tr.warnings) or "none"
        if shift > 0.05:
            g = figures(track(detections=det, rig=wrong, fps=fps, recording=False, rig_error=shift))
            stated = f"{g['rmse_mm']:.0f} | {g['z']:.2f}"
        else:
            stated = "- | -"
        shown_txt = "-" if shown is None or not np.isfinite(shown) else f"{shown:.2f}"
        c = (tr.summary["consistency"]["time_offset"] or {}).get("cameras", {}).get(wrong[1].name, {})
        note = " (used)" if c.get("applied") else "" if c.get("explained") else " (not a clock)"
        clock = f"{1000 * c['shift_s']:+.1f} ± {1000 * c['std_s']:.1f}{note}" if "shift_s" in c else "-"
        rows.append(f"| {name} | {shift:.2f} | {shown_txt} | {clock} | {f['rmse_mm']:.1f} | {f['z']:.2f} "
                    f"| {f['z_raw']:.2f} | {f['raw_3']:.2f} | {warn} | {stated} |")
        print(rows[-1], flush=True)
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--work", help="folder for the renders (default: a temporary folder)")
    args = ap.parse_args()
    work = Path(args.work) if args.work else Path(tempfile.mkdtemp(prefix="rig_errors_"))
    work.mkdir(parents=True, exist_ok=True)
    stereo = work / "stereo360"
    if not stereo.exists():
        render_throw(REFERENCE_THROW, stereo_rig(resolution=(640, 360)), stereo, duration=0.5, noise=2.0,
                     blur=True, seed=21, write_rrd=False)
    distorted = work / "distorted480"
    if not distorted.exists():
        render_throw(REFERENCE_THROW, distorted_rig(), distorted, duration=35 / 120, noise=2.0, blur=True,
                     seed=31, write_rrd=False)
    print("| perturbation | wrong camera's shift, px | disagreement shown, px | clock measured, ms | "
          "RMSE, mm | z RMS | raw z RMS | max smoothed-raw / sigma | warnings | stated: RMSE, mm | "
          "stated: z RMS |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    table(stereo, cases(load_rig(stereo / "rig.json")), 60)
    variants = distorted_cases(load_rig(distorted / "rig.json"))
    variants = {("right rig" if k.endswith("right rig") else k): v for k, v in variants.items()}
    table(distorted, variants, 35)
    example = Path(example_dir())  # the built-in example: 720p, 2.5 s
    table(example, {"right rig (example, 1280x720)": load_rig(example / "rig.json"),
                    **clock_cases(load_rig(example / "rig.json"))}, 300, work=work)
    table(stereo1080(work), {"right rig (1920x1080)": load_rig(work / "stereo1080" / "rig.json"),
                             **clock_cases(load_rig(work / "stereo1080" / "rig.json"))}, 72)


def stereo1080(work: Path) -> Path:
    """A 0.6 s clip of the default sideline rig at 1080p (sensor noise 2, blur, seed 11)."""
    clip = work / "stereo1080"
    if not clip.exists():
        render_throw(REFERENCE_THROW, stereo_rig(), clip, duration=0.6, noise=2.0, blur=True, seed=11,
                     write_rrd=False)
    return clip


if __name__ == "__main__":
    main()
