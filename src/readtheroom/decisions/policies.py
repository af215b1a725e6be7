"""Policies: belief (and the latest Stage II answer) -> Approach / Leave / Probe, with why.

- ``prompt``: the paper. Use the action the VLM's action prompt chose; Probe when there is
  no answer (the paper's default when the gate is closed).
- ``threshold``: myopic. Maximise the one-step utility of :class:`Costs`; Approach beats
  Leave above ``tau* = c_intrude / (r_hit + c_miss + c_intrude)``, and Probe (at
  ``-c_probe``) wins in the band where both terminal actions are worse than deferring.
- ``pomdp``: non-myopic. Value iteration (:mod:`readtheroom.decisions.pomdp`); probes when
  the value of waiting for another answer beats acting now. With the per-kind sensors of a
  fitted model it solves the regime-aware POMDP (cold / after a preamble), since an answer
  is worth far more right after a preamble than on a cold clip.

Every policy is a small object with ``decide(p_interact, result=None, after_preamble=False)
-> Choice`` (``after_preamble``: the next step falls in a preamble's follow-up window); it
holds no per-person state (the belief filter does) and does no I/O.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import NamedTuple, Protocol, runtime_checkable

import numpy as np

from readtheroom.decisions.belief import TransitionModel
from readtheroom.decisions.costs import ACTIONS, Costs
from readtheroom.decisions.pomdp import RegimeSolution, solve_pomdp, solve_regime_pomdp
from readtheroom.decisions.sensor import SensorModel
from readtheroom.decisions.voi import FOLLOWUP, FOLLOWUP_S, PREAMBLE
from readtheroom.records import Action, ReasoningResult
from readtheroom.registry import Registry


class Choice(NamedTuple):
    action: Action
    why: str


@runtime_checkable
class Policy(Protocol):
    name: str

    def decide(
        self,
        p_interact: float,
        result: ReasoningResult | None = None,
        after_preamble: bool = False,
    ) -> Choice: ...


POLICIES: Registry[Policy] = Registry("policy")


@POLICIES.register("prompt")
class PromptPolicy:
    """The paper's pipeline: the VLM's action as is; Probe without an answer."""

    name = "prompt"

    def __init__(self, **_: object) -> None:
        # Accepts (and ignores) the shared policy options so all policies build alike.
        pass

    def decide(
        self,
        p_interact: float,
        result: ReasoningResult | None = None,
        after_preamble: bool = False,
    ) -> Choice:
        if result is None:
            return Choice(Action.PROBE, "no Stage II answer: Probe is the default")
        return Choice(result.action, f"action prompt: {result.justification or result.action}")


@POLICIES.register("threshold")
class ThresholdPolicy:
    """Myopic expected-utility rule on the belief."""

    name = "threshold"

    def __init__(self, costs: Costs | None = None, **_: object) -> None:
        self.costs = costs or Costs()

    def decide(
        self,
        p_interact: float,
        result: ReasoningResult | None = None,
        after_preamble: bool = False,
    ) -> Choice:
        u = self.costs.utilities(p_interact)
        action = ACTIONS[int(np.argmax(u))]
        return Choice(
            action,
            f"P(I)={p_interact:.2f} (tau*={self.costs.tau:.2f}); "
            f"U approach {u[0]:+.2f}, leave {u[1]:+.2f}, probe {u[2]:+.2f}",
        )


@POLICIES.register("pomdp")
class PomdpPolicy:
    """Value iteration over a discretized belief; solved once at construction."""

    name = "pomdp"

    def __init__(
        self,
        costs: Costs | None = None,
        sensor: SensorModel | None = None,
        transitions: TransitionModel | None = None,
        gamma: float = 0.95,
        n_grid: int = 201,
        p_depart: float = 0.0,
        sensors: Mapping[str, SensorModel] | None = None,
        preamble_rate: tuple[float, float] | None = None,
        followup_s: float = FOLLOWUP_S,
        **_: object,
    ) -> None:
        self.costs = costs or Costs()
        self.sensor = sensor or SensorModel.symmetric()
        self.transitions = transitions or TransitionModel()
        kinds = dict(sensors or {})
        if preamble_rate is not None and PREAMBLE in kinds and FOLLOWUP in kinds:
            self.solution = solve_regime_pomdp(
                self.costs,
                kinds[PREAMBLE],
                kinds[FOLLOWUP],
                preamble_rate,
                max(1.0, followup_s / self.transitions.step_s),
                self.transitions,
                gamma=gamma,
                n_grid=n_grid,
                p_depart=p_depart,
            )
        else:  # one sensor for every clip: the same solution in both regimes
            one = solve_pomdp(
                self.costs, self.sensor, self.transitions, gamma=gamma, n_grid=n_grid,
                p_depart=p_depart,
            )  # fmt: skip
            self.solution = RegimeSolution(cold=one, hot=one)

    def decide(
        self,
        p_interact: float,
        result: ReasoningResult | None = None,
        after_preamble: bool = False,
    ) -> Choice:
        q = self.solution.for_regime(after_preamble).q_at(p_interact)
        action = ACTIONS[int(np.argmax(q))]
        regime = "after a preamble" if after_preamble else "cold"
        return Choice(
            action,
            f"P(I)={p_interact:.2f} ({regime}); Q approach {q[0]:+.2f}, leave {q[1]:+.2f}, "
            f"probe-and-wait {q[2]:+.2f}",
        )
