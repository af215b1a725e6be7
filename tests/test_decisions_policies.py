"""Costs, the threshold rule, value iteration and the gates, against hand-solved cases."""

from __future__ import annotations

import numpy as np
import pytest

from readtheroom.decisions import (
    GATES,
    POLICIES,
    Costs,
    Policy,
    SensorModel,
    TransitionModel,
    expected_value_of_information,
    solve_pomdp,
)
from readtheroom.decisions.pomdp import solve_regime_pomdp
from readtheroom.decisions.voi import FOLLOWUP, FOLLOWUP_S, TICK, Gate, clip_kind
from readtheroom.errors import ConfigError
from readtheroom.records import Action, Intent, PreambleEvent, ReasoningResult, TriggerKind

PERFECT = SensorModel(np.array([[0.0, 1.0], [1.0, 0.0]]), np.array([0.0, 0.5, 1.0]))
# Unit costs (r_hit = c_intrude = c_miss = 1): tau* = 1/3. The hand cases below use these.
UNIT = Costs(r_hit=1.0, c_intrude=1.0, c_miss=1.0, c_probe=0.05, c_vlm=0.02)
USELESS = SensorModel(np.array([[0.5, 0.5], [0.5, 0.5]]), np.array([0.0, 0.5, 1.0]))


def _region_edges(sol) -> list[tuple[Action, float, float]]:  # type: ignore[no-untyped-def]
    return [(a, round(lo, 4), round(hi, 4)) for a, lo, hi in sol.regions()]


def test_tau_and_utilities_by_hand() -> None:
    # r_hit=1, c_intrude=2, c_miss=1: tau* = 2 / (1 + 1 + 2) = 0.5.
    # At b = 0.5: U_A = 0.5*1 - 0.5*2 = -0.5, U_L = -0.5*1 = -0.5: the tie sits at tau*.
    c = Costs(r_hit=1.0, c_intrude=2.0, c_miss=1.0, c_probe=0.1)
    assert c.tau == pytest.approx(0.5)
    assert c.utilities(0.5) == pytest.approx([-0.5, -0.5, -0.1])
    with pytest.raises(ConfigError, match="c_probe"):
        Costs(c_probe=-1.0)


def test_threshold_policy_band_by_hand() -> None:
    # Same costs: Leave beats Probe iff -b > -0.1 (b < 0.1); Approach beats Probe iff
    # 3b - 2 > -0.1 (b > 0.6333). In between, Probe.
    pol = POLICIES.create(
        "threshold", costs=Costs(r_hit=1.0, c_intrude=2.0, c_miss=1.0, c_probe=0.1)
    )
    assert pol.decide(0.05).action is Action.LEAVE
    assert pol.decide(0.12).action is Action.PROBE
    assert pol.decide(0.62).action is Action.PROBE
    assert pol.decide(0.65).action is Action.APPROACH
    assert "tau*=0.50" in pol.decide(0.3).why


def test_pomdp_perfect_sensor_by_hand() -> None:
    # Perfect sensor, static intent, gamma = 1, c_probe = 0.1, c_vlm = 0, default rewards.
    # One probe reveals s: Q_probe(b) = -0.1 + b*V(1) + (1-b)*V(0) = -0.1 + b*1 + (1-b)*0.
    # Probe > Leave (-b) iff b > 0.05; Probe > Approach (2b - 1) iff b < 0.9.
    # So: Leave on [0, 0.05], Probe on (0.05, 0.9), Approach on [0.9, 1] (ties -> first action).
    sol = solve_pomdp(
        Costs(r_hit=1.0, c_intrude=1.0, c_miss=1.0, c_probe=0.1, c_vlm=0.0),
        PERFECT,
        TransitionModel.static(),
        gamma=1.0,
        n_grid=101,
    )
    assert _region_edges(sol) == [
        (Action.LEAVE, 0.0, 0.05),
        (Action.PROBE, 0.06, 0.89),
        (Action.APPROACH, 0.9, 1.0),
    ]
    assert sol.q_at(0.5)[2] == pytest.approx(0.4)


