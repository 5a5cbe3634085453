"""Find the disc in video, recover 3D positions from calibrated cameras, and smooth them."""

from .attitude import AttitudeResult, estimate_attitude, mirror_angles, track_attitude
from .attitude_filter import AttitudeFilter, AttitudeNoise
from .attitude_shape import ShapeModel, disc_normal, normal_angles
from .back_end import Measurement
from .background import BackgroundModel, Foreground
from .camera import Camera
from .clock import ClockCheck, check_clocks
from .detect import Blob, measure_blobs
from .disc_fit import fit_known_disc
from .pipeline import DiscNotFoundError, track
from .rig import Rig, check_rig, load_rig, save_rig
from .rrlog import log_camera, log_rig, log_video, to_rerun_pixels
from .smoother import NoiseModel, TrackSmoother
from .track_result import ATTITUDE_HEADER, MEASUREMENT_HEADER, TRACK_HEADER, Track
from .triangulate import Observation, triangulate_dlt
from .video import Frame, VideoInfo, iter_frames, probe_video

__all__ = [
    "ATTITUDE_HEADER",
    "AttitudeFilter",
    "AttitudeNoise",
    "AttitudeResult",
    "BackgroundModel",
    "Blob",
    "Camera",
    "ClockCheck",
    "DiscNotFoundError",
    "Foreground",
    "Frame",
    "MEASUREMENT_HEADER",
    "Measurement",
    "NoiseModel",
    "Observation",
    "Rig",
    "ShapeModel",
    "TRACK_HEADER",
    "Track",
    "TrackSmoother",
    "check_clocks",
    "check_rig",
    "VideoInfo",
    "disc_normal",
    "estimate_attitude",
    "fit_known_disc",
    "iter_frames",
    "load_rig",
    "log_camera",
    "log_rig",
    "log_video",
    "measure_blobs",
    "mirror_angles",
    "normal_angles",
    "probe_video",
    "save_rig",
    "to_rerun_pixels",
    "track",
    "track_attitude",
    "triangulate_dlt",
]
