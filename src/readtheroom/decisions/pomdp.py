"""A small POMDP over intent, solved by value iteration on a discretized belief.

States (Interact, Not); actions Approach and Leave end the person's episode with the
rewards of :class:`~readtheroom.decisions.costs.Costs`; Probe pays ``c_probe`` (plus
``c_vlm`` for the answer it buys), lets intent move one step under the Probe transition,
and yields one Stage II answer drawn from the calibrated sensor model:

``V(b) = max(U_approach(b), U_leave(b), -c + gamma * [(1 - h) sum_k P(k | b~) V(b~_k) + h U_leave(b~)])``

with ``b~`` the predicted belief, ``b~_k`` its Bayes update on answer bin ``k`` and ``h``
(``p_depart``) the chance per step that the person walks away while the robot waits, which
ends their episode as a Leave (a miss, for an interactant).
``V`` lives on a uniform grid over P(Interact) and is linearly interpolated in between.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from readtheroom.decisions.belief import TransitionModel
from readtheroom.decisions.costs import ACTIONS, Costs
from readtheroom.decisions.sensor import SensorModel
from readtheroom.errors import ConfigError, DecisionError
from readtheroom.records import Action

FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True)
class PomdpSolution:
    """``values[i]`` = V at ``grid[i]``; ``q_values[i, a]`` per action in :data:`ACTIONS`."""

    grid: FloatArray
    values: FloatArray
    q_values: FloatArray
    iterations: int
    residual: float

    def q_at(self, p_interact: float) -> FloatArray:
        return np.array([np.interp(p_interact, self.grid, self.q_values[:, a]) for a in range(3)])

    def action_at(self, p_interact: float) -> Action:
        return ACTIONS[int(np.argmax(self.q_at(p_interact)))]

    def regions(self) -> list[tuple[Action, float, float]]:
        """The policy as contiguous belief intervals ``(action, from, to)`` on the grid."""
        best = np.argmax(self.q_values, axis=1)
        out: list[tuple[Action, float, float]] = []
        start = 0
        for i in range(1, len(best) + 1):
            if i == len(best) or best[i] != best[start]:
                out.append(
                    (ACTIONS[int(best[start])], float(self.grid[start]), float(self.grid[i - 1]))
                )
                start = i
        return out


def solve_pomdp(
    costs: Costs,
    sensor: SensorModel,
    transitions: TransitionModel | None = None,
    gamma: float = 0.95,
    n_grid: int = 201,
    charge_vlm: bool = True,
    p_depart: float = 0.0,
    tol: float = 1e-9,
    max_iter: int = 10_000,
) -> PomdpSolution:
    """Value iteration until the sup-norm change is below ``tol``."""
    if not 0.0 < gamma <= 1.0:
        raise ConfigError(f"solve_pomdp gamma = {gamma}; need 0 < gamma <= 1")
    if not 0.0 <= p_depart <= 1.0:
        raise ConfigError(f"solve_pomdp p_depart = {p_depart}; need a probability in [0, 1]")
    if n_grid < 2:
        raise ConfigError(f"solve_pomdp n_grid = {n_grid}; need at least 2 points")
    trans = transitions or TransitionModel.static()
    grid = np.linspace(0.0, 1.0, n_grid)
    # The probe step's predicted belief and answer distribution do not depend on V: precompute.
    pred = np.array([trans.predict(float(p), trans.step_s, Action.PROBE) for p in grid])
    p_obs, post = sensor.posteriors(pred)
    step_cost = costs.c_probe + (costs.c_vlm if charge_vlm else 0.0)
    terminal = costs.utilities(grid)[:, :2]
    departed = p_depart * costs.utilities(pred)[:, 1]  # walked away: the Leave outcome

    def backup(v: FloatArray) -> FloatArray:
        stay = (p_obs * np.interp(post, grid, v)).sum(axis=1)
        out: FloatArray = -step_cost + gamma * ((1.0 - p_depart) * stay + departed)
        return out

    values = terminal.max(axis=1)
    residual = float("inf")
    iterations = 0
    for iterations in range(1, max_iter + 1):  # noqa: B007 (reported in the solution)
        cont = backup(values)
        new = np.maximum(terminal.max(axis=1), cont)
        residual = float(np.max(np.abs(new - values)))
        values = new
        if residual < tol:
            break
    else:
        if gamma == 1.0:
            raise DecisionError(
                f"solve_pomdp: no convergence in {max_iter} iterations with gamma = 1 "
                "(an informative free probe never stops); use gamma < 1 or c_probe > 0"
            )
    cont = backup(values)
    q_values = np.column_stack([terminal, cont])
    return PomdpSolution(grid, values, q_values, iterations, residual)