def test_pomdp_discount_by_hand() -> None:
    # As above with gamma = 0.5: Q_probe = -0.1 + 0.5*b.
    # Probe > Leave iff -0.1 + 0.5b > -b, b > 1/15 = 0.0667; Probe > Approach iff b < 0.6.
    # (Grid step 0.005: 1/15 falls between points; at 0.6 the tie goes to Approach.)
    sol = solve_pomdp(
        Costs(r_hit=1.0, c_intrude=1.0, c_miss=1.0, c_probe=0.1, c_vlm=0.0),
        PERFECT,
        TransitionModel.static(),
        gamma=0.5,
        n_grid=201,
    )
    (a0, _, hi0), (a1, lo1, _), (a2, lo2, _) = sol.regions()
    assert (a0, a1, a2) == (Action.LEAVE, Action.PROBE, Action.APPROACH)
    assert hi0 < 1 / 15 < lo1
    assert 0.6 - 1e-9 <= lo2 <= 0.6 + 0.005  # the exact tie at 0.6 may round either way
    assert sol.q_at(0.5)[2] == pytest.approx(-0.1 + 0.5 * 0.5)


def test_pomdp_departure_by_hand() -> None:
    # Perfect sensor, gamma = 1, c_probe = 0.1, and the person walks away with h = 0.5 per
    # step (a Leave outcome, -b). Q_probe = -0.1 + 0.5*(b*1 + (1-b)*0) + 0.5*(-b) = -0.1:
    # Probe wins only where both -b and 2b - 1 are below -0.1, on (0.1, 0.45); without
    # departures it was (0.05, 0.9): a leaving person makes waiting worth less.
    c = Costs(r_hit=1.0, c_intrude=1.0, c_miss=1.0, c_probe=0.1, c_vlm=0.0)
    sol = solve_pomdp(c, PERFECT, TransitionModel.static(), gamma=1.0, n_grid=201, p_depart=0.5)
    assert sol.q_at(0.3)[2] == pytest.approx(-0.1)
    (a0, _, hi0), (a1, lo1, hi1), (a2, lo2, _) = sol.regions()
    assert (a0, a1, a2) == (Action.LEAVE, Action.PROBE, Action.APPROACH)
    assert hi0 <= 0.1 < lo1
    assert 0.445 - 1e-9 <= hi1 <= 0.45 + 1e-9 and 0.45 - 1e-9 <= lo2 <= 0.455 + 1e-9  # tie at 0.45
    with pytest.raises(ConfigError, match="p_depart"):
        solve_pomdp(c, PERFECT, p_depart=1.5)


def test_pomdp_useless_sensor_is_the_threshold_rule() -> None:
    # An uninformative answer leaves b unchanged: Q_probe = -c + gamma*V(b) < V(b), so probing
    # never pays and the policy is Leave below tau* = 1/3, Approach above.
    sol = solve_pomdp(UNIT, USELESS, TransitionModel.static(), gamma=0.95, n_grid=301)
    (a0, _, hi0), (a1, lo1, _) = sol.regions()
    assert (a0, a1) == (Action.LEAVE, Action.APPROACH)
    assert hi0 < 1 / 3 <= lo1 + 1e-9


def test_pomdp_value_is_a_bellman_fixed_point() -> None:
    sensor = SensorModel.symmetric(0.8)
    sol = solve_pomdp(Costs(), sensor, TransitionModel(), gamma=0.95)
    assert sol.residual < 1e-9
    assert np.allclose(sol.values, sol.q_values.max(axis=1), atol=1e-8)
    # A better sensor never lowers the value of any belief.
    better = solve_pomdp(Costs(), SensorModel.symmetric(0.95), TransitionModel(), gamma=0.95)
    assert np.all(better.values >= sol.values - 1e-9)
    # Probing is worth more than acting for an undecided belief, not for a sure one.
    pol = POLICIES.create("pomdp", sensor=sensor)
    assert pol.decide(0.4).action is Action.PROBE
    assert pol.decide(0.99).action is Action.APPROACH
    assert pol.decide(0.01).action is Action.LEAVE


def _result(action: Action) -> ReasoningResult:
    return ReasoningResult(
        event_id="e1",
        strategy="self-consistency",
        analyses=(),
        analysis_intents=(),
        synthesis="",
        contradictions="",
        intent=Intent.INTERACT,
        uncertainty=0.0,
        action=action,
        justification="waved",
        deferred=False,
        p_interact=0.8,
    )


def test_prompt_policy_is_the_paper() -> None:
    pol = POLICIES.create("prompt")
    assert pol.decide(0.99).action is Action.PROBE  # no answer: the default
    assert pol.decide(0.01, _result(Action.APPROACH)) == (Action.APPROACH, "action prompt: waved")


