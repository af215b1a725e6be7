"""Belief filter, transitions and the Bayes bridge against cases solved by hand."""

from __future__ import annotations

import math

import pytest

from readtheroom.decisions import BayesBridge, BeliefFilter, TransitionModel
from readtheroom.errors import ConfigError, DecisionError
from readtheroom.records import Action


def test_bridge_two_answers_by_hand() -> None:
    # pi = 0.5, b = 0.5, q = 0.8: LR = (0.8/0.5)/(0.2/0.5) = 4; b' = 0.5*4/(0.5*4 + 0.5) = 0.8.
    # Second q = 0.8 from b = 0.8: b'' = 0.8*4/(3.2 + 0.2) = 3.2/3.4 = 16/17.
    bridge = BayesBridge(0.5)
    b1 = bridge.update(0.5, 0.8)
    assert b1 == pytest.approx(0.8)
    assert bridge.update(b1, 0.8) == pytest.approx(16 / 17)


def test_bridge_divides_out_the_calibration_prior() -> None:
    # pi = 0.25, q = 0.5: LR = (0.5/0.25)/(0.5/0.75) = 3; from b = pi: 0.25*3/(0.75+0.75) = 0.5.
    # In general b = pi gives back q itself: the answer already contains the prior once.
    bridge = BayesBridge(0.25)
    assert bridge.likelihood_ratio(0.5) == pytest.approx(3.0)
    for q in (0.1, 0.5, 0.9):
        assert bridge.update(0.25, q) == pytest.approx(q)
    # q = pi carries no information: the belief stays where it was.
    assert bridge.update(0.7, 0.25) == pytest.approx(0.7)


def test_bridge_rejects_bad_inputs() -> None:
    with pytest.raises(ConfigError, match="prior_interact"):
        BayesBridge(1.0)
    with pytest.raises(DecisionError, match="q_interact"):
        BayesBridge(0.5).update(0.5, 1.5)


def test_transition_closed_form_by_hand() -> None:
    # lose = 0.1, gain = 0.3 per 2 s: p_inf = 0.3/0.4 = 0.75, lambda = 1 - 0.4 = 0.6.
    # From p = 0: one step (matrix): 0*0.9 + 1*0.3 = 0.3; two steps: 0.3*0.9 + 0.7*0.3 = 0.48;
    # half a step (1 s): 0.75 - 0.6**0.5 * 0.75 = 0.169052.
    tm = TransitionModel(step_s=2.0, lose={Action.PROBE: 0.1}, gain={Action.PROBE: 0.3})
    assert tm.predict(0.0, 2.0, Action.PROBE) == pytest.approx(0.3)
    assert tm.predict(0.0, 4.0, Action.PROBE) == pytest.approx(0.48)
    assert tm.predict(0.0, 1.0, Action.PROBE) == pytest.approx(0.75 * (1 - math.sqrt(0.6)))
    assert tm.predict(0.0, 1e6, Action.PROBE) == pytest.approx(0.75)
    # The matrix agrees with the closed form.
    assert (tm.matrix(Action.PROBE)[1, 0]) == pytest.approx(0.3)
    # Actions without rates leave the belief unchanged.
    assert tm.predict(0.4, 10.0, Action.LEAVE) == pytest.approx(0.4)
    with pytest.raises(DecisionError, match="backwards"):
        tm.predict(0.4, -1.0, Action.PROBE)


def test_transition_validation() -> None:
    with pytest.raises(ConfigError, match="lose \\+ gain"):
        TransitionModel(lose={Action.PROBE: 0.7}, gain={Action.PROBE: 0.5})


def test_filter_sequence_by_hand() -> None:
    # pi = 0.5, PROBE: lose 0.1, gain 0.3 per 2 s.
    # t=0: update q=0.8 -> 0.8 (first answer: nothing to predict).
    # t=2: predict under PROBE -> 0.8*0.9 + 0.2*0.3 = 0.78.
    # t=4: update q=0.2: predict 0.78*0.9 + 0.22*0.3 = 0.768; LR(0.2) = 0.25;
    #      0.768*0.25 / (0.192 + 0.232) = 0.192/0.424 = 0.452830.
    tm = TransitionModel(lose={Action.PROBE: 0.1}, gain={Action.PROBE: 0.3})
    f = BeliefFilter(prior_interact=0.5, transitions=tm)
    assert f.update(0.8, 0.0) == pytest.approx(0.8)
    assert f.predict(2.0, Action.PROBE) == pytest.approx(0.78)
    assert f.update(0.2, 4.0) == pytest.approx(0.192 / 0.424)
    assert f.n_updates == 2
    with pytest.raises(DecisionError, match="time went back"):
        f.update(0.5, 3.0)
    f.reset()
    assert f.p_interact == 0.5 and f.t_s is None and f.last_action is None


def test_static_filter_accumulates_evidence() -> None:
    # Static intent: three answers of 0.7 under pi = 0.5 multiply the odds by (7/3)^3.
    f = BeliefFilter(0.5, TransitionModel.static())
    for t in (0.0, 2.0, 4.0):
        f.update(0.7, t)
    odds = (7 / 3) ** 3
    assert f.p_interact == pytest.approx(odds / (1 + odds))


def test_fit_counts_switches_by_hand() -> None:
    # PROBE steps: I->I, I->N, N->N in the first sequence, N->I in the second:
    # lose = 1/2, gain = 1/2 (prior_count 0: raw frequencies). APPROACH unseen: default kept.
    seqs = [
        [(True, Action.PROBE), (True, Action.PROBE), (False, Action.PROBE), (False, Action.PROBE)],
        [(False, Action.PROBE), (True, Action.PROBE)],
    ]
    tm = TransitionModel.fit(seqs, prior_count=0.0)
    assert tm.rates(Action.PROBE) == pytest.approx((0.5, 0.5))
    assert tm.rates(Action.APPROACH) == TransitionModel().rates(Action.APPROACH)
    # With one pseudo-step of the default (0.03, 0.04): lose = (1 + 0.03)/(2 + 1).
    tm1 = TransitionModel.fit(seqs, prior_count=1.0)
    assert tm1.rates(Action.PROBE)[0] == pytest.approx(1.03 / 3)
