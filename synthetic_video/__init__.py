"""Synthetic camera footage of a simulated disc flight (H.264 MP4 + rig + truth + rerun file).

``render_throw`` films a throw or trajectory with every camera of a rig (optionally with survey
markers on the field); ``render_board`` films a calibration board waved in front of a camera;
``standard_rig`` gives rigs that frame the reference throw; ``example_dir`` is the shipped
example render.
"""

from .board import BoardRender, render_board
from .disc_image import DiscPainter, pixel_truth, rim_points
from .encode import VideoWriter
from .example import example_dir
from .markers import DEFAULT_MARKERS, FieldMarker, paint_markers
from .render import TRUTH_COLUMNS, RenderResult, render_throw
from .rigs import RIG_NAMES, single_rig, standard_rig, stereo_rig
from .scene import SensorNoise, Walkers, render_background
from .timing import FlightSampler, n_frames

__all__ = [
    "DEFAULT_MARKERS",
    "RIG_NAMES",
    "TRUTH_COLUMNS",
    "BoardRender",
    "DiscPainter",
    "FieldMarker",
    "FlightSampler",
    "RenderResult",
    "SensorNoise",
    "VideoWriter",
    "Walkers",
    "example_dir",
    "n_frames",
    "paint_markers",
    "pixel_truth",
    "render_background",
    "render_board",
    "render_throw",
    "rim_points",
    "single_rig",
    "standard_rig",
    "stereo_rig",
]
