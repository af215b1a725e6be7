"""Score what a run *did* per person: the engine's decisions against the latent intents.

``eval policies`` replays idealised streams; this reads the decisions a real run wrote
(``readtheroom run`` over a dataset: ``RUN_DIR/<episode>/decisions.jsonl``) and scores
them the same way, so a policy and gate can be checked end to end through the streaming
engine, or a deployment's run scored against annotated intents.

Per person the run saw (every tracked person gets a first ``probe`` row) whose intent is
known: the first Approach or Leave is the robot's decision (as in the replay, acting ends
the person's episode); none is a Leave at the end (a miss for an interactant). Calls are
counted up to that decision (``vlm_calls``) and in all (``vlm_calls_total``: the engine
may go on sending a decided person's preambles, as the paper's pipeline does).
"""

from __future__ import annotations

import os
from collections.abc import Iterable, Mapping
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from readtheroom.errors import EvaluationError

KNOWN_INTENTS = ("interact", "donot", "unaware")


@dataclass(frozen=True)
class RunDecisionScore:
    people: int
    interactants: int
    approached: int
    intrusions: int  # approached a person without intent
    misses: int  # never approached a person with intent
    undecided: int  # no Approach or Leave before the recording ended
    accuracy: float
    vlm_calls: int  # calls about a person up to (and with) their decision
    vlm_calls_total: int
    mean_time_to_decision_s: float | None  # from the person's first row, decided people only

    @property
    def errors(self) -> int:
        return self.intrusions + self.misses

    def to_dict(self) -> dict[str, Any]:
        return {**asdict(self), "errors": self.errors}


def first_decision(rows: Iterable[Mapping[str, Any]]) -> tuple[Mapping[str, Any] | None, int]:
    """One person's decision rows (``Decision.to_dict``, any order): the first Approach or
    Leave (``None``: undecided) and the Stage II calls answered up to and with it (all of
    them when undecided). ``eval policies``' replay scores its people with this too."""
    mine = sorted(rows, key=lambda r: float(r.get("t_s", 0.0)))
    staged = [r for r in mine if r.get("event_id")]
    first = next((r for r in mine if r.get("action") in ("approach", "leave")), None)
    if first is None:
        return None, len(staged)
    t_dec = float(first["t_s"])
    return first, sum(float(r["t_s"]) <= t_dec for r in staged)


def score_run_decisions(
    run_dir: str | os.PathLike[str], dataset_dir: str | os.PathLike[str] | None = None
) -> RunDecisionScore:
    """Score a dataset run's decisions against the dataset's latent intents."""
    from readtheroom.evaluation.rundir import load_run
    from readtheroom.formats import read_dataset

    rd = load_run(run_dir)
    ds_path = Path(dataset_dir) if dataset_dir is not None else rd.dataset_path
    if ds_path is None:
        raise EvaluationError(
            f"{rd.root}: run.json names no dataset; pass --dataset DIR (the simulated or "
            "annotated dataset whose people carry an intent)"
        )
    ds = read_dataset(ds_path)
    by_id = {e.episode_id: e for e in ds.episodes}
    people = interactants = approached = intr = miss = undecided = correct = 0
    calls = calls_total = 0
    times: list[float] = []
    for episode, rows in rd.decisions.items():
        entry = by_id.get(episode)
        if entry is None:
            continue
        intents = {p.person_id: p.intent for p in entry.people if p.intent in KNOWN_INTENTS}
        by_track: dict[int, list[dict[str, Any]]] = {}
        for row in sorted(rows, key=lambda r: float(r.get("t_s", 0.0))):
            by_track.setdefault(int(row.get("track_id", -1)), []).append(row)
        for track, mine in by_track.items():
            if track not in intents:
                continue
            wants = intents[track] == "interact"
            staged = [r for r in mine if r.get("event_id")]
            first, up_to = first_decision(mine)
            did_approach = first is not None and first["action"] == "approach"
            people += 1
            interactants += wants
            approached += did_approach
            intr += did_approach and not wants
            miss += wants and not did_approach
            correct += did_approach == wants
            undecided += first is None
            calls_total += len(staged)
            calls += up_to
            if first is not None:
                times.append(float(first["t_s"]) - float(mine[0].get("t_s", 0.0)))
    if people == 0:
        raise EvaluationError(
            f"{rd.root}: no decision about a person of known intent in {ds.root}; "
            "is this a run over that dataset (readtheroom run DATASET --split test ...)?"
        )
    return RunDecisionScore(
        people=people,
        interactants=interactants,
        approached=approached,
        intrusions=intr,
        misses=miss,
        undecided=undecided,
        accuracy=correct / people,
        vlm_calls=calls,
        vlm_calls_total=calls_total,
        mean_time_to_decision_s=sum(times) / len(times) if times else None,
    )
