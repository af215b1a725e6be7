"""Stage II metrics in the layout of the paper's section "Stage II VLM Performance".

Per strategy and trigger kind: calls evaluated, intent accuracy (against ground truth),
behaviour-log accuracy (expert verdicts only: the paper's 60% is an expert reading the
described behaviours, which no automatic rule reproduces), behaviour grounding
(described behaviours against annotated cues, by time and kind), action accuracy,
invented behaviours, probes caused by uncertainty (``deferred``), how many of them were
appropriate, and calls that failed (backend or unreadable replies, counted apart).

Each judgement of an event comes from the expert's verdict (the review page's SQLite
store) when the expert gave it, otherwise from ground truth when the run has it (a
simulated dataset's annotations, or ``--annotations``). Matching rules for ground truth
(docs/review.md): the truth rows are the merged annotation rows of the event's person
(``person_id`` = the event's ``track_id``) in the event's episode; the clip window is
the clip's interval (gaze: the preamble window padded 2 s either side; proxemic: the 2 s
after the entry).

- Intent: right when the intent is one the annotated signals in the window mean
  (request -> Interact; reject, ignoring, unaware -> No Intent to Interact); with no
  signal in the window, ``Inconclusive`` or the person's latent intent (dataset.json) is
  right (``intent_signal_*`` counts only windows with a signal, where that leniency is
  absent).
- Behaviour log: only an expert verdict judges it (``log_*``).
- Grounding: each timestamped behaviour of the log is grounded when an annotated
  interval of that kind overlaps its time (:func:`~readtheroom.evaluation.behaviours.grounding`);
  ``grounding`` = grounded / described.
- Action: the reference decision is the merged decision of the last interval the clip
  reaches into (what the annotators had seen when the robot acts, at the clip end). ``right`` when the action equals it (so
  Probe is right while the annotators still say probe); ``ambiguous`` when the
  annotators still say probe but the action is the decision they reach later (early,
  but the right way); ``wrong`` otherwise.
- Invented behaviours: behaviours the log claims that the annotated cues/preambles in
  the window do not show (:mod:`readtheroom.evaluation.behaviours`).
- A deferred probe is appropriate when its action verdict is ``right``.
"""

from __future__ import annotations

import logging
from collections import Counter
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import pandas as pd

from readtheroom.errors import EvaluationError, FormatError
from readtheroom.evaluation.behaviours import (
    behaviour_spans,
    claimed_behaviours,
    grounding,
    shown_behaviours,
)
from readtheroom.evaluation.rundir import RunDir, RunItem
from readtheroom.evaluation.verdicts import Verdict, VerdictStore
from readtheroom.formats.annotations import MERGED, read_annotations
from readtheroom.formats.manifest import Dataset, read_dataset
from readtheroom.formats.merge import merge_earliest

log = logging.getLogger(__name__)

INTERACT, NO_INTENT, INCONCLUSIVE = "Interact", "No Intent to Interact", "Inconclusive"
SIGNAL_INTENT = {"request": INTERACT, "reject": NO_INTENT, "ignoring": NO_INTENT}
SIGNAL_INTENT["unaware"] = NO_INTENT
LATENT_INTENT = {"interact": INTERACT, "donot": NO_INTENT, "unaware": NO_INTENT}
ACTIONS = ("approach", "leave", "probe")
INTENTS = (INTERACT, NO_INTENT, INCONCLUSIVE)


@dataclass(frozen=True)
class Truth:
    expected_intents: frozenset[str]
    decision_now: str
    decision_later: str  # the person's last non-probe decision, or probe
    shown: frozenset[str]
    clip_t0_s: float = 0.0
    spans: tuple[tuple[str, float, float], ...] = ()  # annotated behaviours in the window
    has_signal: bool = False


@dataclass(frozen=True)
class EventScore:
    key: str
    strategy: str
    kind: str
    action: str
    intent: str
    deferred: bool
    excluded: bool
    source: str  # expert | auto | mixed | none
    log_correct: bool | None
    invented: int | None
    action_verdict: str | None
    truth_action: str | None = None
    truth_intent: str | None = None
    claimed: tuple[str, ...] = ()
    intent_correct: bool | None = None
    intent_signal: bool = False  # the window holds an annotated signal
    grounded: int | None = None
    described: int | None = None
    status: str = "answered"  # answered | deferred | failed


