"""Is a single camera's branch probability calibrated? Scored over throws whose attitude varies.

One camera cannot tell on which side of its line of sight the disc leans: the chosen branch and
its mirror (:func:`tracking.attitude.mirror_angles`) make the same ellipses. The tracker gives
the chosen one the probability ``w`` from the flight's motion
(:func:`tracking.attitude._branch_weight`) and reports the two-branch mixture as one mean and
sigma (:func:`tracking.attitude._with_mirror`). Its normalised errors have ``E[z^2] = 1`` only
over throws where the truth lies on the chosen branch with probability ``w``: on one throw
rendered again and again the truth is on the same branch every time, and if it is the chosen
one ``z ~ sqrt((1 - w) / w)`` wherever the branches' spread dominates sigma.

So each throw of a set (:func:`throw_set`: roll, pitch, launch angle, speed, sideways speed and
spin direction drawn from plausible ranges) is rendered once by the single camera, tracked, and
scored: ``w``, whether the truth lies on the chosen branch (the clip's summed squared distance
of the true normals to the branch's and to its mirror's), the branches' separation, and the
smoothed and raw normalised errors. Printed: a line per clip, the calibration of ``w`` (the
fraction of clips with the truth on the chosen branch against the mean ``w``, in bins) and the
pooled normalised errors. Usage::

    python scripts/attitude_branch_calibration.py --keep /tmp/att_branch --throws 64 --set 1 \
        --draw prior --out prior1.json
    python scripts/attitude_branch_calibration.py --pool prior0.json prior1.json
    python scripts/attitude_branch_calibration.py --keep /tmp/att_acc --reference 1 2 3

``--draw prior`` draws the attitudes from the weight's own prior instead (:func:`throw_set`);
``--pool`` pools saved ``--out`` files; ``--reference`` scores the reference throw's renders
instead (its seeds; ``scripts/attitude_accuracy.py`` case names
``single:<height>:<resolution>:<seed>``, reused under ``--keep``).
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
import warnings
from pathlib import Path

import numpy as np

from dynamics import REFERENCE_THROW, InitialState

sys.path.insert(0, str(Path(__file__).resolve().parent))
from attitude_accuracy import SIZES  # noqa: E402

#: Ranges of the drawn throws (uniform; SI, rad): release height, speed, launch angle (above the
#: horizontal), sideways speed, roll (hyzer / anhyzer), pitch (negative: nose up), spin rate
#: (its sign drawn separately: clockwise or counter-clockwise seen from above).
RANGES = {"z": (0.9, 1.5), "speed": (8.0, 14.0), "launch": (np.radians(-4.0), np.radians(12.0)),
          "vy": (-1.0, 1.0), "phi": (np.radians(-25.0), np.radians(30.0)),
          "theta": (np.radians(-20.0), np.radians(5.0)), "spin": (30.0, 80.0)}


def throw_set(n: int, set_seed: int, *, draw: str = "uniform") -> list[InitialState]:
    """``n`` throws (deterministic in ``set_seed`` and ``draw``; different seeds give disjoint
    sets with probability 1). ``draw="uniform"``: every field uniform in :data:`RANGES`;
    ``"prior"``: the attitude drawn as the branch weight's own prior says (the normal about the
    lift direction, angle of attack and roll each N(0, ``LIFT_SIGMA``): pitch ``theta = -(launch
    + alpha)``, roll ``phi = beta``), the rest as ``"uniform"``."""
    from tracking.attitude import LIFT_SIGMA

    if draw not in ("uniform", "prior"):
        raise ValueError(f"draw must be 'uniform' or 'prior', got {draw!r}")
    rng = np.random.default_rng(10_000 + set_seed + (500_000 if draw == "prior" else 0))
    out = []
    for _ in range(n):
        d = {k: rng.uniform(*v) for k, v in RANGES.items()}
        spin = d["spin"] * (1.0 if rng.uniform() < 0.5 else -1.0)
        if draw == "prior":
            alpha, beta = rng.normal(0.0, LIFT_SIGMA, 2)
            d["phi"], d["theta"] = beta, -(d["launch"] + alpha)
        out.append(InitialState(x=0.5, y=0.0, z=d["z"], vx=d["speed"] * np.cos(d["launch"]),
                                vy=d["vy"], vz=d["speed"] * np.sin(d["launch"]), phi=d["phi"],
                                theta=d["theta"], dgamma=spin))
    return out


def render_clip(throw: InitialState, folder: Path, *, height: float, resolution: str,
                seed: int) -> None:
    """Render ``throw`` (0.6 s, 120 fps, noise 2, motion blur) with the single camera, unless
    ``folder`` already holds it."""
    from synthetic_video import render_throw, single_rig

    if (folder / "truth.csv").is_file():
        return
    rig = single_rig(resolution=SIZES[resolution], height=height)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        render_throw(throw, rig, folder, duration=0.6, noise=2.0, blur=True, seed=seed,
                     write_rrd=False, overwrite=True)


def score_clip(folder: Path) -> dict:
    """Track the clip's attitude and score its branch and its normalised errors against truth."""
    from attitude_held_prior import clip_inputs

    from tracking import track_attitude
    from tracking.attitude import MIN_BRANCH, mirror_angles
    from tracking.attitude_shape import disc_normal

    inp = clip_inputs(folder)
    rig, sm, truth = inp["rig"], inp["sm"], inp["truth"]
    res = sm["result"]
    att = track_attitude(inp["meas"], list(rig.cameras), rig.names, res.t, res.states,
                         sm["groups"], res.used, radius=inp["radius"])
    rays = res.states[:, :3] - rig.cameras[0].center
    a, b = att.branch, mirror_angles(att.branch, rays)
    true = np.array([truth[round(float(x), 6)] for x in att.t])
    nt, na, nb = (disc_normal(x[:, 0], x[:, 1]) for x in (true, a, b))
    da, db = np.sum((nt - na) ** 2, axis=1), np.sum((nt - nb) ** 2, axis=1)
    with (folder / "truth.csv").open(newline="") as fh:
        opening = [float(np.degrees(np.arcsin(float(r["minor"]) / float(r["major"]))))
                   for r in csv.DictReader(fh) if r["visible"] == "1"]
    raw_true = np.array([truth[round(float(x), 6)] for x in att.raw_t])
    # sigma's parts (median over the clip, per angle): the branches' spread as the mixture counts
    # it (none where a branch is dropped), and the raw attitudes' clip-common terms in all
    w = att.branch_weight
    wm = 1.0 if w >= 1.0 - MIN_BRANCH else 0.0 if w <= MIN_BRANCH else w
    spread = np.sqrt(wm * (1.0 - wm)) * np.abs(a - b)
    common = np.sqrt(np.einsum("kir,kir->ki", att.common, att.common))
    return {"clip": folder.name, "w": att.branch_weight, "on_chosen": bool(da.sum() < db.sum()),
            "samples_on_chosen": float(np.mean(da < db)),
            "separation_deg": float(np.degrees(np.median(np.linalg.norm(a - b, axis=1)))),
            "opening_deg": [min(opening), max(opening)],
            "spread_deg": np.degrees(np.median(spread, 0)).tolist(),
            "sigma_deg": np.degrees(np.median(att.sigma, 0)).tolist(),
            "raw_common_deg": np.degrees(np.median(common, 0)).tolist(),
            "raw_sigma_deg": np.degrees(np.median(att.raw_sigma, 0)).tolist(),
            "smoothed": {"e": (att.angles - true).tolist(), "s": att.sigma.tolist()},
            "raw": {"e": (att.raw_angles - raw_true).tolist(), "s": att.raw_sigma.tolist()}}


