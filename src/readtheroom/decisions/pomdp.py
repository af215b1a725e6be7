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


def _belief_grid(
    name: str,
    gamma: float,
    p_depart: float,
    n_grid: int,
    transitions: TransitionModel | None,
) -> tuple[FloatArray, FloatArray]:
    """The checked solver options' belief grid, and each point one Probe step later."""
    if not 0.0 < gamma <= 1.0:
        raise ConfigError(f"{name} gamma = {gamma}; need 0 < gamma <= 1")
    if not 0.0 <= p_depart <= 1.0:
        raise ConfigError(f"{name} p_depart = {p_depart}; need a probability in [0, 1]")
    if n_grid < 2:
        raise ConfigError(f"{name} n_grid = {n_grid}; need at least 2 points")
    trans = transitions or TransitionModel.static()
    grid = np.linspace(0.0, 1.0, n_grid)
    pred = np.array([trans.predict(float(p), trans.step_s, Action.PROBE) for p in grid])
    return grid, pred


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
    grid, pred = _belief_grid("solve_pomdp", gamma, p_depart, n_grid, transitions)
    # The probe step's predicted belief and answer distribution do not depend on V: precompute.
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


@dataclass(frozen=True)
class RegimeSolution:
    """The regime-aware POMDP's solution: one :class:`PomdpSolution` per regime.

    ``cold``: no recent preamble; waiting costs ``c_probe`` and may bring one.
    ``hot``: within the follow-up window of a preamble; waiting buys a follow-up answer.
    """

    cold: PomdpSolution
    hot: PomdpSolution

    def for_regime(self, hot: bool) -> PomdpSolution:
        return self.hot if hot else self.cold


def solve_regime_pomdp(
    costs: Costs,
    preamble_sensor: SensorModel,
    followup_sensor: SensorModel,
    preamble_rate: tuple[float, float],
    followup_steps: float,
    transitions: TransitionModel | None = None,
    gamma: float = 0.95,
    n_grid: int = 201,
    p_depart: float = 0.0,
    tol: float = 1e-9,
    max_iter: int = 10_000,
) -> RegimeSolution:
    """Value iteration over (belief, regime); the regime is observed.

    What an answer is worth depends on when it is asked: a clip at or after a preamble
    shows intent, a cold clip mostly does not. So the robot is in one of two regimes:

    - cold: Probe pays ``c_probe`` (no call); a preamble fires with probability
      ``preamble_rate[s]`` (per step, for s = I, N), which is evidence in itself, buys the
      preamble's answer (``c_vlm``) and makes the regime hot;
    - hot: Probe pays ``c_probe + c_vlm`` for a follow-up answer; the window closes
      (back to cold) with probability ``1 / followup_steps`` per step.

    ``V_c(b) = max(U_A, U_L, -c_p + g [(1-h)(P(pre) (-c_v + sum_k P_pre(k) V_h(b_pre,k))
    + (1-P(pre)) V_c(b_no)) + h U_L(b~)])`` and
    ``V_h(b) = max(U_A, U_L, -c_p - c_v + g [(1-h) sum_k P_fu(k) ((1-e) V_h + e V_c)(b~_k)
    + h U_L(b~)])``, ``e = 1 / followup_steps``.
    """
    grid, pred = _belief_grid("solve_regime_pomdp", gamma, p_depart, n_grid, transitions)
    rho_i, rho_n = (float(r) for r in preamble_rate)
    if not (0.0 <= rho_i <= 1.0 and 0.0 <= rho_n <= 1.0):
        raise ConfigError(f"solve_regime_pomdp preamble_rate = {preamble_rate}; need [0, 1]")
    if followup_steps < 1.0:
        raise ConfigError(f"solve_regime_pomdp followup_steps = {followup_steps}; need >= 1")
    p_pre = pred * rho_i + (1.0 - pred) * rho_n
    with np.errstate(invalid="ignore", divide="ignore"):
        b_pre = np.where(p_pre > 0, pred * rho_i / np.where(p_pre > 0, p_pre, 1.0), pred)
        no = 1.0 - p_pre
        b_no = np.where(no > 0, pred * (1.0 - rho_i) / np.where(no > 0, no, 1.0), pred)
    pre_obs, pre_post = preamble_sensor.posteriors(b_pre)
    fu_obs, fu_post = followup_sensor.posteriors(pred)
    terminal = costs.utilities(grid)[:, :2]
    best_now = terminal.max(axis=1)
    departed = p_depart * costs.utilities(pred)[:, 1]
    end = 1.0 / followup_steps

    def backups(v_cold: FloatArray, v_hot: FloatArray) -> tuple[FloatArray, FloatArray]:
        after_pre = -costs.c_vlm + (pre_obs * np.interp(pre_post, grid, v_hot)).sum(axis=1)
        stay_cold = p_pre * after_pre + (1.0 - p_pre) * np.interp(b_no, grid, v_cold)
        v_next = (1.0 - end) * np.interp(fu_post, grid, v_hot) + end * np.interp(
            fu_post, grid, v_cold
        )
        stay_hot = (fu_obs * v_next).sum(axis=1)
        q_cold = -costs.c_probe + gamma * ((1.0 - p_depart) * stay_cold + departed)
        q_hot = -costs.c_probe - costs.c_vlm + gamma * ((1.0 - p_depart) * stay_hot + departed)
        return q_cold, q_hot

    v_cold, v_hot = best_now.copy(), best_now.copy()
    residual, iterations = float("inf"), 0
    for iterations in range(1, max_iter + 1):  # noqa: B007 (reported in the solution)
        q_cold, q_hot = backups(v_cold, v_hot)
        new_cold, new_hot = np.maximum(best_now, q_cold), np.maximum(best_now, q_hot)
        residual = float(max(np.abs(new_cold - v_cold).max(), np.abs(new_hot - v_hot).max()))
        v_cold, v_hot = new_cold, new_hot
        if residual < tol:
            break
    else:
        if gamma == 1.0:
            raise DecisionError(
                f"solve_regime_pomdp: no convergence in {max_iter} iterations with gamma = 1; "
                "use gamma < 1 or c_probe > 0"
            )
    q_cold, q_hot = backups(v_cold, v_hot)
    return RegimeSolution(
        cold=PomdpSolution(grid, v_cold, np.column_stack([terminal, q_cold]), iterations, residual),
        hot=PomdpSolution(grid, v_hot, np.column_stack([terminal, q_hot]), iterations, residual),
    )
