"""``eval policies``: every policy x gate on the test split, against the simulator's truth.

The decision model is fitted on the train split's person streams
(:func:`readtheroom.decisions.fit.fit_decision_model`, as ``train decisions`` fits it);
every policy x gate is then replayed on the test split's streams through the engine's
own decision layer (:mod:`readtheroom.evaluation.replay`), so a combination makes here
the calls and decisions the streaming engine makes (``eval decisions`` scores a run).
Answers are computed once per clip and shared by all combinations, so every combination
sees the same Stage II behaviour and differs only in when it asks and what it does.

Modules: ``evaluation.streams`` (from a dataset), ``evaluation.replay`` (the replay and
its scoring), ``evaluation.calibration_report``, ``evaluation.replay_plots``.
"""

from __future__ import annotations

import logging
import os
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from readtheroom.atomic import write_json
from readtheroom.decisions import Costs
from readtheroom.decisions.fit import (
    Fitted,
    answer_groups,
    answers_of,
    belief_log_loss,
    fit_decision_model,
    fit_evidence_weight,
    fit_on_train,
    preamble_rate,
    preamble_ratios,
)
from readtheroom.decisions.streams import PersonStream, Tick
from readtheroom.errors import EvaluationError
from readtheroom.evaluation.calibration_report import calibration_report
from readtheroom.evaluation.replay import (
    C_VLM_SWEEP,
    PAPER,
    PersonDecision,
    PolicyRow,
    evaluate_streams,
    frontier,
    run_person,
    score,
)
from readtheroom.evaluation.replay_plots import format_table, plot_rows
from readtheroom.evaluation.stream_tasks import StreamsJob, episode_streams, people_of
from readtheroom.executors import Executor, ResumedBatch, run_resumable
from readtheroom.records import Action

log = logging.getLogger(__name__)

#: The name ``PersonDecision`` had here (kept for one release).
Outcome = PersonDecision

__all__ = [
    "C_VLM_SWEEP",
    "PAPER",
    "Fitted",
    "Outcome",
    "PersonDecision",
    "PersonStream",
    "PolicyEvaluation",
    "PolicyRow",
    "Tick",
    "answer_groups",
    "answers_of",
    "belief_log_loss",
    "calibration_report",
    "evaluate_dataset",
    "evaluate_streams",
    "fit_decision_model",
    "fit_evidence_weight",
    "fit_on_train",
    "format_table",
    "frontier",
    "plot_rows",
    "preamble_rate",
    "preamble_ratios",
    "run_person",
    "score",
    "write_outputs",
]


def write_outputs(
    out_dir: Path,
    rows: Sequence[PolicyRow],
    calibration: Mapping[str, Any],
    meta: Mapping[str, Any],
    sweep: Sequence[Mapping[str, Any]] = (),
) -> None:
    out_dir.mkdir(parents=True, exist_ok=True)
    write_json(out_dir / "policies.json", [asdict(r) for r in rows])
    write_json(out_dir / "calibration.json", dict(calibration))
    write_json(out_dir / "meta.json", dict(meta))
    write_json(out_dir / "frontier.json", list(sweep))
    plot_rows(out_dir / "policies.png", rows, sweep)


@dataclass(frozen=True)
class PolicyEvaluation:
    rows: list[PolicyRow]
    calibration: dict[str, Any]
    meta: dict[str, Any]
    #: what ran per episode (train and test): done now, resumed, failed (left out)
    recordings: ResumedBatch | None = None

    def __str__(self) -> str:
        c = self.calibration
        cal = (
            f"calibration ({c.get('calibrator')}, {c.get('test_clips')} held-out clips): "
            f"ECE {c.get('ece_raw', float('nan')):.3f} -> {c.get('ece_calibrated', float('nan')):.3f}, "
            f"Brier {c.get('brier_raw', float('nan')):.3f} -> {c.get('brier_calibrated', float('nan')):.3f}"
        )
        if floor := c.get("ece_floor_at_test_size"):
            cal += (
                f"\n  a calibrated predictor on {floor['people']} people scores ECE "
                f"{floor['median']:.3f} (median; 95th percentile {floor['p95']:.3f})"
            )
        if held := c.get("leave_one_day_out"):
            cal += (
                f"\n  every day held out in turn ({held['clips']} clips, {held['days']} days): "
                f"ECE {held['ece_raw']:.3f} -> {held['ece_calibrated']:.3f}"
            )
        return f"{format_table(self.rows)}\n{cal}"


