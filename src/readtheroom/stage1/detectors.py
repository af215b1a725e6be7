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


def body_rate_mismatch(detector: Detector, body_fps: float | None) -> str | None:
    """One line when ``detector`` was trained on keypoints made with the whole body at
    other rates (perception.head_led) than ``body_fps``, the rate of a run's keypoints
    (None: unknown; no line either when the detector's file does not say). Between body
    frames the head keypoints move with the face, so their velocities, which the trained
    detector reads, differ."""
    rates = getattr(detector, "metadata_", {}).get("body_fps")
    if not rates or body_fps is None or float(body_fps) in rates:
        return None
    trained = " or ".join(_hz(r) for r in rates)
    return (
        f"warning: the detector was trained on keypoints with the body {trained} and "
        f"these have it {_hz(body_fps)}; pass --body-fps {rates[0]:g}, or retrain it on "
        f"keypoints from `readtheroom keypoints --body-fps {body_fps:g}`"
    )


def mixed_body_rates(rates: list[float]) -> str | None:
    """One line when a detector's training keypoints were made at several body rates
    (``train`` says it; a run has one)."""
    if len(rates) < 2:
        return None
    return (
        f"warning: the training keypoints were made with the body "
        f"{' and '.join(_hz(r) for r in rates)}; a run makes them at one rate: make them "
        "again with one `readtheroom keypoints --body-fps HZ`"
    )


def _hz(rate: float) -> str:
    return f"at {rate:g} Hz" if rate else "on every frame"


# The training-free detectors register themselves as their module is imported (light:
# no scikit-learn); trained ones are files.
from readtheroom.stage1 import geometric as _geometric  # noqa: E402, F401

__all__ = [
    "DEFAULT_DETECTOR",
    "DETECTORS",
    "Detector",
    "body_rate_mismatch",
    "head_pose_mismatch",
    "load_detector",
    "mixed_body_rates",
]
