"""The engine's decision layer: which plain clips it asks for, and under which sensor."""

from __future__ import annotations

import numpy as np

from readtheroom.decisions import Costs, DecisionModel, SensorModel, TransitionModel
from readtheroom.decisions.voi import FOLLOWUP, TICK
from readtheroom.engine.policy import DecisionLayer
from readtheroom.records import (
    Action,
    FramePeople,
    Intent,
    PersonObservation,
    PreambleEvent,
    ReasoningResult,
    TriggerKind,
)

# A cold tick is useless, a gaze or follow-up clip the 80 % sensor; no preambles in the
# cold for the POMDP.
MODEL = DecisionModel(
    prior_interact=0.5,
    sensor=SensorModel.symmetric(0.5),
    transitions=TransitionModel.static(),
    kind_sensors={
        TICK: SensorModel.symmetric(0.5),
        FOLLOWUP: SensorModel.symmetric(0.8),
        "gaze": SensorModel.symmetric(0.8),
        "preamble": SensorModel.symmetric(0.5),
    },
    preamble_rate=(0.0, 0.0),
)
UNIT = Costs(r_hit=1.0, c_intrude=1.0, c_miss=1.0, c_probe=0.05, c_vlm=0.02)


def _people(t_s: float) -> FramePeople:
    person = PersonObservation(1, (0, 0, 10, 10), np.zeros((17, 2)), np.ones(17), 2.0)
    return FramePeople(round(t_s * 15), t_s, (person,))


def _gaze(t_s: float) -> PreambleEvent:
    return PreambleEvent(f"g{t_s}", 1, TriggerKind.GAZE, t_s - 1.0, t_s, t_s, 0.9)


def _answer(p: float) -> ReasoningResult:
    return ReasoningResult(
        "e", "self-consistency", (), (), "", "", Intent.INTERACT, 0.0, Action.PROBE, "", False,
        p_interact=p,
    )  # fmt: skip


def test_both_asks_for_follow_up_clips_only() -> None:
    layer = DecisionLayer("threshold", "both", MODEL, UNIT, recording="r")
    assert layer.ticks
    asked = [len(layer.due_ticks(_people(t))) for t in (0.0, 2.0, 4.0)]
    assert asked == [0, 0, 0]  # cold: a plain clip would be the useless sensor
    assert layer.admit(_gaze(4.5))  # gaze LR 3 moves 0.5 to 0.75: EVOI 0.0325 > 0.02
    assert layer.kind(None, 1, 6.0) == FOLLOWUP
    # the next tick falls 2 s after the last call: skipped; the one after is a follow-up
    assert layer.due_ticks(_people(6.0)) == []
    ticks = layer.due_ticks(_people(8.0))
    assert len(ticks) == 1 and "-tick-" in ticks[0].event_id
    assert layer.kind(None, 1, 4.5 + 9.0) == TICK  # the window closed


def test_a_follow_up_answer_is_decided_after_a_preamble() -> None:
    layer = DecisionLayer("pomdp", "voi", MODEL, UNIT, recording="r")
    layer.admit(_gaze(2.0))
    (tick,) = layer.due_ticks(_people(4.0)) or layer.due_ticks(_people(6.0))
    choice = layer.decide(tick, _answer(0.5), tick.t_end_s)
    # An uninformative answer at b = 0.5: the cold policy would approach (tau* = 1/3), but
    # after a preamble the 80 % follow-up sensor makes probing worth more.
    assert choice.action is Action.PROBE and "after a preamble" in choice.why
