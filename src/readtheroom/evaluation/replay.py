"""The decision replay of ``eval policies``: each person's stream through the engine's own
:class:`~readtheroom.decisions.layer.DecisionLayer`, frame by frame, in the order the
offline engine applies things:

1. at a frame's start, the answers of the clips completed so far, in launch order (the
   offline engine waits for them: ``Engine.wait_for_answers``);
2. the person's Stage I events of that frame, each offered to ``admit`` (every event,
   as the engine offers them, not only a step's first);
3. the plain clips the layer asks for (``due_ticks``);
4. the clips that frame completes are launched (``clip_complete``).

At the recording's end, as ``Engine.close``: every clip still waiting is launched and
answered, then the last steps' plain clips (``final_ticks``). Stage II is not called:
the answers come from the stream (``PersonStream.answers``), computed once and shared by
every policy and gate. A person is then scored as ``eval decisions`` scores a run: the
first Approach or Leave is the decision, the calls counted up to it.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import asdict, dataclass, replace
from typing import Any

import numpy as np

from readtheroom.decisions.costs import Costs
from readtheroom.decisions.fit import Fitted
from readtheroom.decisions.layer import DecisionLayer, clip_complete
from readtheroom.decisions.policies import Policy
from readtheroom.decisions.streams import ClipAnswer, PersonStream
from readtheroom.decisions.voi import Gate
from readtheroom.evaluation.run_decisions import first_decision
from readtheroom.records import Action, Decision, FramePeople, PersonObservation, PreambleEvent
from readtheroom.stage2.context import plain_clip_event

logger = logging.getLogger(__name__)

PAPER = ("prompt", "preamble")  # (policy, gate) of the paper's pipeline: the first row
#: Stage I's range: no plain clip of a person beyond it (``GateConfig.far_m``)
FAR_M = 4.0


@dataclass(frozen=True)
class PersonDecision:
    """What the replay decided about one person."""

    action: Action  # APPROACH or LEAVE (a timeout is LEAVE with ``timed_out``)
    t_s: float
    vlm_calls: int  # calls answered up to (and with) the decision
    timed_out: bool
    why: str


def run_person(
    stream: PersonStream, policy_name: str, gate_name: str, fitted: Fitted, costs: Costs
) -> PersonDecision:
    """Replay one person under one policy and gate."""
    policy, gate = _build(policy_name, gate_name, fitted, costs)
    return replay_person(stream, policy, gate, fitted, costs)


def _build(
    policy_name: str, gate_name: str, fitted: Fitted, costs: Costs, horizon: int = 1
) -> tuple[Policy, Gate]:
    return fitted.model.policy(policy_name, costs), fitted.model.gate(gate_name, costs, horizon)


def replay_person(
    stream: PersonStream,
    policy: Policy,
    gate: Gate,
    fitted: Fitted,
    costs: Costs,
    far_m: float = FAR_M,
) -> PersonDecision:
    """One person through a fresh :class:`DecisionLayer` (module docstring)."""
    view = _EngineView(stream)
    layer = DecisionLayer(
        policy,
        gate,
        fitted.model,
        costs,
        recording=stream.episode_id,
        far_m=far_m,
        fps=view.fps,
    )
    decisions: list[Decision] = []
    waiting: list[tuple[PreambleEvent, float]] = []  # clips not complete yet
    launched: list[tuple[PreambleEvent, float]] = []

    def start(event: PreambleEvent) -> None:
        waiting.append((event, view.clip_end(event)))

    def launch(t_s: float) -> None:
        due = [w for w in waiting if clip_complete(w[1], t_s, view.frame_s)]
        for w in due:
            waiting.remove(w)
            launched.append(w)

    def answer_launched() -> None:
        for event, end_s in launched:
            got = view.answer(event)
            decisions.append(layer.decision(event, got, end_s, "no answer in the stream"))
        launched.clear()

    for t_s, people, events in view.frames():
        answer_launched()
        if _decided(decisions):  # the first Approach or Leave is all that is scored
            return _verdict(stream, decisions)
        for event in events:
            if layer.admit(event):
                start(event)
        for tick in layer.due_ticks(people):
            start(tick)
        launch(t_s)
    launch(math.inf)
    answer_launched()
    for tick in layer.final_ticks():
        start(tick)
    launch(math.inf)
    answer_launched()
    return _verdict(stream, decisions)


def _decided(decisions: Sequence[Decision]) -> bool:
    return any(d.action is not Action.PROBE for d in decisions)


def _verdict(stream: PersonStream, decisions: Sequence[Decision]) -> PersonDecision:
    rows = [d.to_dict() for d in decisions]
    first, calls = first_decision(rows)
    if first is not None:
        return PersonDecision(
            Action(first["action"]), float(first["t_s"]), calls, False, first["why"]
        )
    # undecided: when the person left, i.e. their last step (or its preamble), or the
    # last answer if later (time to decision counts these too)
    last = stream.ticks[-1] if stream.ticks else None
    t_left = stream.t_first_s if last is None else last.t_s
    if last is not None and last.preamble is not None:
        t_left = last.preamble.t_trigger_s
    t_end = max([t_left, *(d.t_s for d in decisions)])
    return PersonDecision(
        Action.LEAVE, t_end, calls, True, "no decision before the person left: the robot moves on"
    )


class _EngineView:
    """A stream as the engine would see it: the recording's frame grid, the person's
    observation on the frames they are tracked in, their Stage I events on the frames
    that fired them, and the answer (and clip end) of every clip. A stream built by hand
    (ticks only) is seen in range throughout its ticks, its preambles those of its ticks."""

    def __init__(self, stream: PersonStream) -> None:
        self.stream = stream
        self.fps = stream.fps
        self.frame_s = 1.0 / self.fps
        answers = dict(stream.answers)
        seen = list(stream.frames)
        preambles = list(stream.preambles)
        # the first frame at or after each trigger (frame and table times differ in bits)
        at = {e.event_id: math.ceil(e.t_trigger_s * self.fps - 0.25) for e in preambles}
        if not seen:  # built by hand: the ticks are all there is
            for tick in stream.ticks:
                if tick.preamble is not None:  # about this person, whatever track it names
                    pre = replace(tick.preamble, track_id=stream.person_id)
                    preambles.append(pre)
                    answers[pre.event_id] = ClipAnswer(tick.answer, tick.answer_t_s)
                    # it fired in its tick: by the tick's last frame at the latest
                    last_in_tick = math.ceil(tick.t_s * self.fps - 0.25) - 1
                    at[pre.event_id] = min(
                        math.ceil(pre.t_trigger_s * self.fps - 0.25), last_in_tick
                    )
                else:
                    plain = plain_clip_event(stream.episode_id, stream.person_id, tick.t_s)
                    answers[plain.event_id] = ClipAnswer(tick.answer, tick.answer_t_s)
            last = max((t.t_s for t in stream.ticks), default=stream.t_first_s)
            k0 = math.ceil(stream.t_first_s * self.fps - 1e-6)
            seen = [(k / self.fps, 1.0) for k in range(k0, round(last * self.fps) + 1)]
        self.answers = answers
        self._seen = {round(t * self.fps): (t, d) for t, d in seen}
        self._events: dict[int, list[PreambleEvent]] = {}
        for e in sorted(preambles, key=lambda e: e.t_trigger_s):
            self._events.setdefault(at[e.event_id], []).append(e)
        ends = [a.t_end_s for a in answers.values()]
        last_k = max([*self._seen, *self._events, math.ceil(max(ends, default=0.0) * self.fps)])
        self.n_frames = max(stream.n_frames, last_k + 2)

    def frames(self) -> Iterator[tuple[float, FramePeople, list[PreambleEvent]]]:
        k0 = min([*self._seen, *self._events], default=0)
        for k in range(k0, self.n_frames):
            t_s, distance = self._seen.get(k, (k / self.fps, math.nan))
            people: tuple[PersonObservation, ...] = ()
            if k in self._seen:
                people = (_observation(self.stream.person_id, distance),)
            yield t_s, FramePeople(frame_index=k, t_s=t_s, people=people), self._events.get(k, [])

    def clip_end(self, event: PreambleEvent) -> float:
        got = self.answers.get(event.event_id)
        return got.t_end_s if got is not None else event.t_end_s

    def answer(self, event: PreambleEvent) -> Any:
        got = self.answers.get(event.event_id)
        if got is None:
            logger.warning("replay: no answer for %s in the stream", event.event_id)
            return None
        return got.result


def _observation(track_id: int, distance_m: float) -> PersonObservation:
    return PersonObservation(
        track_id=track_id,
        bbox_xyxy_px=(0.0, 0.0, 1.0, 1.0),
        keypoints_xy_px=np.zeros((17, 2), dtype=np.float32),
        keypoint_conf=np.ones(17, dtype=np.float32),
        distance_m=distance_m,
    )


@dataclass(frozen=True)
class PolicyRow:
    policy: str
    gate: str
    vlm_calls: int
    accuracy: float
    intrusions: int  # approached a person without intent
    misses: int  # left (or never approached) a person with intent
    mean_time_to_decision_s: float
    people: int
    approached: int
    undecided: int  # timed out (counted as Leave)
    mean_delay_vs_annotation_s: float | None

    @property
    def errors(self) -> int:
        return self.intrusions + self.misses


def score(
    policy: str, gate: str, streams: Sequence[PersonStream], outcomes: Sequence[PersonDecision]
) -> PolicyRow:
    correct = intr = miss = appr = undecided = 0
    times, delays = [], []
    for s, o in zip(streams, outcomes, strict=True):
        approach = o.action is Action.APPROACH
        appr += approach
        undecided += o.timed_out
        correct += approach == s.interact
        intr += approach and not s.interact
        miss += s.interact and not approach
        times.append(o.t_s - s.t_first_s)
        if s.t_annotated_s is not None and not o.timed_out:
            delays.append(o.t_s - s.t_annotated_s)
    n = len(streams)
    return PolicyRow(
        policy=policy,
        gate=gate,
        vlm_calls=sum(o.vlm_calls for o in outcomes),
        accuracy=correct / n if n else float("nan"),
        intrusions=intr,
        misses=miss,
        mean_time_to_decision_s=float(np.mean(times)) if times else float("nan"),
        people=n,
        approached=appr,
        undecided=undecided,
        mean_delay_vs_annotation_s=float(np.mean(delays)) if delays else None,
    )


def replay_streams(
    streams: Sequence[PersonStream],
    policy_name: str,
    gate_name: str,
    fitted: Fitted,
    costs: Costs,
    horizon: int = 1,
) -> list[PersonDecision]:
    """Every person under one policy and gate (each built once)."""
    policy, gate = _build(policy_name, gate_name, fitted, costs, horizon)
    return [replay_person(s, policy, gate, fitted, costs) for s in streams]


def evaluate_streams(
    streams: Sequence[PersonStream],
    fitted: Fitted,
    costs: Costs,
    policies: Iterable[str] = ("prompt", "threshold", "pomdp"),
    gates: Iterable[str] = ("preamble", "voi", "both"),
    horizon: int = 1,
) -> list[PolicyRow]:
    """One row per policy x gate; the paper's pipeline first. ``horizon``: the VoI gates'
    look-ahead (answers)."""
    combos = [(p, g) for p in policies for g in gates]
    combos.sort(key=lambda c: c != PAPER)
    rows = []
    for pol_name, gate_name in combos:
        outcomes = replay_streams(streams, pol_name, gate_name, fitted, costs, horizon)
        rows.append(score(pol_name, gate_name, streams, outcomes))
        logger.info("%s/%s: %s", pol_name, gate_name, rows[-1])
    return rows


#: c_vlm values swept for the cost-aware gates: the VLM-calls / decision-quality curve.
C_VLM_SWEEP: tuple[float, ...] = (0.0, 0.005, 0.01, 0.02, 0.05, 0.1, 0.2)


def frontier(
    streams: Sequence[PersonStream],
    fitted: Fitted,
    costs: Costs,
    c_vlms: Sequence[float] = C_VLM_SWEEP,
    policies: Iterable[str] = ("threshold", "pomdp"),
    gates: Iterable[str] = ("voi", "both"),
) -> list[dict[str, Any]]:
    """Rows of ``evaluate_streams`` for each ``c_vlm``: how calls trade against errors."""
    out = []
    pols, gts = tuple(policies), tuple(gates)
    for c in c_vlms:
        swept = replace(costs, c_vlm=c)
        for row in evaluate_streams(streams, fitted, swept, pols, gts):
            out.append({"c_vlm": c, **asdict(row)})
    return out