@pytest.mark.parametrize("name", POLICIES.names())
def test_every_policy_meets_the_protocol(name: str) -> None:
    pol = POLICIES.create(name)
    assert isinstance(pol, Policy) and pol.name == name
    for p in (0.0, 0.5, 1.0):
        choice = pol.decide(p, None)
        assert choice.action in set(Action) and choice.why
    with pytest.raises(ConfigError, match="prompt, threshold"):
        POLICIES.create("nope")


def test_voi_by_hand() -> None:
    # Unit costs, 80 % symmetric sensor.
    # b = 0.5: now max(U_A=0, U_L=-0.5, probe -0.05) = 0. Answers: hi (P 0.5) -> 0.8, U_A 0.6;
    #   lo (P 0.5) -> 0.2, best is probe -0.05. After = 0.5*0.6 + 0.5*(-0.05) = 0.275.
    # b = 0.9: both posteriors (0.973, 0.692) keep Approach; U_A is linear, so the gain is 0.
    # b = 0.2: now -0.05 (probe). hi (P 0.32) -> 0.5, best 0; lo (P 0.68) -> 0.0588, best -0.05.
    #   After = -0.034, gain 0.016.
    s, c = SensorModel.symmetric(0.8), UNIT
    assert expected_value_of_information(0.5, c, s) == pytest.approx(0.275)
    assert expected_value_of_information(0.9, c, s) == pytest.approx(0.0, abs=1e-12)
    assert expected_value_of_information(0.2, c, s) == pytest.approx(0.016)


def _event(kind: TriggerKind) -> PreambleEvent:
    return PreambleEvent("e", 1, kind, 0.0, 2.0, 2.0, 0.9)


def test_gates_by_hand() -> None:
    s, c = SensorModel.symmetric(0.8), UNIT  # c_vlm = 0.02
    pre, voi, both = (GATES.create(n, costs=c, sensor=s) for n in ("preamble", "voi", "both"))
    gaze = _event(TriggerKind.GAZE)
    assert pre.should_call(0.9, gaze, 2.0) and not pre.should_call(0.5, None, 2.0)
    assert voi.should_call(0.5, None, 2.0)  # gain 0.275 > 0.02
    assert not voi.should_call(0.2, None, 2.0)  # gain 0.016 < 0.02
    assert not voi.should_call(0.9, gaze, 2.0)  # gain 0
    # both: no preamble, no call. A gaze shift (LR 3) moves 0.2 to 0.6/1.4 = 0.4286, where
    # hi (P 0.457) -> 0.75, U_A 0.5; lo (P 0.543) -> 0.158, probe -0.05; now -0.05:
    # gain = 0.457*0.5 - 0.543*0.05 + 0.05 = 0.2514 > 0.02, so the call is made.
    assert not both.should_call(0.5, None, 2.0)
    assert both.expected_gain(0.2, gaze) == pytest.approx(0.2514, abs=1e-3)
    assert both.should_call(0.2, gaze, 2.0)
    # A proxemic entry (LR 1) is no evidence: same as voi at 0.2.
    assert not both.should_call(0.2, _event(TriggerKind.PROXEMIC), 2.0)


@pytest.mark.parametrize("name", GATES.names())
def test_every_gate_meets_the_protocol(name: str) -> None:
    gate = GATES.create(name)
    assert isinstance(gate, Gate) and gate.name == name
    assert isinstance(gate.should_call(0.5, None, 0.0), bool)


def test_sensor_fit_and_bins() -> None:
    # Two bins, alpha = 0: Interact answers 0.9, 0.9, 0.2 -> P(hi | I) = 2/3; Not: 0.1 -> P(lo | N) = 1.
    s = SensorModel.fit([0.9, 0.9, 0.2, 0.1], [1, 1, 1, 0], n_bins=2, alpha=0.0)
    assert s.likelihood == pytest.approx(np.array([[1 / 3, 2 / 3], [1.0, 0.0]]))
    assert list(SensorModel.bin_of([0.0, 0.5, 1.0], s.edges)) == [0, 1, 1]
    with pytest.raises(ConfigError, match="distribution"):
        SensorModel(np.array([[0.5, 0.6], [0.5, 0.5]]), np.array([0, 0.5, 1.0]))


