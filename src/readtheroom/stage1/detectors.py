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


# The training-free detectors register themselves as their module is imported (light:
# no scikit-learn); trained ones are files.
from readtheroom.stage1 import geometric as _geometric  # noqa: E402, F401

__all__ = ["DEFAULT_DETECTOR", "DETECTORS", "Detector", "load_detector"]