@dataclass
class Stage2Metrics:
    groups: list[dict[str, Any]]
    events: list[EventScore]
    confusion: dict[str, dict[str, Any]] = field(default_factory=dict)
    truth_source: str = ""

    def to_dict(self) -> dict[str, Any]:
        return {
            "truth_source": self.truth_source,
            "groups": self.groups,
            "confusion": self.confusion,
            "events": [asdict(e) for e in self.events],
        }

    def __str__(self) -> str:
        if not self.groups:
            return "no Stage II calls in this run"
        lines = [
            f"{'strategy':<18} {'kind':<9} {'calls':>5} {'intent acc':>13} {'log acc*':>13} "
            f"{'grounded':>13} {'action acc':>13} {'ambig':>5} {'invented':>8} "
            f"{'deferred':>8} {'approp.':>7} {'failed':>6}"
        ]
        for g in self.groups:
            lines.append(
                f"{g['strategy']:<18} {g['kind']:<9} {g['calls']:>5} "
                f"{_frac(g['intent_correct'], g['intent_judged']):>13} "
                f"{_frac(g['log_correct'], g['log_judged']):>13} "
                f"{_frac(g['behaviours_grounded'], g['behaviours_described']):>13} "
                f"{_frac(g['action_right'], g['action_judged']):>13} "
                f"{g['action_ambiguous']:>5} {g['invented_total']:>8} "
                f"{g['deferred']:>8} {g['deferred_appropriate']:>7} {g['failed']:>6}"
            )
        lines.append("* log acc: expert verdicts from the review page only")
        return "\n".join(lines)


def _frac(k: int, n: int) -> str:
    return f"{k}/{n} ({100 * k / n:.0f}%)" if n else "-"


# -- ground truth ------------------------------------------------------------------------
def _merged(df: pd.DataFrame) -> pd.DataFrame:
    parts = []
    for _ep, rows in df.groupby("episode_id", sort=True):
        if (rows["annotator"] == MERGED).any():
            parts.append(rows[rows["annotator"] == MERGED])
        elif rows["annotator"].nunique() == 1:
            parts.append(rows)
        else:
            names = sorted(rows["annotator"].unique())
            parts.append(merge_earliest(rows, names))
    return pd.concat(parts, ignore_index=True) if parts else df


class GroundTruth:
    """Merged annotations (and latent intents) to judge events against."""

    def __init__(self, annotations: pd.DataFrame, dataset: Dataset | None = None) -> None:
        self.rows = _merged(annotations)
        self.dataset = dataset
        self._by_person = {k: g for k, g in self.rows.groupby(["episode_id", "person_id"])}

    @classmethod
    def for_run(cls, run: RunDir, annotations: str | Path | None = None) -> GroundTruth | None:
        dataset: Dataset | None = None
        if run.dataset_path is not None:
            try:
                dataset = read_dataset(run.dataset_path)
            except FormatError as err:
                log.warning("no ground truth from the run's dataset: %s", err)
        if annotations is not None:
            return cls(read_annotations(annotations), dataset)
        if dataset is None:
            return None
        frames = []
        for ep in run.episodes:
            try:
                entry = dataset.episode(ep)
                frames.append(read_annotations(dataset.path(entry, "annotations")))
            except FormatError as err:
                log.warning("episode %s: no annotations (%s)", ep, err)
        return cls(pd.concat(frames, ignore_index=True), dataset) if frames else None

    def _episode_of(self, item: RunItem) -> str:
        if item.episode:
            return item.episode
        episodes = self.rows["episode_id"].unique()
        return str(episodes[0]) if len(episodes) == 1 else ""

    def truth(self, item: RunItem) -> Truth | None:
        ep = self._episode_of(item)
        person = int(item.event.get("track_id", -1))
        rows = self._by_person.get((ep, person))
        if rows is None or rows.empty:
            return None
        rows = rows.sort_values("t_start_s")
        t0, t1 = item.clip_window_s()
        window = rows[(rows["t_start_s"] < t1) & (rows["t_end_s"] > t0)]
        expected = {SIGNAL_INTENT[s] for s in window["signal"] if s in SIGNAL_INTENT}
        has_signal = bool(expected)
        if not expected:
            expected = {INCONCLUSIVE}
            latent = self._latent(ep, person)
            if latent:
                expected.add(latent)
        # The last interval the clip reaches into: what the annotators had seen by then.
        seen = rows[rows["t_start_s"] < t1]
        now = str(seen["decision"].iloc[-1]) if len(seen) else "probe"
        later_rows = rows[(rows["t_start_s"] >= t1) & (rows["decision"] != "probe")]
        later = str(later_rows["decision"].iloc[0]) if len(later_rows) else now
        return Truth(
            frozenset(expected),
            now,
            later,
            frozenset(shown_behaviours(window["cue"], window["preamble"])),
            clip_t0_s=t0,
            spans=behaviour_spans(
                window["cue"], window["preamble"], window["t_start_s"], window["t_end_s"]
            ),
            has_signal=has_signal,
        )

    def _latent(self, ep: str, person: int) -> str | None:
        if self.dataset is None:
            return None
        try:
            entry = self.dataset.episode(ep)
        except FormatError:
            return None
        for p in entry.people:
            if p.person_id == person:
                return LATENT_INTENT.get(p.intent)
        return None