def test_clip_kind() -> None:
    gaze = _event(TriggerKind.GAZE)
    assert clip_kind(gaze, 10.0, 9.0) == "gaze"  # a preamble's clip is its own kind
    assert clip_kind(None, 10.0, 7.0) == FOLLOWUP  # 3 s after a preamble
    assert clip_kind(None, 10.0, 10.0 - FOLLOWUP_S) == FOLLOWUP  # the window is closed
    assert clip_kind(None, 10.0, 10.0 - FOLLOWUP_S - 0.1) == TICK
    assert clip_kind(None, 10.0, None) == TICK and clip_kind(None) == TICK
    assert clip_kind(None, 10.0, 12.0) == TICK  # a preamble after the clip says nothing


def test_gates_by_kind() -> None:
    # Sensors by kind: a cold tick is useless, a follow-up clip is the 80 % sensor.
    kinds = {TICK: USELESS, FOLLOWUP: SensorModel.symmetric(0.8)}
    voi = GATES.create("voi", costs=UNIT, sensor=USELESS, sensors=kinds)
    both = GATES.create("both", costs=UNIT, sensor=USELESS, sensors=kinds)
    # At b = 0.5 the 80 % sensor is worth 0.275 (test_voi_by_hand), the useless one 0.
    assert voi.should_call(0.5, None, 2.0, FOLLOWUP) and not voi.should_call(0.5, None, 2.0, TICK)
    assert voi.expected_gain(0.5, None, TICK) == 0.0
    # both: a follow-up clip is called on the same test as voi; a cold one never.
    assert both.expected_gain(0.5, None, FOLLOWUP) == pytest.approx(0.275)
    for b in (0.2, 0.5, 0.8):
        assert not both.should_call(b, None, 2.0, TICK)


def _regime(
    rate: tuple[float, float],
    pre: SensorModel,
    fu: SensorModel,
    steps: float = 1e9,
    costs: Costs | None = None,
):  # type: ignore[no-untyped-def]
    c = costs or Costs(r_hit=1.0, c_intrude=1.0, c_miss=1.0, c_probe=0.1, c_vlm=0.0)
    return solve_regime_pomdp(c, pre, fu, rate, steps, TransitionModel.static(), gamma=1.0)


def test_regime_pomdp_by_hand() -> None:
    # No preamble ever comes (rate 0): waiting in the cold costs c_probe and brings nothing,
    # so the cold policy is the threshold rule (Leave below tau* = 1/3, Approach above).
    # After a preamble (hot, the window never closing), a perfect follow-up sensor gives
    # the one-regime perfect-sensor case: Leave [0, 0.05], Probe (0.05, 0.9), Approach.
    sol = _regime((0.0, 0.0), USELESS, PERFECT, costs=UNIT)
    (a0, _, hi0), (a1, lo1, _) = sol.cold.regions()
    assert (a0, a1) == (Action.LEAVE, Action.APPROACH) and hi0 < 1 / 3 <= lo1 + 1e-9
    sol = _regime((0.0, 0.0), USELESS, PERFECT)
    hot = solve_pomdp(
        Costs(r_hit=1.0, c_intrude=1.0, c_miss=1.0, c_probe=0.1, c_vlm=0.0),
        PERFECT,
        TransitionModel.static(),
        gamma=1.0,
        n_grid=201,
    )
    assert np.allclose(sol.hot.values, hot.values, atol=1e-9)
    # A preamble that fires for interactants only (rates 1 and 0) is itself a perfect
    # sensor, even with useless answers: one cold step reveals s, so
    # Q_probe(b) = -0.1 + b * V_hot(1) + (1 - b) * V_cold(0) = -0.1 + b.
    sol = _regime((1.0, 0.0), USELESS, USELESS)
    assert sol.cold.q_at(0.5)[2] == pytest.approx(0.4)
    assert sol.cold.action_at(0.5) is Action.PROBE and sol.cold.action_at(0.95) is Action.APPROACH
    # A preamble that fires for everyone is no evidence; it buys the preamble's answer,
    # here perfect: the same -0.1 + b.
    sol = _regime((1.0, 1.0), PERFECT, USELESS)
    assert sol.cold.q_at(0.3)[2] == pytest.approx(0.2)


