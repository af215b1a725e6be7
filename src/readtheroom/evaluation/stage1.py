"""Stage I evaluation on a dataset's test split, as in the paper's section "Stage I
Preamble Detection Performance", against its two baselines on the same data.

Per method (the gate, distance-only): VLM calls by kind; candidates (people with at
least one event); true candidates (candidates who are ground-truth interactants);
episodes whose main interactant was selected; interactants triggered at the correct
preamble moment: an event whose trigger time lies inside one of the person's annotated
preamble intervals (gaze-shift or proxemic-entry), widened by ``tolerance_s`` (1 s) on
both sides. Every person every 2 s gives only a call count. The classifier's test
metrics are recomputed on the test days' annotated windows; its validation F1 is the
one recorded at training time in the model file.
"""

from __future__ import annotations

import logging
import math
import os
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from readtheroom.atomic import write_json, write_jsonl
from readtheroom.errors import EvaluationError
from readtheroom.evaluation.episode_stamp import episode_stamp
from readtheroom.executors import BatchFailedError, Executor, ResumedBatch, run_resumable
from readtheroom.formats.keypoints import read_keypoints
from readtheroom.formats.manifest import Dataset, EpisodeEntry, read_dataset
from readtheroom.records import PreambleEvent, TriggerKind
from readtheroom.stage1.baselines import distance_only_events, every_2s_calls
from readtheroom.stage1.config import GateConfig
from readtheroom.stage1.dataset import build_training_set, load_annotations
from readtheroom.stage1.detectors import Detector
from readtheroom.stage1.features import N_FEATURES
from readtheroom.stage1.gate import detect_events
from readtheroom.stage1.training import classifier_metrics

log = logging.getLogger(__name__)

PAPER: dict[str, Any] = {
    "episodes": 30,
    "ground_truth_interactants": 53,
    "gate": {
        "calls": {"gaze": 112, "proxemic": 17, "total": 129},
        "candidates": 71,
        "true_candidates": 47,
        "main_selected": 26,
        "correct_timing": 43,
    },
    "distance_only": {
        "calls": {"gaze": 0, "proxemic": None, "total": None},
        "candidates": 74,
        "true_candidates": 38,
        "main_selected": 27,
        "correct_timing": 18,
    },
    "every_2s": {"calls": {"total": 487}},
    "classifier": {
        "val_f1": 0.79,
        "test_f1": 0.80,
        "test_accuracy": 0.77,
        "test_auc": 0.86,
        "confusion_matrix": [[15, 6], [4, 20]],
    },
}


@dataclass
class _Tally:
    gaze: int = 0
    proxemic: int = 0
    candidates: int = 0
    true_candidates: int = 0
    main_selected: int = 0
    correct_timing: int = 0

    def add(self, row: dict[str, int]) -> None:
        """Count one episode's row (``_score``) in."""
        for k, v in row.items():
            setattr(self, k, getattr(self, k) + v)

    def as_dict(self) -> dict[str, Any]:
        return {
            "calls": {
                "gaze": self.gaze,
                "proxemic": self.proxemic,
                "total": self.gaze + self.proxemic,
            },
            "candidates": self.candidates,
            "true_candidates": self.true_candidates,
            "main_selected": self.main_selected,
            "correct_timing": self.correct_timing,
        }


@dataclass
class Stage1Result:
    """Metrics (``metrics.json``), per-episode rows, and every event of both methods."""

    metrics: dict[str, Any]
    episodes: pd.DataFrame
    events: dict[str, list[PreambleEvent]] = field(default_factory=dict)
    preamble_distances_m: list[float] = field(default_factory=list)
    #: what ran per episode: done now, resumed, failed (none, or there are no metrics)
    recordings: ResumedBatch | None = None

    def table(self) -> pd.DataFrame:
        """Paper vs ours, one row per figure."""
        return comparison_table(self.metrics)

    def __str__(self) -> str:
        return self.table().to_string(index=False)


def comparison_table(metrics: dict[str, Any]) -> pd.DataFrame:
    rows: list[tuple[str, Any, Any]] = [
        ("episodes", PAPER["episodes"], metrics["episodes"]),
        ("ground-truth interactants", 53, metrics["ground_truth_interactants"]),
    ]
    for key, label in (("gate", "Stage I"), ("distance_only", "distance-only")):
        m, p = metrics[key], PAPER[key]
        rows += [
            (f"{label}: gaze calls", p["calls"]["gaze"], m["calls"]["gaze"]),
            (f"{label}: proxemic calls", p["calls"]["proxemic"], m["calls"]["proxemic"]),
            (f"{label}: calls", p["calls"]["total"], m["calls"]["total"]),
            (f"{label}: candidates", p["candidates"], m["candidates"]),
            (f"{label}: true candidates", p["true_candidates"], m["true_candidates"]),
            (f"{label}: main interactant selected", p["main_selected"], m["main_selected"]),
            (f"{label}: correct timing", p["correct_timing"], m["correct_timing"]),
        ]
    rows.append(("every person every 2 s: calls", 487, metrics["every_2s"]["calls"]["total"]))
    for k in ("val_f1", "test_f1", "test_accuracy", "test_auc"):
        v = metrics["classifier"][k]
        rows.append((f"classifier {k}", PAPER["classifier"][k], None if v is None else round(v, 3)))
    rows.append(
        (
            "classifier confusion [[tn fp] [fn tp]]",
            PAPER["classifier"]["confusion_matrix"],
            metrics["classifier"]["confusion_matrix"],
        )
    )
    return pd.DataFrame(rows, columns=["figure", "paper", "ours"])


