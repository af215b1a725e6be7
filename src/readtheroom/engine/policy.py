"""The decision layer of the engine: which moments earn a VLM call (the gate) and what
to do with the answer (the policy), per person, with a belief carried across answers.

``prompt`` + ``preamble`` is the paper's pipeline: every Stage I event is sent to Stage II
and the action prompt's answer is the action. The cost-aware policies and the
value-of-information gates of :mod:`readtheroom.decisions` plug in by name.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

from readtheroom.decisions import Costs, DecisionModel
from readtheroom.decisions.belief import BeliefFilter
from readtheroom.decisions.policies import Choice
from readtheroom.decisions.voi import TICK, clip_kind
from readtheroom.errors import ConfigError
from readtheroom.records import Action, FramePeople, PreambleEvent, ReasoningResult, TriggerKind

TICK_S = 2.0


def load_decision_model(path: Path | None) -> DecisionModel:
    """The fitted model written by ``eval policies`` (decision_model.json), or the default."""
    if path is None:
        return DecisionModel()
    try:
        raw = json.loads(Path(path).read_text())
    except (OSError, json.JSONDecodeError) as err:
        raise ConfigError(
            f"{path}: cannot read the decision model ({err}); "
            "write one with `readtheroom eval policies` or omit --decision-model"
        ) from err
    return DecisionModel.from_dict(raw, source=str(path))


class DecisionLayer:
    """Per-track belief filters, the gate and the policy."""

    def __init__(
        self,
        policy: str = "prompt",
        gate: str = "preamble",
        model: DecisionModel | None = None,
        costs: Costs | None = None,
        recording: str = "",
    ) -> None:
        self.model = model or DecisionModel()
        self.costs = costs or Costs()
        self.policy_name, self.gate_name = policy, gate
        self.policy = self.model.policy(policy, self.costs)
        self.gate = self.model.gate(gate, self.costs)
        self.recording = recording
        self._filters: dict[int, BeliefFilter] = {}
        self._last_action: dict[int, Action] = {}
        self._next_tick: dict[int, float] = {}
        self._last_call: dict[int, float] = {}
        self._last_preamble: dict[int, float] = {}
        self._tick_kinds: dict[str, str] = {}  # event id of a plain clip -> its sensor kind

    @property
    def ticks(self) -> bool:
        """Whether the gate may call without a preamble (then every person is considered
        every ``TICK_S``): ``voi`` on any clip, ``both`` on follow-up clips."""
        return self.gate_name in ("voi", "both")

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
        return filt.predict(t, self._last_action.get(track_id))

    def kind(self, event: PreambleEvent | None, track_id: int, t_s: float) -> str:
        """The sensor kind of the clip a call would send now (``decisions.voi.clip_kind``)."""
        return self.model.clip_kind(event, t_s, self._last_preamble.get(track_id))

    def wants_call(self, event: PreambleEvent | None, track_id: int, t_s: float) -> bool:
        kind = self.kind(event, track_id, t_s)
        return self.gate.should_call(self.belief(track_id, t_s), event, t_s, kind)

    def due_ticks(self, people: FramePeople) -> list[PreambleEvent]:
        """Plain 2 s clips the value-of-information gate asks for (no preamble)."""
        if not self.ticks:
            return []
        out = []
        t = people.t_s
        for p in people.people:
            due = self._next_tick.setdefault(p.track_id, t + TICK_S)
            if t + 1e-9 < due:
                continue
            self._next_tick[p.track_id] = due + TICK_S
            if t - self._last_call.get(p.track_id, -math.inf) < TICK_S:
                continue
            if self.wants_call(None, p.track_id, t):
                out.append(
                    tick := PreambleEvent(
                        event_id=f"{self.recording or 'live'}-p{p.track_id}-tick-{round(t * 1000):07d}ms",
                        track_id=p.track_id,
                        kind=TriggerKind.GAZE,
                        t_start_s=t - TICK_S,
                        t_end_s=t,
                        t_trigger_s=t,
                        score=0.0,
                        distance_m=p.distance_m,
                        recording=self.recording,
                    )
                )
                self._tick_kinds[tick.event_id] = self.kind(None, p.track_id, t)
                self._last_call[p.track_id] = t
        return out

    def admit(self, event: PreambleEvent) -> bool:
        """Whether a Stage I event is worth its VLM call under the gate. Every event, called
        or not, opens its person's follow-up window."""
        ok = self.wants_call(event, event.track_id, event.t_trigger_s)
        last = self._last_preamble.get(event.track_id, -math.inf)
        self._last_preamble[event.track_id] = max(last, event.t_trigger_s)
        if ok:
            self._last_call[event.track_id] = event.t_trigger_s
        return ok

    def decide(self, event: PreambleEvent, result: ReasoningResult | None, t_s: float) -> Choice:
        filt, t = self._filter(event.track_id, t_s)
        filt.predict(t, self._last_action.get(event.track_id))
        kind = self._tick_kinds.get(event.event_id) or clip_kind(event)
        if result is not None and result.p_interact is not None:
            filt.update(self.model.calibrate(result.p_interact, kind), t)
        choice = self.policy.decide(filt.p_interact, result, after_preamble=kind != TICK)
        self._last_action[event.track_id] = choice.action
        return choice