def zstats(rs: list[dict], kind: str) -> str:
    """Pooled normalised errors (phi, theta) of the clips' ``kind`` attitudes: the RMS error
    (deg) and the std and RMS of ``(estimate - truth) / sigma``."""
    from attitude_held_prior import pooled

    return pooled([(np.array(r[kind]["e"]), np.array(r[kind]["s"])) for r in rs])


def clip_line(r: dict) -> str:
    zs = np.array(r["smoothed"]["e"]) / np.array(r["smoothed"]["s"])
    zr = np.array(r["raw"]["e"]) / np.array(r["raw"]["s"])
    w = r["w"]
    pred = np.sqrt((1 - w) / w) if r["on_chosen"] else np.sqrt(w / (1 - w))
    return (f"{r['clip']:28s} open {r['opening_deg'][0]:4.1f}-{r['opening_deg'][1]:4.1f} deg  "
            f"w {w:.3f}  truth on chosen {'yes' if r['on_chosen'] else 'NO '} "
            f"(samples {r['samples_on_chosen']:.2f})  branches {r['separation_deg']:5.1f} deg apart  "
            f"mixture z {pred:.2f}  sigma (deg, phi theta): smoothed {np.round(r['sigma_deg'], 2)} "
            f"of which spread {np.round(r['spread_deg'], 2)}, raw {np.round(r['raw_sigma_deg'], 2)} "
            f"of which common {np.round(r['raw_common_deg'], 2)} | smoothed z RMS "
            f"{np.sqrt(np.mean(zs**2, 0)).round(2)} "
            f"raw z RMS {np.sqrt(np.mean(zr**2, 0)).round(2)}")


