"""Expert-style annotations: the ground truth at 2 s intervals, two annotators who
sometimes disagree, and the merge by the earlier decision timing (the paper's rule).

The truth comes from the timeline's events: the interval in which the gaze shift's head
turn is half done (its peak speed: where an annotator sees the turn, so a turn starting
just before an interval's end is labelled in the next one, where most of it happens; or,
for unaware people, the robot's entry into 1.2 m) carries the preamble; the one
holding the cue carries the cue, its signal and the decision, which stays for the rest
of the episode; every interval before it is ``probe``. Each annotator shifts the
decision timing by one interval now and then (more often for unaware people, whose
noticing is ambiguous, as the paper's appendix notes) and sometimes names a different
cue; the rates give a decision-timing kappa near the paper's 0.81.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np
import pandas as pd

from readtheroom.formats.annotations import ANNOTATION_COLUMNS
from readtheroom.formats.merge import merge_earliest
from readtheroom.sim.scenario import EpisodePlan, PersonPlan
from readtheroom.sim.timeline import PersonEvents, Timeline

INTERVAL_S = 2.0
P_SHIFT = 0.45  # per annotator and person: decision timing one interval off
P_SHIFT_UNAWARE = 0.65
P_CUE_SWAP = 0.08
_SIGNAL = {
    ("interact", "wave"): "request",
    ("interact", "posture-change"): "request",
    ("donot", "look-away"): "reject",
    ("donot", "posture-change"): "reject",
    ("donot", "continue-activity"): "ignoring",
}
_CUE_CONFUSION = {
    "wave": "posture-change",
    "posture-change": "look-away",
    "look-away": "continue-activity",
    "continue-activity": "look-away",
}


def intervals(duration_s: float) -> list[tuple[float, float]]:
    k = max(1, math.ceil(duration_s / INTERVAL_S - 1e-9))
    out = [(i * INTERVAL_S, min((i + 1) * INTERVAL_S, duration_s)) for i in range(k)]
    return [(a, b) for a, b in out if b - a > 1e-6]


def _index(t_s: float, spans: list[tuple[float, float]]) -> int | None:
    if not math.isfinite(t_s):
        return None
    for i, (a, b) in enumerate(spans):
        if a <= t_s < b:
            return i
    return None


def truth_rows(
    plan: EpisodePlan, p: PersonPlan, ev: PersonEvents, t_turn_s: float = math.nan
) -> list[dict[str, object]]:
    """``t_turn_s``: when the gaze-shift turn is half done (default: its onset)."""
    spans = intervals(plan.duration_s)
    seen = t_turn_s if math.isfinite(t_turn_s) else ev.t_gaze_s
    pre_t = ev.t_entry_s if p.intent == "unaware" else seen
    if _index(pre_t, spans) is None and math.isfinite(ev.t_gaze_s):
        pre_t = ev.t_gaze_s  # a turn still going when the episode ends
    i_pre = _index(pre_t, spans)
    i_cue = _index(ev.t_cue_s, spans)
    rows: list[dict[str, object]] = []
    decision = "approach" if p.intent == "interact" else "leave"
    for i, (a, b) in enumerate(spans):
        cue = p.cue if i == i_cue else "none"
        if p.cue == "wave" and i_cue is not None and i == i_cue + 1 and ev.t_cue_s > b - 3.5:
            cue = "wave"  # a wave of 1-3 s often runs into the next interval
        signal = "none"
        if i == i_cue:
            signal = "unaware" if p.intent == "unaware" else _SIGNAL[(p.intent, p.cue)]
        rows.append(
            {
                "episode_id": plan.episode_id,
                "person_id": p.person_id,
                "annotator": "truth",
                "t_start_s": a,
                "t_end_s": b,
                "preamble": (
                    ("proxemic-entry" if p.intent == "unaware" else "gaze-shift")
                    if i == i_pre
                    else "none"
                ),
                "cue": cue,
                "signal": signal,
                "decision": decision if i_cue is not None and i >= i_cue else "probe",
            }
        )
    return rows


def _annotator(
    rows: list[dict[str, object]],
    name: str,
    unaware: bool,
    rng: np.random.Generator,
) -> list[dict[str, object]]:
    out = [{**r, "annotator": name} for r in rows]
    decided = [i for i, r in enumerate(out) if r["decision"] != "probe"]
    label = str(out[decided[0]]["decision"]) if decided else "probe"
    if decided and rng.random() < (P_SHIFT_UNAWARE if unaware else P_SHIFT):
        first = decided[0] + int(rng.choice((-1, 1)))
        first = max(0, first)
        for i, r in enumerate(out):
            r["decision"] = label if i >= first else "probe"
    for r in out:
        if r["cue"] != "none" and rng.random() < P_CUE_SWAP:
            r["cue"] = _CUE_CONFUSION[str(r["cue"])]
    return out


def annotate(
    plan: EpisodePlan,
    tl: Timeline,
    rng: np.random.Generator,
    turn_s: Mapping[int, float] | None = None,
) -> pd.DataFrame:
    """Rows of annotators ``a`` and ``b`` and the ``merged`` rows, for every interactant.

    ``turn_s``: person id -> when that person's gaze-shift turn is half done (seconds).
    """
    rows: list[dict[str, object]] = []
    for p in plan.people:
        if not p.interactant:
            continue
        truth = truth_rows(
            plan, p, tl.events[p.person_id], (turn_s or {}).get(p.person_id, math.nan)
        )
        rows += _annotator(truth, "a", p.intent == "unaware", rng)
        rows += _annotator(truth, "b", p.intent == "unaware", rng)
    df = pd.DataFrame(rows, columns=list(ANNOTATION_COLUMNS))
    merged = merge_earliest(df)
    return pd.concat([df, merged], ignore_index=True)
