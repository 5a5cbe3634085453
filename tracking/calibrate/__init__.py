"""Calibrate cameras into a rig: intrinsics from a board clip, pose from surveyed points,
time offsets of unsynchronised cameras from the disc's tracks (the ``calibrate`` command)."""

from .boards import Board
from .covariance import INTRINSIC_NAMES, field_std, image_grid, intrinsic_covariance, undistortion_field
from .intrinsics import BoardView, IntrinsicsResult, calibrate_intrinsics, detect_views
from .pose import (
    PointSet,
    PoseResult,
    board_on_ground,
    read_points,
    refine_points,
    rotation_error_deg,
    solve_pose,
)
from .time_offset import ImageTrack, PairOffset, estimate_offset, estimate_time_offsets, image_tracks

__all__ = [
    "INTRINSIC_NAMES",
    "Board",
    "BoardView",
    "ImageTrack",
    "IntrinsicsResult",
    "PairOffset",
    "PointSet",
    "PoseResult",
    "board_on_ground",
    "calibrate_intrinsics",
    "detect_views",
    "estimate_offset",
    "estimate_time_offsets",
    "field_std",
    "image_grid",
    "image_tracks",
    "intrinsic_covariance",
    "read_points",
    "refine_points",
    "rotation_error_deg",
    "solve_pose",
    "undistortion_field",
]
