"""The decision layer: which moments earn a VLM call (the gate) and what to do with the
answer (the policy), per person, with a belief carried across answers.

``prompt`` + ``preamble`` is the paper's pipeline: every Stage I event is sent to Stage II
and the action prompt's answer is the action. The cost-aware policies and the
value-of-information gates plug in by name. The streaming engine and ``eval policies``'
replay both drive this one class, so they make the same calls and decisions.
"""

from __future__ import annotations

import json
import math
import statistics
from collections import deque
from pathlib import Path
from typing import Any

from readtheroom.decisions.belief import BeliefFilter
from readtheroom.decisions.costs import Costs
from readtheroom.decisions.model import DecisionModel
from readtheroom.decisions.policies import Choice, Policy
from readtheroom.decisions.voi import TICK, Gate, clip_kind
from readtheroom.errors import ConfigError
from readtheroom.records import Action, Decision, FramePeople, PreambleEvent, ReasoningResult
from readtheroom.stage2.context import plain_clip_event

TICK_S = 2.0
#: Seconds out of view after which a person's belief and bookkeeping are dropped.
FORGET_S = 300.0


def clip_complete(end_s: float, t_s: float, frame_s: float) -> bool:
    """Whether a clip ``[start, end_s)`` is complete with the frame at ``t_s``: its last
    frame is the one just before ``end_s``. The engine launches Stage II then; the replay
    counts the answer from the next frame on, as the offline engine applies it."""
    return end_s <= t_s + frame_s


def load_decision_model(path: Path | None) -> DecisionModel:
    """The fitted model (decision_model.json, written by ``readtheroom train decisions``
    or ``eval policies``), or the default."""
    if path is None:
        return DecisionModel()
    try:
        raw = json.loads(Path(path).read_text())
    except (OSError, json.JSONDecodeError) as err:
        raise ConfigError(
            f"{path}: cannot read the decision model ({err}); "
            "write one with `readtheroom train decisions` or omit --decision-model"
        ) from err
    return DecisionModel.from_dict(raw, source=str(path))


