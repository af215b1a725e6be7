"""Detectors by name or by file: the registry the CLI and the evaluations load from.

``load_detector(spec)``: a registered name (``geometric``: training-free) builds that
detector; anything else is a model file from ``readtheroom train`` (skops).
Every detector has ``fps``, ``window_s`` and ``score_windows(X) -> probabilities`` over
the window feature rows (:data:`readtheroom.stage1.features.FEATURE_NAMES`), and
``describe()``: one line saying what it is and what it was trained on.
"""

from __future__ import annotations

from typing import Any, Protocol

from readtheroom.registry import Registry
from readtheroom.stage1.features import F64


class Detector(Protocol):
    fps: float
    window_s: float

    def score_windows(self, x: F64) -> F64: ...

    def predict_proba(self, x: F64) -> F64: ...

    def describe(self) -> str: ...


DETECTORS: Registry[Any] = Registry("Stage I detector")

#: The detector of ``run``, ``ros2 run``, ``detect`` and ``eval realdata`` when none is
#: named: training-free, it meets the paper's Stage I targets on the simulator and is
#: the better one on real footage (docs/stage1.md, "Default").
DEFAULT_DETECTOR = "geometric"


def load_detector(spec: str) -> Detector:
    """A registered detector by name, else a detector file."""
    if spec in DETECTORS:
        det: Detector = DETECTORS.create(spec)
        return det
    from readtheroom.stage1.detector import GazeShiftDetector

    return GazeShiftDetector.load(spec)


def head_pose_mismatch(detector: Detector, with_head_pose: bool) -> str | None:
    """One line when ``detector`` was trained on keypoints with the head-pose stream and
    a run's keypoints have none, or the reverse (None: they agree, or the detector is
    training-free or its file does not say). Its turn features then measure another
    angle than the one it learned (docs/stage1.md, "the head-pose stream")."""
    share = getattr(detector, "metadata_", {}).get("head_pose_fraction")
    if share is None or (share > 0) == with_head_pose:
        return None
    if with_head_pose:
        return (
            "warning: the detector was trained on keypoints without the head-pose stream "
            "and this run adds it (face-mesh turns, not ear yaw); retrain it on keypoints "
            "from `readtheroom keypoints`, which add the same stream"
        )
    return (
        f"warning: the detector was trained with the head-pose stream on {share:.0%} of its "
        "keypoint rows and this run's keypoints have none; use the pose backend it was "
        "trained with (mediapipe adds the face mesh) or retrain it on these keypoints"
    )


# The training-free detectors register themselves as their module is imported (light:
# no scikit-learn); trained ones are files.
from readtheroom.stage1 import geometric as _geometric  # noqa: E402, F401

__all__ = ["DEFAULT_DETECTOR", "DETECTORS", "Detector", "head_pose_mismatch", "load_detector"]
