"""The engine's decision layer: which plain clips it asks for, and under which sensor."""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from readtheroom.decisions import Costs, DecisionModel, SensorModel, TransitionModel
from readtheroom.decisions.layer import DecisionLayer
from readtheroom.decisions.voi import FOLLOWUP, TICK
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


def _people(t_s: float, distance_m: float = 2.0) -> FramePeople:
    person = PersonObservation(1, (0, 0, 10, 10), np.zeros((17, 2)), np.ones(17), distance_m)
    return FramePeople(round(t_s * 15), t_s, (person,))


def _feed(
    layer: DecisionLayer, t0_s: float, t1_s: float, distance_m: float = 2.0
) -> list[PreambleEvent]:
    """Frames at 15 fps on ``[t0_s, t1_s)``; the plain clips they made due."""
    out = []
    for i in range(round(t0_s * 15), round(t1_s * 15)):
        out += layer.due_ticks(_people(i / 15, distance_m))
    return out


def _gaze(t_s: float) -> PreambleEvent:
    return PreambleEvent(f"g{t_s}", 1, TriggerKind.GAZE, t_s - 1.0, t_s, t_s, 0.9)


def _answer(p: float) -> ReasoningResult:
    return ReasoningResult(
        "e", "self-consistency", (), (), "", "", Intent.INTERACT, 0.0, Action.PROBE, "", False,
        p_interact=p,
    )  # fmt: skip


def test_steps_are_due_with_the_frame_that_completes_them() -> None:
    layer = DecisionLayer("threshold", "voi", MODEL, UNIT, recording="r")
    layer.admit(gaze := _gaze(1.0))
    layer.decide(gaze, _answer(0.3), 1.5)  # a weak "no": Probe; the follow-up window opens
    # [0, 2) held the preamble (its clip was that step's candidate); [2, 4) is a follow-up
    assert _feed(layer, 0.0, 3.9) == []
    (tick,) = layer.due_ticks(_people(59 / 15))  # the last frame of [2, 4)
    assert (tick.t_start_s, tick.t_end_s) == (2.0, 4.0) and layer.is_plain_clip(tick)
    assert "-tick-0004000ms" in tick.event_id


def test_both_asks_for_follow_up_clips_only() -> None:
    layer = DecisionLayer("threshold", "both", MODEL, UNIT, recording="r")
    assert layer.ticks
    assert _feed(layer, 0.0, 4.0) == []  # cold: a plain clip would be the useless sensor
    gaze = _gaze(4.5)
    assert layer.admit(gaze)  # gaze LR 3 moves 0.5 to 0.75: EVOI 0.0325 > 0.02
    assert layer.kind(None, 1, 8.0) == FOLLOWUP
    # [4, 6): its candidate was the preamble; [6, 8): that call is still unanswered
    assert _feed(layer, 4.0, 8.0) == []
    # a weak "no" (q = 0.3 from b = 0.5 -> 0.3: U_A -0.4, U_L -0.3, so Probe) answers it
    assert layer.decide(gaze, _answer(0.3), 8.5).action is Action.PROBE
    (tick,) = _feed(layer, 8.0, 10.0)
    assert tick.t_end_s == 10.0 and layer.kind(None, 1, 10.0) == FOLLOWUP
    assert layer.kind(None, 1, 4.5 + 9.0) == TICK  # the window closed


def test_no_plain_clips_once_the_robot_has_acted() -> None:
    layer = DecisionLayer("threshold", "voi", MODEL, UNIT, recording="r")
    gaze = _gaze(2.0)
    assert layer.admit(gaze)
    assert layer.decide(gaze, _answer(0.9), 3.0).action is Action.APPROACH
    assert _feed(layer, 0.0, 10.0) == []


def test_a_follow_up_answer_is_decided_after_a_preamble() -> None:
    # An uninformative answer at b = 0.5: the cold policy would approach (tau* = 1/3), but
    # after a preamble the 80 % follow-up sensor makes probing worth more.
    layer = DecisionLayer("pomdp", "voi", MODEL, UNIT, recording="r")
    gaze = _gaze(1.0)
    layer.admit(gaze)
    choice = layer.decide(gaze, _answer(0.5), 1.5)
    assert choice.action is Action.PROBE and "after a preamble" in choice.why
    tick = _feed(layer, 0.0, 4.0)[0]
    assert layer.kind(None, 1, tick.t_end_s) == FOLLOWUP
    choice = layer.decide(tick, _answer(0.5), tick.t_end_s)
    assert choice.action is Action.PROBE and "after a preamble" in choice.why