class DecisionLayer:
    """Per-track belief filters, the gate and the policy.

    ``policy`` and ``gate`` are registry names (built from ``model``) or objects already
    built (the replay builds each once for many episodes)."""

    def __init__(
        self,
        policy: str | Policy = "prompt",
        gate: str | Gate = "preamble",
        model: DecisionModel | None = None,
        costs: Costs | None = None,
        recording: str = "",
        far_m: float = 4.0,
        fps: float = 15.0,
    ) -> None:
        self.model = model or DecisionModel()
        self.costs = costs or Costs()
        self.policy = self.model.policy(policy, self.costs) if isinstance(policy, str) else policy
        self.gate = self.model.gate(gate, self.costs) if isinstance(gate, str) else gate
        self.recording = recording
        self.far_m = far_m  # Stage I's range: no plain clip of a person beyond it
        self.frame_s = 1.0 / fps
        # per person, (t_s, distance_m) of the last 2 s of frames they were seen in
        self._seen: dict[int, deque[tuple[float, float]]] = {}
        self._filters: dict[int, BeliefFilter] = {}
        self._last_action: dict[int, Action] = {}
        self._next_tick: dict[int, float] = {}
        self._last_call: dict[int, float] = {}
        self._last_preamble: dict[int, float] = {}
        self._tick_kinds: dict[str, str] = {}  # event id of a plain clip -> its sensor kind
        self._in_flight: dict[int, int] = {}  # calls per person not answered yet
        self._decided: set[int] = set()  # people the robot approached or left
        self._last_seen: dict[int, float] = {}
        self._next_prune_s = FORGET_S

    @property
    def ticks(self) -> bool:
        """Whether the gate may call without a preamble (then every person is considered
        every ``TICK_S``): the gate's own ``calls_without_preamble``."""
        return bool(self.gate.calls_without_preamble)

    def _filter(self, track_id: int, t_s: float) -> tuple[BeliefFilter, float]:
        """The person's filter, and ``t_s`` clamped to its clock: an answer about an
        earlier clip can arrive after a later preamble was admitted; it is applied now."""
        filt = self._filters.get(track_id)
        if filt is None:
            filt = self._filters[track_id] = self.model.new_filter()
            filt.reset(t_s)
        return filt, max(t_s, filt.t_s if filt.t_s is not None else t_s)

    def belief(self, track_id: int, t_s: float) -> float:
        filt, t = self._filter(track_id, t_s)
        return filt.predict(t, self._last_action.get(track_id, Action.PROBE))

    def kind(self, event: PreambleEvent | None, track_id: int, t_s: float) -> str:
        """The sensor kind of the clip a call would send now (``decisions.voi.clip_kind``)."""
        return self.model.clip_kind(event, t_s, self._last_preamble.get(track_id))

    def wants_call(self, event: PreambleEvent | None, track_id: int, t_s: float) -> bool:
        kind = self.kind(event, track_id, t_s)
        return self.gate.should_call(self.belief(track_id, t_s), event, t_s, kind)

    def is_plain_clip(self, event: PreambleEvent) -> bool:
        """Whether ``event`` is a plain clip this layer asked for (its clip is exactly
        ``[t_start_s, t_end_s)``, the last 2 s, with no padding)."""
        return event.event_id in self._tick_kinds

    def due_ticks(self, people: FramePeople) -> list[PreambleEvent]:
        """Plain 2 s clips the value-of-information gate asks for (no preamble).

        Steps end on the 2 s grid of recording time; a step's clip ``[end - 2, end)`` is
        due with the frame just before ``end``, for everyone seen during it (also someone
        who has just left the view: their last 2 s). None for a person the robot already
        approached or left, or whose last call is unanswered (the gate judges the next
        answer on a belief that holds the previous one), or whose median distance over the
        step is beyond ``far_m``, or whose preamble fired in the step (then that
        preamble's clip was the step's candidate, called or not): as `eval policies`
        replays it.
        """
        t = people.t_s
        for p in people.people:
            self._last_seen[p.track_id] = t
        if t >= self._next_prune_s:
            self._forget_gone(t)
        if not self.ticks:
            return []
        for p in people.people:
            seen = self._seen.setdefault(p.track_id, deque())
            seen.append((t, p.distance_m))
            while seen and seen[0][0] <= t - TICK_S - 1e-9:
                seen.popleft()
            if p.track_id not in self._next_tick:
                self._next_tick[p.track_id] = (math.floor(t / TICK_S + 1e-9) + 1) * TICK_S
        return self._steps_until(t + self.frame_s)

    def _forget_gone(self, t_s: float) -> None:
        """Drop the state of people out of view for ``FORGET_S`` with no call in flight:
        a robot runs for hours, and someone back after that long is a new encounter."""
        self._next_prune_s = t_s + TICK_S
        gone = [
            tr
            for tr, seen in self._last_seen.items()
            if t_s - seen > FORGET_S and not self._in_flight.get(tr)
        ]
        per_track: tuple[dict[int, Any], ...] = (
            self._last_seen,
            self._seen,
            self._filters,
            self._last_action,
            self._next_tick,
            self._last_call,
            self._last_preamble,
            self._in_flight,
        )
        for tr in gone:
            for state in per_track:
                state.pop(tr, None)
            self._decided.discard(tr)

    @property
    def tracked(self) -> int:
        """People the layer holds state for."""
        return len(self._last_seen.keys() | self._filters.keys())

    def final_ticks(self) -> list[PreambleEvent]:
        """At the end of a recording: the steps nobody's frames completed yet."""
        if not self.ticks:
            return []
        return self._steps_until(math.inf)

    def _steps_until(self, t_s: float) -> list[PreambleEvent]:
        out = []
        for track, due in list(self._next_tick.items()):
            if t_s + 1e-9 < due:
                continue
            seen = self._seen.get(track)
            if not seen or seen[-1][0] < due - TICK_S - 1e-9:  # gone before this step
                del self._next_tick[track]
                self._seen.pop(track, None)
                continue
            self._next_tick[track] = due + TICK_S
            in_step = [d for ts, d in seen if due - TICK_S - 1e-9 < ts < due]
            if in_step and (tick := self._step(track, due, in_step)) is not None:
                out.append(tick)
        return out

    def _step(self, track: int, due: float, distances: list[float]) -> PreambleEvent | None:
        if due - self._last_call.get(track, -math.inf) < TICK_S:
            return None
        if track in self._decided or self._in_flight.get(track, 0) > 0:
            return None
        finite = [d for d in distances if math.isfinite(d)]
        if not finite or not statistics.median(finite) <= self.far_m:
            return None  # beyond range, or no depth reading
        self._filter(track, due - TICK_S)  # the belief's clock starts with the first step in range
        if self._last_preamble.get(track, -math.inf) > due - TICK_S + 1e-9:
            return None  # this step's candidate was that preamble's clip
        if not self.wants_call(None, track, due):
            return None
        tick = plain_clip_event(self.recording, track, due, statistics.median(finite))
        self._tick_kinds[tick.event_id] = self.kind(None, track, due)
        self._called(track, due)
        return tick

    def _called(self, track_id: int, t_s: float) -> None:
        self._last_call[track_id] = t_s
        self._in_flight[track_id] = self._in_flight.get(track_id, 0) + 1

    def admit(self, event: PreambleEvent) -> bool:
        """Whether a Stage I event is worth its VLM call under the gate (the caller then
        makes the call and hands the answer to :meth:`decide`). Every event, called or not,
        opens its person's follow-up window. The paper's ``preamble`` gate sends every
        event; the cost-aware gates send none about a person the robot has approached (the
        interaction is under way), and a person it left gets a call only at a preamble."""
        # a person first met at a preamble: the belief's clock starts with that 2 s step
        self._filter(event.track_id, (math.ceil(event.t_trigger_s / TICK_S - 1e-9) - 1) * TICK_S)
        approached = self._last_action.get(event.track_id) is Action.APPROACH
        ok = not (approached and not self.gate.calls_after_approach) and self.wants_call(
            event, event.track_id, event.t_trigger_s
        )
        last = self._last_preamble.get(event.track_id, -math.inf)
        self._last_preamble[event.track_id] = max(last, event.t_trigger_s)
        if ok:
            self._called(event.track_id, event.t_trigger_s)
        return ok

    def decide(self, event: PreambleEvent, result: ReasoningResult | None, t_s: float) -> Choice:
        filt, t = self._filter(event.track_id, t_s)
        filt.predict(t, self._last_action.get(event.track_id, Action.PROBE))
        kind = self._tick_kinds.pop(event.event_id, None) or clip_kind(event)
        if result is not None and result.p_interact is not None:
            filt.update(self.model.calibrate(result.p_interact, kind), t)
        choice = self.policy.decide(filt.p_interact, result, after_preamble=kind != TICK)
        self._last_action[event.track_id] = choice.action
        self._in_flight[event.track_id] = max(0, self._in_flight.get(event.track_id, 0) - 1)
        if choice.action is not Action.PROBE:
            self._decided.add(event.track_id)
        return choice

    def decision(
        self,
        event: PreambleEvent,
        result: ReasoningResult | None,
        t_s: float,
        error: str | None = None,
        latency_s: float | None = None,
    ) -> Decision:
        """The robot's decision on one Stage II answer at ``t_s`` (the clip's end), for
        the engine and the replay alike: the policy's choice, or Probe with the reason
        when Stage II failed (``result`` is ``None``)."""
        choice = self.decide(event, result, t_s)
        if result is None:
            action, why = Action.PROBE, f"fallback: Stage II failed ({error})"
        else:
            action, why = choice.action, choice.why
        return Decision(
            t_s=t_s,
            track_id=event.track_id,
            action=action,
            why=why,
            event_id=event.event_id,
            intent=None if result is None else result.intent,
            uncertainty=None if result is None else result.uncertainty,
            latency_s=latency_s,
        )
