"""Synthetic camera footage of a simulated disc flight (H.264 MP4 + rig + truth + rerun file).

``render_throw`` films a throw or trajectory with every camera of a rig, in the clean scene or
the realistic ``field`` scene (``FieldScene``: thrower, people, flicker, shake, ...), optionally
with survey markers on the field; ``render_board`` films a calibration board waved in front of a
camera; ``standard_rig`` gives rigs that frame the reference throw; ``example_dir`` is the shipped
example render.
"""

from .board import BoardRender, render_board
from .disc_image import DiscPainter, pixel_truth, rim_points
from .encode import VideoWriter
from .example import example_dir
from .field import DISC_COLOURS, FieldScene, contrast, luma
from .markers import DEFAULT_MARKERS, FieldMarker, paint_markers
from .render import SCENES, TRUTH_COLUMNS, RenderResult, render_throw
from .rigs import RIG_NAMES, single_rig, standard_rig, stereo_rig
from .scene import BackgroundLook, SensorNoise, Walkers, background_layers, render_background
from .thrower import HeldFlight, Thrower
from .timing import FlightSampler, n_frames

__all__ = [
    "DEFAULT_MARKERS",
    "DISC_COLOURS",
    "RIG_NAMES",
    "SCENES",
    "TRUTH_COLUMNS",
    "BackgroundLook",
    "BoardRender",
    "DiscPainter",
    "FieldMarker",
    "FieldScene",
    "FlightSampler",
    "HeldFlight",
    "RenderResult",
    "SensorNoise",
    "Thrower",
    "VideoWriter",
    "Walkers",
    "background_layers",
    "contrast",
    "example_dir",
    "luma",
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
