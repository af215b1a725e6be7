"""Policies: belief (and the latest Stage II answer) -> Approach / Leave / Probe, with why.

- ``prompt``: the paper. Use the action the VLM's action prompt chose; Probe when there is
  no answer (the paper's default when the gate is closed).
- ``threshold``: myopic. Maximise the one-step utility of :class:`Costs`; Approach beats
  Leave above ``tau* = c_intrude / (r_hit + c_miss + c_intrude)``, and Probe (at
  ``-c_probe``) wins in the band where both terminal actions are worse than deferring.
- ``pomdp``: non-myopic. Value iteration (:mod:`readtheroom.decisions.pomdp`); probes when
  the value of waiting for another answer beats acting now.

Every policy is a small object with ``decide(p_interact, result=None) -> Choice``; it holds
no per-person state (the belief filter does) and does no I/O.
"""

from __future__ import annotations

from typing import NamedTuple, Protocol, runtime_checkable

import numpy as np

from readtheroom.decisions.belief import TransitionModel
from readtheroom.decisions.costs import ACTIONS, Costs
from readtheroom.decisions.pomdp import PomdpSolution, solve_pomdp
from readtheroom.decisions.sensor import SensorModel
from readtheroom.records import Action, ReasoningResult
from readtheroom.registry import Registry


class Choice(NamedTuple):
    action: Action
    why: str


@runtime_checkable
class Policy(Protocol):
    name: str

    def decide(self, p_interact: float, result: ReasoningResult | None = None) -> Choice: ...


POLICIES: Registry[Policy] = Registry("policy")


@POLICIES.register("prompt")
class PromptPolicy:
    """The paper's pipeline: the VLM's action as is; Probe without an answer."""

    name = "prompt"

    def __init__(self, **_: object) -> None:
        # Accepts (and ignores) the shared policy options so all policies build alike.
        pass

    def decide(self, p_interact: float, result: ReasoningResult | None = None) -> Choice:
        if result is None:
            return Choice(Action.PROBE, "no Stage II answer: Probe is the default")
        return Choice(result.action, f"action prompt: {result.justification or result.action}")


@POLICIES.register("threshold")
class ThresholdPolicy:
    """Myopic expected-utility rule on the belief."""

    name = "threshold"

    def __init__(self, costs: Costs | None = None, **_: object) -> None:
        self.costs = costs or Costs()

    def decide(self, p_interact: float, result: ReasoningResult | None = None) -> Choice:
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
        **_: object,
    ) -> None:
        self.costs = costs or Costs()
        self.sensor = sensor or SensorModel.symmetric()
        self.transitions = transitions or TransitionModel()
        self.solution: PomdpSolution = solve_pomdp(
            self.costs, self.sensor, self.transitions, gamma=gamma, n_grid=n_grid, p_depart=p_depart
        )

    def decide(self, p_interact: float, result: ReasoningResult | None = None) -> Choice:
        q = self.solution.q_at(p_interact)
        action = ACTIONS[int(np.argmax(q))]
        return Choice(
            action,
            f"P(I)={p_interact:.2f}; Q approach {q[0]:+.2f}, leave {q[1]:+.2f}, "
            f"probe-and-wait {q[2]:+.2f}",
        )
