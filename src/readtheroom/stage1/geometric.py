"""A training-free gaze-shift detector: a fast head turn that ends facing the camera.

It reads the head-yaw features of each window (features.view_features: a yaw estimate
from the nose's place between the ears), the same window rows the boosting model
scores, and fires when the window ends with the head within ``frontal_deg`` of the
camera after turning toward it by at least ``turn_deg``, at least ``fast_turn_deg`` of
that within a third of a second.

A turn away ends less frontal than it started, and pitch (nods, looking down) and roll
move the nose across the ear line, not along it, so none of them fires. From keypoints
alone a return from a look down is not detected: a look down and a look back up are the
same motion seen from either end (features.view_features). With the head-pose stream
(perception.head_pose) the three features measure the face's angle from the camera
instead (features.off_axis_deg), and a return from a look down or a chin-up is a turn
toward the camera like any other; windows without the stream keep the ears' yaw. The
score is a logistic of the smallest margin of the three conditions (0.5 exactly at the
thresholds), so the gate's threshold of 0.5 means "all three met".
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from readtheroom.errors import StageOneError
from readtheroom.stage1.detectors import DETECTORS
from readtheroom.stage1.features import F64, FEATURE_NAMES, N_FEATURES

YAW_END = FEATURE_NAMES.index("head_yaw_end_deg")
YAW_TURN = FEATURE_NAMES.index("head_yaw_turn_deg")
YAW_FAST = FEATURE_NAMES.index("head_yaw_fast_turn_deg")


@DETECTORS.register("geometric")
@dataclass
class GeometricDetector:
    frontal_deg: float = 10.0
    turn_deg: float = 15.0
    fast_turn_deg: float = 10.0
    sharpness: float = 1.0  # logistic slope per degree of margin
    fps: float = 15.0
    window_s: float = 2.0

    def score_windows(self, x: F64) -> F64:
        a = np.asarray(x, dtype=np.float64)
        if a.ndim != 2 or a.shape[1] != N_FEATURES:
            raise StageOneError(
                f"GeometricDetector: windows must have {N_FEATURES} feature columns, "
                f"got shape {a.shape}"
            )
        margin = np.minimum.reduce(
            (
                self.frontal_deg - a[:, YAW_END],
                a[:, YAW_TURN] - self.turn_deg,
                a[:, YAW_FAST] - self.fast_turn_deg,
            )
        )
        with np.errstate(over="ignore", invalid="ignore"):
            p = 1.0 / (1.0 + np.exp(-self.sharpness * margin))
        return np.where(np.isnan(margin), 0.0, p)

    def predict_proba(self, x: F64) -> F64:
        """Both columns, like a scikit-learn classifier (for the classifier metrics)."""
        p = self.score_windows(x)
        return np.column_stack((1.0 - p, p))

    def describe(self) -> str:
        return (
            f"geometric (training-free): ends within {self.frontal_deg:g} deg of frontal "
            f"after a head turn toward the camera of >= {self.turn_deg:g} deg, "
            f">= {self.fast_turn_deg:g} deg of it in 0.33 s"
        )


__all__ = ["GeometricDetector"]
