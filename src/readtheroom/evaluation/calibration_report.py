"""The calibration part of ``eval policies``: ECE and Brier of the held-out (test)
clips before and after calibration, how far that ECE can be trusted, and the diagram."""

from __future__ import annotations

import logging
from collections import Counter
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from readtheroom.decisions import (
    DecisionModel,
    brier_score,
    ece_floor,
    expected_calibration_error,
    leave_one_group_out,
    reliability_diagram,
)
from readtheroom.decisions.fit import Fitted, answer_groups, answers_of
from readtheroom.decisions.streams import PersonStream
from readtheroom.errors import ConfigError

logger = logging.getLogger(__name__)


def _kind_q(model: DecisionModel, p_raw: float, kind: str) -> float:
    cal = model.kind_calibrators.get(kind, model.calibrator)
    return float(cal.calibrate([p_raw])[0])


def calibration_report(
    fitted: Fitted,
    test: Sequence[PersonStream],
    out_dir: Path | None = None,
    train: Sequence[PersonStream] = (),
) -> dict[str, Any]:
    """ECE and Brier on held-out (test) clips before and after calibration; the diagram.

    With ``train``, also how far the test ECE can be trusted (``calibration_uncertainty``):
    the ECE a calibrated-by-construction predictor shows on as many (train) people, and
    the ECE with every day held out in turn.
    """
    p_raw, y, kinds = answers_of(test, with_kinds=True)
    if p_raw.size == 0:
        return {**fitted.calibration, "test_clips": 0}
    q = fitted.model.calibrator.calibrate(p_raw)  # the pooled calibrator: P(I | any clip)
    # Each answer by its kind's calibrator, as a probability among that kind's clips.
    q_kind = np.array(
        [_kind_q(fitted.model, float(v), str(k)) for v, k in zip(p_raw, kinds, strict=True)]
    )
    report = {
        **fitted.calibration,
        "test_clips": int(p_raw.size),
        "test_interact_rate": float(y.mean()),
        "ece_raw": expected_calibration_error(p_raw, y),
        "ece_calibrated": expected_calibration_error(q, y),
        "ece_calibrated_by_kind": expected_calibration_error(q_kind, y),
        "brier_raw": brier_score(p_raw, y),
        "brier_calibrated": brier_score(q, y),
        "brier_calibrated_by_kind": brier_score(q_kind, y),
        "test_clips_by_kind": {str(k): int((kinds == k).sum()) for k in sorted(set(kinds))},
        "test_people": len(test),
    }
    curves = {
        "raw (vote fraction)": (p_raw, y),
        f"calibrated ({fitted.calibration.get('calibrator', '?')})": (q, y),
        "calibrated per clip kind": (q_kind, y),
    }
    if train:
        resolution, held = _resolution_report(train, test, len(test))
        report.update(resolution)
        if held is not None:
            curves["every day held out in turn (all days)"] = held
    if out_dir is not None:
        reliability_diagram(
            out_dir / "reliability.png", curves, title="Stage II P(Interact), held-out clips"
        )
    return report


def _resolution_report(
    train: Sequence[PersonStream], test: Sequence[PersonStream], n_people: int
) -> tuple[dict[str, Any], tuple[np.ndarray, np.ndarray] | None]:
    """The test ECE's resolution (from train people only) and ECE with each day held out
    (and those held-out predictions with their labels, for the diagram)."""
    p_tr, y_tr = answers_of(train)
    floor = ece_floor(p_tr, y_tr, answer_groups(train, by="person"), n_people)
    every = [*train, *test]
    p_all, y_all = answers_of(every)
    days = answer_groups(every)
    out: dict[str, Any] = {
        "ece_floor_at_test_size": {
            "people": floor.n_groups,
            "median": floor.median,
            "p05": floor.p05,
            "p95": floor.p95,
        }
    }
    try:
        held = leave_one_group_out(p_all, y_all, days)
    except ConfigError as err:  # one day, or a day whose absence leaves one class
        logger.info("eval policies: no ECE with each day held out: %s", err)
        return out, None
    out["leave_one_day_out"] = {
        "clips": int(p_all.size),
        "days": len(set(days.tolist())),
        "ece_raw": held.ece_raw,
        "ece_calibrated": held.ece,
        "brier_raw": held.brier_raw,
        "brier_calibrated": held.brier,
        "calibrators": dict(Counter(held.chosen)),
    }
    return out, (held.q, y_all)
