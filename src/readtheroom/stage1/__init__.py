"""Stage I: cheap preamble detectors that decide when a VLM call is worth making.

Public API::

    head_features, window_features         # the paper's 7 head features, 21 statistics
    GazeShiftDetector                      # scikit-learn estimator (HistGradientBoosting)
    TriggerConfig, PreambleTrigger         # thresholds; streaming trigger (update/reset/scores)
    GateConfig, PreambleGate               # their names before (deprecated aliases)
    DETECTORS, load_detector               # detectors by name (geometric) or file
    DEFAULT_DETECTOR                       # the one run, ros2 run and detect use unnamed
    detect_events, score_frames            # batch: same events as streaming
    build_training_set, train_detector     # windows from annotations; grid search
    distance_only_events, every_2s_calls   # the paper's baselines
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from readtheroom.stage1.baselines import distance_only_events, every_2s_calls
from readtheroom.stage1.config import GateConfig, TriggerConfig
from readtheroom.stage1.dataset import TrainingSet, build_training_set
from readtheroom.stage1.detectors import DEFAULT_DETECTOR, DETECTORS, Detector, load_detector
from readtheroom.stage1.features import (
    FEATURE_NAMES,
    FEATURE_VERSION,
    HEAD_FEATURE_NAMES,
    PAPER_FEATURE_NAMES,
    VIEW_FEATURE_NAMES,
    head_features,
    window_features,
)
from readtheroom.stage1.gate import PreambleGate, PreambleTrigger, detect_events, score_frames

if TYPE_CHECKING:
    from readtheroom.stage1.detector import GazeShiftDetector
    from readtheroom.stage1.training import TrainResult, train_detector

# The learned detector and its training import scikit-learn and scipy (about 3 s of CPU):
# loaded on first use, so that a run with the geometric detector, or `run --help`, does
# not pay for them.
_LAZY = {
    "GazeShiftDetector": "readtheroom.stage1.detector",
    "TrainResult": "readtheroom.stage1.training",
    "train_detector": "readtheroom.stage1.training",
}


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        import importlib

        value = getattr(importlib.import_module(_LAZY[name]), name)
        globals()[name] = value  # later lookups skip this hook
        return value
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


__all__ = [
    "DEFAULT_DETECTOR",
    "DETECTORS",
    "FEATURE_NAMES",
    "FEATURE_VERSION",
    "HEAD_FEATURE_NAMES",
    "PAPER_FEATURE_NAMES",
    "VIEW_FEATURE_NAMES",
    "Detector",
    "GateConfig",
    "GazeShiftDetector",
    "PreambleGate",
    "PreambleTrigger",
    "TrainResult",
    "TrainingSet",
    "TriggerConfig",
    "build_training_set",
    "detect_events",
    "distance_only_events",
    "every_2s_calls",
    "head_features",
    "load_detector",
    "score_frames",
    "train_detector",
    "window_features",
]