def test_regime_pomdp_window_closing_and_fixed_point() -> None:
    fu, pre = SensorModel.symmetric(0.85), SensorModel.symmetric(0.7)
    c = Costs()
    long = solve_regime_pomdp(c, pre, fu, (0.3, 0.2), 1e9, TransitionModel(), gamma=0.95)
    short = solve_regime_pomdp(c, pre, fu, (0.3, 0.2), 1.0, TransitionModel(), gamma=0.95)
    for sol in (long, short):
        assert sol.hot.residual < 1e-9
        assert np.allclose(sol.hot.values, sol.hot.q_values.max(axis=1), atol=1e-8)
        assert np.allclose(sol.cold.values, sol.cold.q_values.max(axis=1), atol=1e-8)
        assert np.all(sol.hot.values >= sol.cold.values - 1e-9)  # answers on tap are worth more
    # A window that stays open longer is never worth less.
    assert np.all(long.hot.values >= short.hot.values - 1e-9)
    with pytest.raises(ConfigError, match="followup_steps"):
        solve_regime_pomdp(c, pre, fu, (0.3, 0.2), 0.5)
    with pytest.raises(ConfigError, match="preamble_rate"):
        solve_regime_pomdp(c, pre, fu, (1.3, 0.2), 4.0)


def test_pomdp_policy_uses_the_regime() -> None:
    # No preambles in the cold and a perfect follow-up sensor: at b = 0.5 (unit costs,
    # tau* = 1/3) the cold policy approaches, while after a preamble probing is worth more:
    # -0.07 + b = 0.43 > U_A = 0.
    pol = POLICIES.create(
        "pomdp",
        costs=UNIT,
        transitions=TransitionModel.static(),
        sensors={"preamble": USELESS, FOLLOWUP: PERFECT},
        preamble_rate=(0.0, 0.0),
    )
    assert pol.decide(0.5).action is Action.APPROACH
    choice = pol.decide(0.5, after_preamble=True)
    assert choice.action is Action.PROBE and "after a preamble" in choice.why


def test_voi_horizon_by_hand() -> None:
    # Unit costs, 80 % sensor, b = 0.9: one answer cannot change Approach (0.973 or 0.692,
    # both above 0.475), and U_A is linear, so the one-step gain is 0. Two can: after a
    # "no" (P 0.26) at 0.692 a second answer is worth buying,
    # -0.02 + 0.6152 * U_A(0.9) + 0.3848 * U_P(0.36) = 0.45292 > U_A(0.692) = 0.384, so
    # gain_2 = 0.74 * 0.946 + 0.26 * 0.45292 - 0.8 = 0.0178.
    s = SensorModel.symmetric(0.8)
    assert expected_value_of_information(0.9, UNIT, s, horizon=1) == pytest.approx(0.0, abs=1e-12)
    assert expected_value_of_information(0.9, UNIT, s, horizon=2) == pytest.approx(0.0178)
    gains = [
        expected_value_of_information(b, UNIT, s, horizon=h) for h in (1, 2, 3) for b in (0.2, 0.9)
    ]
    assert gains[0] <= gains[2] <= gains[4] and gains[1] <= gains[3] <= gains[5]
    voi = GATES.create("voi", costs=UNIT, sensor=s, horizon=2)
    assert voi.should_call(0.9, None, 2.0) is False  # 0.0178 < c_vlm = 0.02
    with pytest.raises(ConfigError, match="horizon"):
        GATES.create("voi", horizon=0)


def test_evidence_weight_tempers_the_update() -> None:
    from readtheroom.decisions.belief import BayesBridge

    # q = 0.8 under pi = 0.5 is LR 4; with w = 0.5 it counts as LR 2: 0.5 -> 2/3.
    assert BayesBridge(0.5, evidence_weight=0.5).update(0.5, 0.8) == pytest.approx(2 / 3)
    assert BayesBridge(0.5).update(0.5, 0.8) == pytest.approx(0.8)
    # The sensor's what-if posteriors temper the same way; its predictive does not change.
    p_obs, post = SensorModel.symmetric(0.8).tempered(0.5).posteriors(np.array([0.5]))
    assert p_obs[0] == pytest.approx([0.5, 0.5]) and post[0] == pytest.approx([1 / 3, 2 / 3])
    with pytest.raises(ConfigError, match="evidence_weight"):
        BayesBridge(0.5, evidence_weight=1.5)