def markdown_table(df: pd.DataFrame) -> str:
    """A GitHub markdown table (no extra dependency)."""
    cells = [[str(c) for c in df.columns]] + [
        ["" if v is None else str(v) for v in row] for row in df.itertuples(index=False)
    ]
    lines = ["| " + " | ".join(r) + " |" for r in cells]
    lines.insert(1, "|" + "---|" * len(df.columns))
    return "\n".join(lines) + "\n"


def _preamble_spans(ann: pd.DataFrame) -> dict[int, list[tuple[float, float]]]:
    pre = ann[ann["preamble"] != "none"]
    out: dict[int, list[tuple[float, float]]] = {}
    for pid, a, b in zip(pre["person_id"], pre["t_start_s"], pre["t_end_s"], strict=True):
        out.setdefault(int(pid), []).append((float(a), float(b)))
    return out


def _score(
    events: Iterable[PreambleEvent],
    episode: EpisodeEntry,
    spans: dict[int, list[tuple[float, float]]],
    tolerance_s: float,
) -> dict[str, int]:
    evs = list(events)
    interactants = {p.person_id for p in episode.people if p.interactant}
    main = episode.main_person
    cands = {e.track_id for e in evs}
    timed = {
        e.track_id
        for e in evs
        if e.track_id in interactants
        and any(
            a - tolerance_s <= e.t_trigger_s <= b + tolerance_s
            for a, b in spans.get(e.track_id, [])
        )
    }
    row = {
        "gaze": sum(e.kind is TriggerKind.GAZE for e in evs),
        "proxemic": sum(e.kind is TriggerKind.PROXEMIC for e in evs),
        "candidates": len(cands),
        "true_candidates": len(cands & interactants),
        "main_selected": int(main is not None and main.person_id in cands),
        "correct_timing": len(timed),
    }
    return row


def preamble_distances(
    dataset: Dataset, episodes: Iterable[EpisodeEntry], ann: pd.DataFrame
) -> list[float]:
    """Mean distance of each person over each annotated gaze-shift interval (appendix)."""
    out: list[float] = []
    gaze = ann[ann["preamble"] == "gaze-shift"]
    for e in episodes:
        rows = gaze[gaze["episode_id"] == e.episode_id]
        if rows.empty:
            continue
        kp = read_keypoints(dataset.path(e, "keypoints"))
        for pid, a, b in zip(rows["person_id"], rows["t_start_s"], rows["t_end_s"], strict=True):
            d = kp.loc[
                (kp["track_id"] == pid) & (kp["t_s"] >= a) & (kp["t_s"] < b), "distance_m"
            ].to_numpy(dtype=np.float64)
            d = d[np.isfinite(d)]
            if len(d):
                out.append(float(d.mean()))
    return out


@dataclass(frozen=True)
class EpisodeJob:
    """One episode's share of the evaluation, as an executor ships it: the dataset's
    manifest (the task reads the episode's keypoints and annotations itself), the
    detector and the gate's config."""

    dataset: Dataset
    episode: EpisodeEntry
    detector: Detector
    config: GateConfig
    tolerance_s: float

    def stamp(self, detector_id: str) -> str:
        return episode_stamp(
            self.dataset, self.episode, detector_id, self.config, tolerance_s=self.tolerance_s
        )


def evaluate_episode(job: EpisodeJob) -> dict[str, Any]:
    """Stage I and the distance-only baseline on one episode, scored against its
    annotations: the events (as dicts), the every-2 s call count and both methods' rows
    (module-level, so a remote executor can ship it)."""
    ds, e, cfg = job.dataset, job.episode, job.config
    kp = read_keypoints(ds.path(e, "keypoints"))
    spans = _preamble_spans(load_annotations(ds, [e]))
    ev_gate = detect_events(kp, job.detector, cfg, recording=e.episode_id)
    ev_dist = distance_only_events(kp, cfg, recording=e.episode_id)
    return {
        "gate": [ev.to_dict() for ev in ev_gate],
        "distance_only": [ev.to_dict() for ev in ev_dist],
        "every_2s_calls": every_2s_calls(kp, cfg.window_s),
        "gate_row": _score(ev_gate, e, spans, job.tolerance_s),
        "distance_only_row": _score(ev_dist, e, spans, job.tolerance_s),
    }


