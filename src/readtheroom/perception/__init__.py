"""Perception: people tracked with COCO-17 keypoints and distance, from video and bags.

Backends (chosen by name, :data:`POSE_BACKENDS`): ``mediapipe`` (default, models inside
the wheel, offline), ``rtmlib`` and ``ultralytics`` (optional extras), ``zed`` (the ZED
SDK's skeletons recorded in the bag), ``precomputed`` (a keypoints Parquet file).
"""

from readtheroom.perception.base import (
    DEFAULT_BACKEND,
    POSE_BACKENDS,
    PoseBackend,
    create_backend,
)
from readtheroom.perception.distance import shoulder_distance_m
from readtheroom.perception.extract import extract_keypoints, keypoints_for
from readtheroom.perception.pose_rate import PoseAtRate, at_rate, frames_per_pose
from readtheroom.perception.tracking import ByteTracker
from readtheroom.perception.working_size import (
    DEFAULT_POSE_WIDTH_PX,
    WorkingSizePose,
    at_working_size,
)

__all__ = [
    "DEFAULT_BACKEND",
    "DEFAULT_POSE_WIDTH_PX",
    "POSE_BACKENDS",
    "ByteTracker",
    "PoseAtRate",
    "PoseBackend",
    "WorkingSizePose",
    "at_rate",
    "at_working_size",
    "create_backend",
    "extract_keypoints",
    "frames_per_pose",
    "keypoints_for",
    "shoulder_distance_m",
]
