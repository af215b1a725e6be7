"""ByteTracker's matching without scipy for small scenes (perception.tracking._matched):
the kept pairs are scipy's linear_sum_assignment's, ties and rectangles included."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from readtheroom.perception import tracking
from readtheroom.perception.tracking import _matched, _scipy_matched


@pytest.mark.parametrize("shape", [(1, 1), (1, 3), (3, 1), (2, 2), (2, 3), (3, 2), (4, 4), (5, 5)])
def test_small_problems_keep_scipys_pairs(shape: tuple[int, int]) -> None:
    rng = np.random.default_rng(sum(shape))
    for trial in range(300):
        iou = rng.random(shape)
        if trial % 3 == 0:  # most boxes overlap nothing: many tied assignments
            iou[rng.random(shape) < 0.6] = 0.0
        if trial % 5 == 0:  # exact ties between positive overlaps
            iou = np.round(iou * 4) / 4
        assert _matched(iou, 0.2) == _scipy_matched(iou, 0.2), iou


def test_a_tie_that_changes_the_pairs_is_scipys_choice(monkeypatch: pytest.MonkeyPatch) -> None:
    asked: list[int] = []
    real = tracking._scipy_matched

    def spy(iou: np.ndarray, min_iou: float) -> list[tuple[int, int]]:
        asked.append(1)
        return real(iou, min_iou)

    monkeypatch.setattr(tracking, "_scipy_matched", spy)
    tied = np.array([[0.5, 0.5]])  # one box overlapping two tracks alike
    assert _matched(tied, 0.2) == real(tied, 0.2)
    assert asked
    asked.clear()
    assert _matched(np.array([[0.7, 0.0], [0.0, 0.0]]), 0.2) == [(0, 0)]  # ties below min_iou
    assert not asked


def test_a_large_problem_goes_to_scipy() -> None:
    iou = np.random.default_rng(0).random((7, 7))
    assert _matched(iou, 0.2) == _scipy_matched(iou, 0.2)


_TWO_PEOPLE = """
import sys
import numpy as np
from readtheroom.perception.tracking import ByteTracker
tracker = ByteTracker()
for step in range(20):
    boxes = np.array([[10 + step, 10, 60 + step, 120], [200 - step, 15, 250 - step, 125]])
    assert list(tracker.update(boxes, np.array([0.9, 0.8]))) == [1, 2]
print("scipy.optimize" in sys.modules)
"""


def test_tracking_two_people_does_not_import_scipy_optimize() -> None:
    # a fresh interpreter: this one may have imported scipy.optimize for another test
    out = subprocess.run(
        [sys.executable, "-c", _TWO_PEOPLE], capture_output=True, text=True, check=True
    )
    assert out.stdout.strip() == "False"