def calibration(rs: list[dict],
                edges: tuple[float, ...] = (0.0, 0.6, 0.7, 0.8, 0.9, 0.99, 1.0001)) -> list[str]:
    """Lines: over all clips and per bin of ``w``, the clips, their mean ``w`` and the fraction
    with the truth on the chosen branch (with the spread a calibrated ``w`` gives it), the
    fraction of samples, and the log score of ``w`` against its expectation."""
    w = np.array([r["w"] for r in rs])
    on = np.array([r["on_chosen"] for r in rs], dtype=float)
    samples = np.array([r["samples_on_chosen"] for r in rs])
    lines = [f"all: {len(rs)} clips, mean w {w.mean():.3f}, truth on the chosen branch "
             f"{on.mean():.3f} +- {np.sqrt(w @ (1 - w)) / len(rs):.3f} (expected spread), "
             f"samples {samples.mean():.3f}; log score {np.mean(np.log(np.where(on > 0, w, 1 - w))):.3f} "
             f"(expected {np.mean(w * np.log(w) + (1 - w) * np.log(1 - w)):.3f})"]
    for lo, hi in zip(edges[:-1], edges[1:], strict=True):
        sel = (w >= lo) & (w < hi)
        if sel.any():
            p = w[sel].mean()
            lines.append(f"w in [{lo:.2f}, {min(hi, 1.0):.2f}): {sel.sum():2d} clips, mean w "
                         f"{p:.3f}, on chosen {on[sel].mean():.3f} (expected spread +- "
                         f"{np.sqrt(w[sel] @ (1 - w[sel])) / sel.sum():.3f}), samples "
                         f"{samples[sel].mean():.3f}")
    return lines


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--keep", default=None, help="renders' folder (reused; needed unless --pool)")
    ap.add_argument("--throws", type=int, default=16, help="throws in the set")
    ap.add_argument("--set", type=int, default=0, help="which set of throws (disjoint per value)")
    ap.add_argument("--draw", default="uniform", choices=("uniform", "prior"),
                    help="how the throws' attitudes are drawn (throw_set)")
    ap.add_argument("--height", type=float, default=3.0, help="camera height, m")
    ap.add_argument("--resolution", default="720", choices=sorted(SIZES))
    ap.add_argument("--reference", type=int, nargs="*", default=None,
                    help="score the reference throw's renders of these seeds instead")
    ap.add_argument("--out", default=None, help="write every clip's scores (JSON)")
    ap.add_argument("--pool", nargs="+", default=None, metavar="JSON",
                    help="print the calibration and pooled errors of saved --out files instead")
    args = ap.parse_args(argv)
    if args.pool:
        return report([r for f in args.pool for r in json.loads(Path(f).read_text())])
    if args.keep is None:
        ap.error("--keep is needed (the renders' folder)")
    root = Path(args.keep)
    root.mkdir(parents=True, exist_ok=True)
    h = f"{args.height:g}"
    if args.reference is not None:
        jobs = [(REFERENCE_THROW, root / f"single_{h}_{args.resolution}_{s}", s)
                for s in args.reference]
    else:
        tag = "" if args.draw == "uniform" else args.draw
        jobs = [(th, root / f"{tag}set{args.set}_{i:02d}_single_{h}_{args.resolution}", i + 1)
                for i, th in enumerate(throw_set(args.throws, args.set, draw=args.draw))]
    rs = []
    for throw, folder, seed in jobs:
        render_clip(throw, folder, height=args.height, resolution=args.resolution, seed=seed)
        try:
            r = score_clip(folder)
        except (ValueError, TypeError) as exc:  # no usable ellipse / no attitude
            print(f"{folder.name:28s} not scored: {exc}", flush=True)
            continue
        r["throw"] = throw.to_array().tolist()
        rs.append(r)
        print(clip_line(r), flush=True)
    if args.out and rs:
        Path(args.out).write_text(json.dumps(rs))
    return report(rs)


def report(rs: list[dict]) -> int:
    """Print the calibration of ``w`` and the pooled normalised errors of scored clips."""
    if not rs:
        return 1
    print("calibration of w (clips):")
    print("\n".join(calibration(rs)))
    for kind in ("smoothed", "raw"):
        print(f"pooled {kind:8s} (phi, theta): {zstats(rs, kind)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
