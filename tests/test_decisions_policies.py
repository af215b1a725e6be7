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
from readtheroom.decisions.voi import Gate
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