def test_no_plain_clips_beyond_range() -> None:
    layer = DecisionLayer("threshold", "voi", MODEL, UNIT, recording="r", far_m=4.0)
    layer.admit(gaze := _gaze(1.0))
    layer.decide(gaze, _answer(0.3), 1.5)  # a weak "no": Probe, the window is open
    assert _feed(layer, 0.0, 2.0, distance_m=5.0) == []
    assert _feed(layer, 2.0, 4.0, distance_m=float("nan")) == []  # no depth: no call
    assert len(_feed(layer, 4.0, 6.0, distance_m=3.0)) == 1


def test_a_refused_preamble_takes_its_step() -> None:
    # Without a gaze sensor (the pooled one is useless) the gate refuses the gaze clip;
    # the plain clip of the same 2 s would contain that preamble, so none is asked for
    # then. The next step's plain clip is a follow-up and is asked for.
    model = replace(
        MODEL, kind_sensors={k: v for k, v in MODEL.kind_sensors.items() if k != "gaze"}
    )
    layer = DecisionLayer("threshold", "voi", model, UNIT, recording="r")
    assert _feed(layer, 0.0, 2.0) == []
    assert not layer.admit(_gaze(3.0))
    assert _feed(layer, 2.0, 4.0) == []
    (tick,) = _feed(layer, 4.0, 6.0)
    assert layer.kind(None, 1, tick.t_end_s) == FOLLOWUP


def test_the_last_steps_at_the_end_of_a_recording() -> None:
    # The person is seen until 4.5 s, the recording ends there: [4, 6) has their last
    # half second, and close() asks for it.
    layer = DecisionLayer("threshold", "voi", MODEL, UNIT, recording="r")
    layer.admit(gaze := _gaze(1.0))
    layer.decide(gaze, _answer(0.3), 1.5)
    for tick in _feed(layer, 0.0, 4.5):  # no evidence: b stays 0.3, Probe
        assert layer.decide(tick, _answer(0.5), tick.t_end_s).action is Action.PROBE
    (last,) = layer.final_ticks()
    assert (last.t_start_s, last.t_end_s) == (4.0, 6.0)
    assert layer.final_ticks() == []  # once


def test_people_long_out_of_view_are_forgotten_unless_a_call_is_pending() -> None:
    from readtheroom.decisions.layer import FORGET_S

    layer = DecisionLayer("threshold", "voi", MODEL, UNIT, recording="r")
    layer.admit(gaze := _gaze(1.0))
    layer.decide(gaze, _answer(0.9), 1.5)  # person 1: answered
    layer.admit(PreambleEvent("p3", 3, TriggerKind.PROXEMIC, 0.0, 1.0, 1.0, 0.9))  # unanswered
    _feed(layer, 0.0, 4.0)
    assert layer.tracked == 2

    def other(t_s: float) -> FramePeople:  # someone else keeps the camera busy
        person = PersonObservation(2, (0, 0, 10, 10), np.zeros((17, 2)), np.ones(17), 9.0)
        return FramePeople(round(t_s * 15), t_s, (person,))

    for i in range(4 * 15, round((FORGET_S - 10) * 15), 15):
        layer.due_ticks(other(i / 15))
    assert layer.tracked == 3  # not yet: a few minutes is not long
    for i in range(round((FORGET_S - 10) * 15), round((FORGET_S + 10) * 15), 15):
        layer.due_ticks(other(i / 15))
    assert layer.tracked == 2  # person 1 is gone; person 3 still waits for an answer
    assert layer.belief(1, FORGET_S + 10) == MODEL.prior_interact  # a new encounter


class _EveryStepGate:
    """A gate the layer has never heard of: it says what it needs, not its name."""

    name = "every-step"
    calls_without_preamble = True
    calls_after_approach = False

    def should_call(self, p_interact, preamble, t_s, kind=None):  # type: ignore[no-untyped-def]
        return True


class _PreamblesOnlyGate(_EveryStepGate):
    calls_without_preamble = False


def test_a_gate_is_known_by_its_capabilities_not_its_name() -> None:
    layer = DecisionLayer("threshold", _EveryStepGate(), MODEL, UNIT)
    assert layer.ticks and [t.t_end_s for t in _feed(layer, 0.0, 2.0)] == [2.0]
    quiet = DecisionLayer("threshold", _PreamblesOnlyGate(), MODEL, UNIT)
    assert not quiet.ticks and _feed(quiet, 0.0, 6.0) == []
    # approached: a gate that does not call after an approach sends no more preambles
    assert quiet.admit(_gaze(1.0))
    assert quiet.decide(_gaze(1.0), _answer(0.99), 2.0).action is Action.APPROACH
    assert not quiet.admit(_gaze(3.0))
