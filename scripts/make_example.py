"""Regenerate the built-in example footage in ``synthetic_video/example/``.

    python scripts/make_example.py            # refuses to replace existing files
    python scripts/make_example.py --overwrite

What it renders (deterministic: fixed seed, fixed encoder settings): the seed thesis's
reference throw (:data:`dynamics.REFERENCE_THROW`, seed coefficients) filmed for 2.5 s by the
standard stereo rig (:func:`synthetic_video.stereo_rig`, cameras 14 m apart on the sideline,
3 m up) at 1280x720, 120 fps, 2 ms exposure with motion blur, 2 DN sensor noise, two people
walking in the far field, libx264 CRF 18 preset ``slow``. The disc is 17-34 px wide and the
brightest thing in the image, so detection is easy. Output: ``cam0.mp4``, ``cam1.mp4``,
``rig.json``, ``truth.csv``, ``render.rrd`` (~1.4 MB in all; target < 3 MB). The ``track``
command uses it for ``--example``; :func:`synthetic_video.example_dir` returns the folder.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from dynamics import REFERENCE_THROW
from synthetic_video import render_throw, stereo_rig

EXAMPLE = Path(__file__).resolve().parents[1] / "synthetic_video" / "example"
SETTINGS = dict(duration=2.5, coefficients="seed", noise=2.0, blur=True, seed=0, distractors=2,
                crf=18, preset="slow")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", type=Path, default=EXAMPLE, help=f"folder (default {EXAMPLE})")
    ap.add_argument("--overwrite", action="store_true", help="replace an existing example")
    args = ap.parse_args()
    rig = stereo_rig(fps=120.0, resolution=(1280, 720), exposure=0.002)
    res = render_throw(REFERENCE_THROW, rig, args.out, overwrite=args.overwrite, progress=True, **SETTINGS)
    total = sum(p.stat().st_size for p in res.out.iterdir())
    for p in sorted(res.out.iterdir()):
        print(f"{p.name:<12} {p.stat().st_size / 1e6:7.3f} MB")
    frames = ", ".join(f"{k}: {v} frames" for k, v in res.n_frames.items())
    print(f"{'total':<12} {total / 1e6:7.3f} MB  ({frames})")


if __name__ == "__main__":
    main()
