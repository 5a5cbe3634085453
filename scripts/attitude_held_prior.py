"""Honesty of a single camera's attitude sigma where its held imaging parameters are off.

A single camera holds its blur ``b'`` and squash ``kappa`` at a prior (``IMAGING_PRIOR``, blur
0.4 +- 0.4 px^2, squash 1 +- 0.05) and counts each one-sigma effect as an error common to the
clip. On one clip that error is one draw: the renders' own values sit near the priors'
centres, so the normalised errors of ``scripts/attitude_accuracy.py`` say only that sigma is
wider than the errors there. The fair check draws the error as the prior says: per clip the
render's own ``(b', kappa)`` (fitted to the measured ellipses with the *true* attitude and the
tracked positions, :func:`render_imaging`), then ``--draws`` priors whose centres are that
value plus an offset drawn from the prior's sigma (the same as a truth drawn about a fixed
centre, to first order), each tracked, and the normalised errors ``(estimate - truth)/sigma``
pooled over draws and clips (and, for comparison, those of the same clips held at the
prior's centre). Usage::

    python scripts/attitude_held_prior.py --keep /tmp/att_acc --draws 12 single:7:1080:1 ...

Cases as in ``scripts/attitude_accuracy.py`` (its renders under ``--keep`` are reused).
"""

from __future__ import annotations

import argparse
import csv
import sys
from pathlib import Path

import numpy as np
from scipy.optimize import least_squares

sys.path.insert(0, str(Path(__file__).resolve().parent))
from attitude_accuracy import run_case  # noqa: E402  (renders the case, or reuses it)


def clip_inputs(folder: Path) -> dict:
    """The measurements, position track and truth of a rendered single-camera clip."""
    from tracking import load_rig
    from tracking.back_end import disc_diameter, smooth_measurements
    from tracking.pipeline import detect_all, resolve_inputs

    rig = load_rig(folder / "rig.json")
    paths, rig = resolve_inputs((), rig)
    meas, _ = detect_all(paths, rig)
    sm = smooth_measurements(meas, rig, attitude=False)
    with (folder / "truth.csv").open(newline="") as fh:
        truth = {round(float(r["t"]), 6): (float(r["phi"]), float(r["theta"]))
                 for r in csv.DictReader(fh)}
    return {"rig": rig, "meas": meas, "sm": sm, "truth": truth, "radius": 0.5 * disc_diameter()}


def render_imaging(inp: dict) -> np.ndarray:
    """The render's ``(b' px^2, kappa)``: least squares of the measured shape vectors against
    the shapes predicted from the true attitude at the tracked positions (kept detections)."""
    from tracking.attitude_shape import ShapeModel, measured_shape, shape_vector

    rig, res, truth = inp["rig"], inp["sm"]["result"], inp["truth"]
    cam = rig[0]
    rows = [(o, k) for k, (g, u) in enumerate(zip(inp["sm"]["groups"], res.used, strict=True))
            for o, ok in zip(g, u, strict=True) if ok]
    times = {round(o.t, 9) for o, _ in rows}
    ms = [m for m in inp["meas"] if round(m.t, 9) in times and np.isfinite(m.minor)]
    k_of = {round(o.t, 9): k for o, k in rows}
    k = np.array([k_of[round(m.t, 9)] for m in ms])
    T, tr = measured_shape(cam, np.array([[m.u, m.v] for m in ms]), np.array([m.major for m in ms]),
                           np.array([m.minor for m in ms]), np.array([m.angle for m in ms]))
    w = shape_vector(T, tr)
    ang = np.array([truth[round(float(res.t[j]), 6)] for j in k])
    model = ShapeModel([cam], np.zeros(len(k), dtype=int), res.states[k, :3], inp["radius"])
    fit = least_squares(lambda p: (w - model.predict(ang, np.tile(p, (len(k), 1)))).ravel(),
                        [0.4, 1.0])
    return fit.x


#: Offsets (in prior sigmas of blur, squash) whose second moments are the prior's: the four
#: points +-sqrt(2) along each parameter (no luck of the draw; ``--quadrature``).
QUADRATURE = np.sqrt(2.0) * np.array([[1.0, 0.0], [-1.0, 0.0], [0.0, 1.0], [0.0, -1.0]])


def drawn_errors(inp: dict, imaging: np.ndarray, draws: int, seed: int, *,
                 quadrature: bool = False) -> dict:
    """Normalised errors (smoothed and raw, phi and theta) of ``draws`` tracks, each with the
    held imaging parameters' centres at ``imaging`` plus an offset drawn from the prior (or of
    the :data:`QUADRATURE` offsets)."""
    from tracking import track_attitude
    from tracking.attitude_filter import IMAGING_PRIOR

    (_, sb), (_, sq) = IMAGING_PRIOR
    rng = np.random.default_rng(seed)
    rig, sm, truth = inp["rig"], inp["sm"], inp["truth"]
    res = sm["result"]
    out: dict[str, list] = {"smoothed": [], "raw": [], "offsets": []}
    for d in (QUADRATURE if quadrature else rng.standard_normal((draws, 2))):
        prior = ((imaging[0] + d[0] * sb, sb), (imaging[1] + d[1] * sq, sq))
        att = track_attitude(inp["meas"], list(rig.cameras), rig.names, res.t, res.states,
                             sm["groups"], res.used, radius=inp["radius"], imaging_prior=prior)
        for kind, t, a, s in (("smoothed", att.t, att.angles, att.sigma),
                              ("raw", att.raw_t, att.raw_angles, att.raw_sigma)):
            e = a - np.array([truth[round(float(x), 6)] for x in t])
            out[kind].append((e, s))
        out["offsets"].append(d.tolist())
    return out