def evaluate_stage1(
    dataset: Dataset | str | os.PathLike[str],
    detector: Detector,
    config: GateConfig | None = None,
    split: str = "test",
    tolerance_s: float = 1.0,
    *,
    executor: Executor | None = None,
    resume_dir: Path | None = None,
    detector_id: str | None = None,
) -> Stage1Result:
    """Every episode of ``split`` one task each on ``executor`` (default: here, one
    after the other), then the metrics here. ``resume_dir`` keeps each episode's share
    (a rerun with the same inputs skips it; ``detector_id`` names the detector in that
    stamp, default its ``describe()``); a failed episode raises :class:`BatchFailedError`
    once the others are done: the metrics need every one."""
    ds = dataset if isinstance(dataset, Dataset) else read_dataset(dataset)
    cfg = config or GateConfig(fps=detector.fps, window_s=detector.window_s)
    episodes = ds.split(split)
    if not episodes:
        raise EvaluationError(
            f"{ds.root}: no episodes in split {split!r}; check the split fields of dataset.json"
        )
    ident = detector_id or detector.describe()
    jobs = [EpisodeJob(ds, e, detector, cfg, tolerance_s) for e in episodes]
    batch = run_resumable(
        evaluate_episode,
        [(j.episode.episode_id, j, j.stamp(ident)) for j in jobs],
        resume_dir,
        executor,
    )
    if batch.failures:
        key, why = next(iter(batch.failures.items()))
        raise BatchFailedError(
            f"{ds.root}: {batch.summary('episodes')}, so no metrics; {key}: {why}", batch
        )
    gate, dist = _Tally(), _Tally()
    every = 0
    rows: list[dict[str, Any]] = []
    events: dict[str, list[PreambleEvent]] = {"gate": [], "distance_only": []}
    for e in episodes:
        got = batch.results[e.episode_id]
        every += got["every_2s_calls"]
        events["gate"] += [PreambleEvent.from_dict(d) for d in got["gate"]]
        events["distance_only"] += [PreambleEvent.from_dict(d) for d in got["distance_only"]]
        r_g, r_d = got["gate_row"], got["distance_only_row"]
        gate.add(r_g)
        dist.add(r_d)
        rows.append(
            {
                "episode_id": e.episode_id,
                "day": e.day,
                "interactants": sum(p.interactant for p in e.people),
                "every_2s_calls": got["every_2s_calls"],
                **{f"gate_{k}": v for k, v in r_g.items()},
                **{f"distance_only_{k}": v for k, v in r_d.items()},
            }
        )
    test_days = sorted({e.day for e in episodes})
    try:
        windows = build_training_set(ds, cfg, days=test_days)  # the paper's pairs only
        clf = classifier_metrics(detector, windows)
    except Exception as err:  # no usable annotated windows: report, do not fail
        log.warning("classifier metrics unavailable on days %s: %s", test_days, err)
        clf = classifier_metrics(detector, _EMPTY)
    val = getattr(detector, "metadata_", {}).get("val_f1")
    metrics = {
        "episodes": len(episodes),
        "ground_truth_interactants": int(sum(p.interactant for e in episodes for p in e.people)),
        "gate": gate.as_dict(),
        "distance_only": dist.as_dict(),
        "every_2s": {"calls": {"total": every}},
        "classifier": {
            "val_f1": None if val is None else float(val),
            "test_f1": _num(clf["test_f1"]),
            "test_accuracy": _num(clf["test_accuracy"]),
            "test_auc": _num(clf["test_auc"]),
            "confusion_matrix": clf["confusion_matrix"],
        },
    }
    return Stage1Result(
        metrics=metrics,
        episodes=pd.DataFrame(rows),
        events=events,
        preamble_distances_m=preamble_distances(ds, ds.episodes, load_annotations(ds, ds.episodes)),
        recordings=batch,
    )


def _num(v: float) -> float | None:
    return None if v is None or math.isnan(v) else float(v)


class _Empty:
    X = np.zeros((0, N_FEATURES))
    y = np.zeros(0, dtype=np.int64)

    def __len__(self) -> int:
        return 0


_EMPTY: Any = _Empty()


def write_stage1(
    result: Stage1Result,
    out_dir: str | os.PathLike[str],
    dataset: Dataset | None = None,
    detector: Detector | None = None,
    config: GateConfig | None = None,
) -> list[Path]:
    """metrics.json, episodes.csv, events_*.jsonl, comparison.md and the three figures."""
    from readtheroom.atomic import write_text
    from readtheroom.evaluation.stage1_figures import (
        plot_baselines,
        plot_glance,
        plot_preamble_distances,
    )

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    written = [out / "metrics.json", out / "episodes.csv", out / "comparison.md"]
    write_json(out / "metrics.json", result.metrics)
    write_text(out / "episodes.csv", result.episodes.to_csv(index=False))
    write_text(out / "comparison.md", markdown_table(result.table()))
    for name, evs in result.events.items():
        write_jsonl(out / f"events_{name}.jsonl", (e.to_dict() for e in evs))
        written.append(out / f"events_{name}.jsonl")
    written.append(plot_baselines(result.metrics, out / "baselines.png"))
    written.append(
        plot_preamble_distances(result.preamble_distances_m, out / "preamble_distances.png")
    )
    if dataset is not None and detector is not None:
        fig = plot_glance(result, dataset, detector, config, out / "glance_velocities.png")
        if fig is not None:
            written.append(fig)
    return written