# -- scoring -----------------------------------------------------------------------------
def _log_text(call: dict[str, Any]) -> str:
    synthesis = str(call.get("synthesis") or "")
    return synthesis if synthesis.strip() else "\n".join(map(str, call.get("analyses") or []))


def _status(call: dict[str, Any]) -> str:
    """A row's status; rows written before statuses existed counted failures as deferred."""
    if "status" in call:
        return str(call["status"])
    if call.get("error"):  # the engine's row for a Stage II that raised
        return "failed"
    why = str(call.get("justification", ""))
    if why.startswith(("backend", "fallback")):
        return "failed"
    return "deferred" if call.get("deferred") else "answered"


def score_event(item: RunItem, verdict: Verdict | None, truth: Truth | None) -> EventScore:
    call = item.call or {}
    action = str(call.get("action", "probe")).lower()
    intent = str(call.get("intent", INCONCLUSIVE))
    claimed = claimed_behaviours(_log_text(call))
    auto_intent = auto_invented = auto_action = None
    grounded = described = None
    if truth is not None:
        auto_intent = intent in truth.expected_intents
        auto_invented = len(claimed - truth.shown)
        grounded, described = grounding(_log_text(call), truth.clip_t0_s, truth.spans)
        if action == truth.decision_now:
            auto_action = "right"
        elif truth.decision_now == "probe" and action == truth.decision_later != "probe":
            auto_action = "ambiguous"
        else:
            auto_action = "wrong"
    v = verdict or Verdict(item.key)
    log_correct = v.log_correct  # the behaviour log: an expert's judgement only
    invented = v.invented if v.invented is not None else auto_invented
    action_verdict = v.action if v.action is not None else auto_action
    used_expert = v.judged
    used_auto = truth is not None and (v.invented is None or v.action is None)
    source = {(True, True): "mixed", (True, False): "expert", (False, True): "auto"}.get(
        (used_expert, used_auto), "none"
    )
    return EventScore(
        key=item.key,
        strategy=item.strategy,
        kind=item.kind,
        action=action,
        intent=intent,
        deferred=_status(call) == "deferred",
        excluded=v.excluded,
        source=source,
        log_correct=log_correct,
        invented=invented,
        action_verdict=action_verdict,
        truth_action=None if truth is None else truth.decision_now,
        truth_intent=None if truth is None else " | ".join(sorted(truth.expected_intents)),
        claimed=tuple(sorted(claimed)),
        intent_correct=auto_intent,
        intent_signal=truth is not None and truth.has_signal,
        grounded=grounded,
        described=described,
        status=_status(call),
    )