def shift_check(inp: dict, imaging: np.ndarray) -> dict:
    """Tracks held at the render's own values and one prior sigma either side of them, per
    parameter: the raw attitude's shift between the two against the common direction the
    centred track counts for that parameter (``ratio`` ~1 where the common term is right), and
    the centred track's raw RMS error against the median of its sigma without the common
    terms, with its noise (the radial slow share and its time constant)."""
    from tracking import track_attitude
    from tracking.attitude_filter import IMAGING_PRIOR

    rig, sm, truth = inp["rig"], inp["sm"], inp["truth"]
    res = sm["result"]
    sd = np.array([IMAGING_PRIOR[0][1], IMAGING_PRIOR[1][1]])

    def run(offset: np.ndarray):
        c = imaging + offset * sd
        return track_attitude(inp["meas"], list(rig.cameras), rig.names, res.t, res.states,
                              sm["groups"], res.used, radius=inp["radius"],
                              imaging_prior=((c[0], sd[0]), (c[1], sd[1])))

    att = run(np.zeros(2))
    e = att.raw_angles - np.array([truth[round(float(x), 6)] for x in att.raw_t])
    cc = att.common @ np.transpose(att.common, (0, 2, 1))
    own = np.sqrt(np.einsum("kii->ki", att.raw_cov - cc))
    ratio = []
    for i in range(2):
        # the raw attitudes at the times all three tracks have (the gate may differ)
        plus, minus = run(np.eye(2)[i]), run(-np.eye(2)[i])
        common_t, ia, ip = np.intersect1d(att.raw_t, plus.raw_t, return_indices=True)
        _, jm, im = np.intersect1d(common_t, minus.raw_t, return_indices=True)
        shift = 0.5 * (plus.raw_angles[ip[jm]] - minus.raw_angles[im])
        # its linear effect on the chosen branch: the common columns 2i, 2i + 1 are sqrt(w) of
        # its two-point directions p / sqrt(2), -m / sqrt(2) (tracking.attitude._two_point)
        c = (att.common[ia[jm], :, 2 * i] + att.common[ia[jm], :, 2 * i + 1]) / np.sqrt(2.0)
        ratio.append(float(np.sum(shift * c) / np.sum(c * c)))
    return {"ratio": ratio, "raw_rms_deg": np.degrees(np.sqrt(np.mean(e**2, 0))),
            "own_sigma_deg": np.degrees(np.median(own, 0)),
            "common_deg": np.degrees(np.median(np.sqrt(np.einsum("kii->ki", cc)), 0)),
            "slow_fraction": att.noise.slow_fraction, "slow_tau_s": att.noise.slow_tau}


def pooled(pairs: list) -> str:
    e = np.concatenate([p[0] for p in pairs])
    s = np.concatenate([p[1] for p in pairs])
    z = e / s
    return (f"RMS {np.degrees(np.sqrt(np.mean(e**2, 0))).round(3)} deg, z std {z.std(0).round(2)} "
            f"RMS {np.sqrt(np.mean(z**2, 0)).round(2)}")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("cases", nargs="+", help="single:height:resolution:seed")
    ap.add_argument("--keep", required=True, help="renders' folder (reused)")
    ap.add_argument("--draws", type=int, default=12, help="held priors drawn per clip")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--quadrature", action="store_true",
                    help="the four offsets +-sqrt(2) sigma per parameter instead of random draws")
    args = ap.parse_args(argv)
    root = Path(args.keep)
    groups: dict[str, list] = {}
    for i, case in enumerate(args.cases):
        base = run_case(case, root)
        inp = clip_inputs(root / case.replace(":", "_"))
        imaging = render_imaging(inp)
        r = drawn_errors(inp, imaging, args.draws, args.seed + 1000 * i,
                         quadrature=args.quadrature)
        cfg = " ".join(case.split(":")[:3])
        g = groups.setdefault(cfg, {"smoothed": [], "raw": [], "smoothed at the prior": [],
                                    "raw at the prior": []})
        for kind in ("smoothed", "raw"):
            g[kind].extend(r[kind])
            g[f"{kind} at the prior"].append((np.array(base[kind]["e"]), np.array(base[kind]["s"])))
        sc = shift_check(inp, imaging)
        print(f"{case:20s} render b' {imaging[0]:.3f} px^2, kappa {imaging[1]:.3f} | smoothed "
              f"{pooled(r['smoothed'])} | raw {pooled(r['raw'])}", flush=True)
        print(f"{'':20s} shift / common (blur, squash) {np.round(sc['ratio'], 2)}; held at the "
              f"render's: raw RMS {sc['raw_rms_deg'].round(3)} deg, sigma without the common "
              f"terms {sc['own_sigma_deg'].round(3)}, common {sc['common_deg'].round(3)} deg; "
              f"radial slow share {sc['slow_fraction']:.2f}, tau {sc['slow_tau_s']:.2f} s",
              flush=True)
    print("pooled over clips and draws (phi, theta):")
    for cfg, g in groups.items():
        for kind, pairs in g.items():
            print(f"{cfg:16s} {kind:22s} {pooled(pairs)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