def evaluate_dataset(
    dataset_dir: str | os.PathLike[str],
    model_path: str | os.PathLike[str],
    out_dir: str | os.PathLike[str] | None = None,
    costs: Costs | None = None,
    seed: int = 0,
    strategy: str = "consistency",
    *,
    executor: Executor | None = None,
    resume_dir: Path | None = None,
    detector_id: str | None = None,
) -> PolicyEvaluation:
    """Fit on the train split, replay every policy x gate on the test split, write DIR.
    Each episode's streams are one task on ``executor`` (default: here, one after the
    other); ``resume_dir`` keeps them (a rerun with the same inputs skips the episode;
    ``detector_id`` names the detector there, default ``model_path``). A failed episode
    is left out, as a bad one always was, and listed in ``recordings``."""
    from readtheroom.formats import read_dataset
    from readtheroom.stage1 import GateConfig, GazeShiftDetector

    cost = costs or Costs()
    ds = read_dataset(dataset_dir)
    train_eps, test_eps = ds.split("train"), ds.split("test")
    if not train_eps or not test_eps:
        raise EvaluationError(
            f"{ds.root}: eval policies needs train and test episodes (has {len(train_eps)} "
            f"train, {len(test_eps)} test); set 'split' in dataset.json"
        )
    detector = GazeShiftDetector.load(model_path)
    cfg = GateConfig(fps=ds.fps)
    jobs = [StreamsJob(ds, e, detector, cfg, strategy, seed) for e in (*train_eps, *test_eps)]
    ident = detector_id or str(model_path)
    batch = run_resumable(
        episode_streams,
        [(j.episode.episode_id, j, j.stamp(ident)) for j in jobs],
        resume_dir,
        executor,
    )
    for key, why in batch.failures.items():
        log.warning("eval policies: skipping episode %s: %s", key, why)
    train, sequences = _streams(batch, train_eps)
    test, _ = _streams(batch, test_eps)
    if not test:
        raise EvaluationError(
            f"{ds.root}: no test person was tracked within range; nothing to score"
        )
    fitted = fit_decision_model(train, sequences)
    out = Path(out_dir) if out_dir is not None else None
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)
    calibration = calibration_report(fitted, test, out, train=train)
    rows = evaluate_streams(test, fitted, cost)
    meta = {
        "dataset": str(ds.root),
        "model": str(model_path),
        "costs": asdict(cost),
        "tau": cost.tau,
        "train_people": len(train),
        "test_people": len(test),
        "test_interactants": sum(s.interact for s in test),
        "test_ticks": sum(len(s.ticks) for s in test),
        "decision_model": fitted.model.to_dict(),
        "stage2": {"backend": "heuristic", "strategy": strategy, "seed": seed},
    }
    result = PolicyEvaluation(rows, calibration, meta, batch)
    if out is not None:
        write_outputs(out, rows, calibration, meta, frontier(test, fitted, cost))
        write_json(out / "decision_model.json", fitted.model.to_dict())
    return result


def _streams(
    batch: ResumedBatch, episodes: Sequence[Any]
) -> tuple[list[PersonStream], list[list[tuple[bool, Action | None]]]]:
    """The streams (and the transition fit's sequences) of ``episodes``, in their order,
    from the batch's results (a failed episode has none)."""
    streams, sequences = [], []
    for e in episodes:
        if e.episode_id not in batch.results:
            continue
        for stream, seq in people_of(batch.results[e.episode_id]):
            streams.append(stream)
            if len(seq) > 1:
                sequences.append(seq)
    return streams, sequences