def _group(strategy: str, kind: str, scores: list[EventScore]) -> dict[str, Any]:
    used = [s for s in scores if not s.excluded]
    logs = [s for s in used if s.log_correct is not None]
    acts = [s for s in used if s.action_verdict is not None]
    inv = [s for s in used if s.invented is not None]
    deferred = [s for s in used if s.deferred]
    intents = [s for s in used if s.intent_correct is not None]
    signal = [s for s in intents if s.intent_signal]
    described = sum(int(s.described or 0) for s in used)
    grounded = sum(int(s.grounded or 0) for s in used)
    right = sum(s.action_verdict == "right" for s in acts)
    ambiguous = sum(s.action_verdict == "ambiguous" for s in acts)
    return {
        "strategy": strategy,
        "kind": kind,
        "calls": len(used),
        "excluded": len(scores) - len(used),
        "intent_judged": len(intents),
        "intent_correct": sum(bool(s.intent_correct) for s in intents),
        "intent_accuracy": (
            sum(bool(s.intent_correct) for s in intents) / len(intents) if intents else None
        ),
        "intent_signal_judged": len(signal),
        "intent_signal_correct": sum(bool(s.intent_correct) for s in signal),
        "behaviours_described": described,
        "behaviours_grounded": grounded,
        "grounding": grounded / described if described else None,
        "log_judged": len(logs),
        "log_correct": sum(bool(s.log_correct) for s in logs),
        "log_accuracy": sum(bool(s.log_correct) for s in logs) / len(logs) if logs else None,
        "action_judged": len(acts),
        "action_right": right,
        "action_ambiguous": ambiguous,
        "action_accuracy": right / len(acts) if acts else None,
        "action_accuracy_with_ambiguous": (right + ambiguous) / len(acts) if acts else None,
        "invented_total": sum(int(s.invented or 0) for s in inv),
        "events_with_invented": sum(int(s.invented or 0) > 0 for s in inv),
        "deferred": len(deferred),
        "deferred_appropriate": sum(s.action_verdict == "right" for s in deferred),
        "failed": sum(s.status == "failed" for s in used),
        "sources": dict(Counter(s.source for s in used)),
    }


def _confusion(
    scores: list[EventScore], truth_attr: str, pred_attr: str, labels: tuple[str, ...]
) -> dict[str, Any]:
    m = [[0] * len(labels) for _ in labels]
    for s in scores:
        t, p = getattr(s, truth_attr), getattr(s, pred_attr)
        if s.excluded or t not in labels or p not in labels:
            continue
        m[labels.index(t)][labels.index(p)] += 1
    return {"labels": list(labels), "matrix": m, "rows": "truth", "columns": "predicted"}


def score_run(
    run: RunDir, store: VerdictStore | None = None, truth: GroundTruth | None = None
) -> list[EventScore]:
    """One score per Stage II call of a run (expert verdicts first, ground truth after)."""
    verdicts = store.all() if store is not None else {}
    scores = []
    for item in run.items:
        if item.call is None:
            continue
        t = truth.truth(item) if truth is not None else None
        scores.append(score_event(item, verdicts.get(item.key), t))
    if not scores and run.items:
        raise EvaluationError(f"{run.root}: events but no Stage II calls; run Stage II first")
    return scores


def summarize(scores: list[EventScore], truth_source: str = "") -> Stage2Metrics:
    """Group scores per strategy and trigger kind (gaze, proxemic, all)."""
    groups = []
    confusion = {}
    for strategy in sorted({s.strategy for s in scores}):
        mine = [s for s in scores if s.strategy == strategy]
        for kind in ("gaze", "proxemic"):
            part = [s for s in mine if s.kind == kind]
            if part:
                groups.append(_group(strategy, kind, part))
        groups.append(_group(strategy, "all", mine))
        with_truth = [s for s in mine if s.truth_action is not None]
        if with_truth:
            confusion[strategy] = {
                "action": _confusion(with_truth, "truth_action", "action", ACTIONS),
            }
    return Stage2Metrics(groups, scores, confusion, truth_source or "none")


def truth_source(store: VerdictStore | None, truth: GroundTruth | None) -> str:
    names = []
    if store is not None and store.all():
        names.append("expert verdicts")
    if truth is not None:
        names.append("ground truth")
    return " + ".join(names) or "none"


def stage2_metrics(
    run: RunDir, store: VerdictStore | None = None, truth: GroundTruth | None = None
) -> Stage2Metrics:
    """Stage II metrics of one run."""
    return summarize(score_run(run, store, truth), truth_source(store, truth))
