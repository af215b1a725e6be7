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
from readtheroom.perception.tracking import ByteTracker

__all__ = [
    "DEFAULT_BACKEND",
    "POSE_BACKENDS",
    "ByteTracker",
    "PoseBackend",
    "create_backend",
    "extract_keypoints",
    "keypoints_for",
    "shoulder_distance_m",
]
