"""Calibrators (scikit-learn contract), ECE / Brier by hand, the reliability diagram."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from sklearn.base import clone

from readtheroom.decisions import (
    CALIBRATORS,
    brier_score,
    choose_calibrator,
    expected_calibration_error,
    reliability_diagram,
)
from readtheroom.decisions.calibration import logit
from readtheroom.errors import ConfigError, DecisionError, NotFittedError


def _overconfident(n: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Raw scores twice as confident (in log-odds) as the truth: true p = sigmoid(logit(raw)/2)."""
    rng = np.random.default_rng(seed)
    raw = rng.uniform(0.02, 0.98, n)
    p_true = 1 / (1 + np.exp(-logit(raw) / 2))
    return raw, (rng.uniform(size=n) < p_true).astype(int)


def test_ece_and_brier_by_hand() -> None:
    # p = [0.1, 0.15, 0.8, 0.9], y = [0, 1, 1, 1], 10 bins.
    # Bin 1 holds 0.1 and 0.15: mean p 0.125, rate 0.5, weight 2/4 -> 0.5 * 0.375 = 0.1875.
    # Bin 8: 0.8 vs 1 -> 0.25 * 0.2 = 0.05. Bin 9: 0.9 vs 1 -> 0.25 * 0.1 = 0.025. ECE = 0.2625.
    # Brier = (0.01 + 0.7225 + 0.04 + 0.01) / 4 = 0.195625.
    p, y = [0.1, 0.15, 0.8, 0.9], [0, 1, 1, 1]
    assert expected_calibration_error(p, y) == pytest.approx(0.2625)
    assert brier_score(p, y) == pytest.approx(0.195625)
    # p = 1.0 goes to the last bin, not an eleventh one.
    assert expected_calibration_error([1.0, 0.95], [1, 1]) == pytest.approx(0.025)
    with pytest.raises(DecisionError, match="labels"):
        brier_score([0.5], [2])
    with pytest.raises(DecisionError, match=r"\[0, 1\]"):
        expected_calibration_error([1.5], [1])


@pytest.mark.parametrize("name", CALIBRATORS.names())
def test_estimator_contract(name: str) -> None:
    raw, y = _overconfident(400, seed=1)
    est = CALIBRATORS.create(name)
    params = est.get_params()
    with pytest.raises(NotFittedError, match="not fitted"):
        est.predict_proba(raw)
    assert est.fit(raw, y) is est
    learned = [k for k in vars(est) if k not in params]
    assert learned and all(k.endswith("_") for k in learned)
    proba = est.predict_proba(raw[:, None])  # (n, 1) accepted as well as (n,)
    assert proba.shape == (400, 2) and np.allclose(proba.sum(axis=1), 1.0)
    assert set(np.unique(est.predict(raw))) <= {0, 1}
    # Monotone: a higher raw score never lowers the calibrated probability.
    grid = np.linspace(0, 1, 101)
    assert np.all(np.diff(est.calibrate(grid)) >= -1e-12)
    # clone gives an unfitted copy with the same parameters.
    twin = clone(est)
    assert twin.get_params() == params and not hasattr(twin, learned[0])


def test_a_run_s_decision_layer_imports_no_scikit_learn() -> None:
    # Every run builds the default model (identity calibrator) and loads fitted ones;
    # importing scikit-learn would cost it ~4 s CPU. Only fitting may import it.
    code = (
        "import sys\n"
        "from readtheroom.decisions import DecisionLayer, DecisionModel, TemperatureCalibrator\n"
        "DecisionLayer()\n"
        "cal = TemperatureCalibrator()\n"
        "cal.temperature_ = 2.0\n"
        "cal.classes_ = [0, 1]\n"
        "p = DecisionModel.from_dict(DecisionModel(calibrator=cal).to_dict()).calibrate(0.9)\n"
        "print(round(p, 3), [m for m in ('sklearn', 'scipy') if m in sys.modules])\n"
        "TemperatureCalibrator().fit([0.2, 0.9], [0, 1])\n"
        "print('scipy' in sys.modules)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.split("\n")[:2] == ["0.75 []", "True"]


@pytest.mark.parametrize("name", ["temperature", "platt", "isotonic"])
def test_calibration_improves_held_out_ece(name: str) -> None:
    raw, y = _overconfident(3000, seed=2)
    raw_te, y_te = _overconfident(3000, seed=3)
    cal = CALIBRATORS.create(name).fit(raw, y)
    before = expected_calibration_error(raw_te, y_te)
    after = expected_calibration_error(cal.calibrate(raw_te), y_te)
    assert before > 0.08  # the raw scores really are miscalibrated
    assert after < 0.04 and after < before / 2
    assert brier_score(cal.calibrate(raw_te), y_te) < brier_score(raw_te, y_te)


def test_temperature_recovers_the_true_temperature() -> None:
    raw, y = _overconfident(5000, seed=4)
    cal = CALIBRATORS.create("temperature").fit(raw, y)
    assert cal.temperature_ == pytest.approx(2.0, rel=0.15)


def test_choose_calibrator_uses_cross_validation() -> None:
    raw, y = _overconfident(600, seed=5)
    choice = choose_calibrator(raw, y)
    assert set(choice.cv_brier) == {"temperature", "platt", "isotonic"}
    assert choice.name == min(choice.cv_brier, key=choice.cv_brier.__getitem__)
    assert hasattr(choice.calibrator, "classes_")  # refitted on everything
    # Vote fractions (K = 5) as raw input: only six distinct values, still fine.
    votes = np.round(raw * 5) / 5
    assert choose_calibrator(votes, y).calibrator.calibrate([0.0, 1.0]).shape == (2,)


def test_choose_calibrator_folds_by_group() -> None:
    # 60 people, each seen in 5 clips with the same answer and label: random folds put a
    # person's copies on both sides, which flatters the flexible isotonic map; folds by
    # person do not.
    raw, y = _overconfident(60, seed=8)
    raw5, y5 = np.repeat(raw, 5), np.repeat(y, 5)
    person = np.repeat(np.arange(60), 5)
    leaky = choose_calibrator(raw5, y5, candidates=("isotonic",))
    fair = choose_calibrator(raw5, y5, candidates=("isotonic",), groups=person)
    assert leaky.cv_brier["isotonic"] < fair.cv_brier["isotonic"]
    with pytest.raises(ConfigError, match="groups"):
        choose_calibrator(raw5, y5, groups=person[:10])


def test_reliability_diagram_png(tmp_path: Path) -> None:
    raw, y = _overconfident(500, seed=6)
    cal = CALIBRATORS.create("platt").fit(raw, y)
    out = tmp_path / "reliability.png"
    reliability_diagram(out, {"raw": (raw, y), "platt": (cal.calibrate(raw), y)})
    data = out.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 5000
    assert not list(tmp_path.glob("*.tmp*"))  # written atomically, nothing left behind


@pytest.mark.parametrize("name", CALIBRATORS.names())
def test_decision_model_round_trip(name: str) -> None:
    import json

    from readtheroom.decisions import DecisionModel, SensorModel, TransitionModel
    from readtheroom.records import Action, TriggerKind

    raw, y = _overconfident(300, seed=7)
    model = DecisionModel(
        calibrator=CALIBRATORS.create(name).fit(raw, y),
        prior_interact=0.3,
        bridge_prior=0.4,
        sensor=SensorModel.fit(raw, y, n_bins=4),
        transitions=TransitionModel(),
        preamble_lr={TriggerKind.GAZE: 2.5},
        p_depart=0.2,
        kind_sensors={"preamble": SensorModel.symmetric(0.7), "followup": SensorModel.fit(raw, y)},
        preamble_rate=(0.3, 0.2),
        followup_s=6.0,
    )
    back = DecisionModel.from_dict(json.loads(json.dumps(model.to_dict())))
    assert back.preamble_rate == (0.3, 0.2) and back.followup_s == 6.0
    assert np.allclose(
        back.kind_sensors["followup"].likelihood, model.kind_sensors["followup"].likelihood
    )
    # A file written before the follow-up kind existed still loads, as a one-regime model.
    old = {k: v for k, v in model.to_dict().items() if k not in ("preamble_rate", "followup_s")}
    assert DecisionModel.from_dict(old).preamble_rate is None
    grid = np.linspace(0, 1, 41)
    assert np.allclose(back.calibrator.calibrate(grid), model.calibrator.calibrate(grid))
    assert np.allclose(back.sensor.likelihood, model.sensor.likelihood)
    assert back.transitions.rates(Action.APPROACH) == model.transitions.rates(Action.APPROACH)
    assert back.transitions.rates(None) == model.transitions.rates(None)
    assert back.preamble_lr == {TriggerKind.GAZE: 2.5} and back.p_depart == 0.2
    f = back.new_filter()
    assert f.p_interact == 0.3
    assert f.update(0.4, 0.0) == pytest.approx(0.3)  # q equal to the bridge prior: no evidence
    assert back.policy("pomdp").decide(0.5).action in set(Action)
    with pytest.raises(DecisionError, match="version"):
        DecisionModel.from_dict({**model.to_dict(), "version": 99})


def test_kind_calibration_is_re_expressed_under_the_bridge_prior() -> None:
    # A gaze clip's calibrator was fitted where 20 % of clips were Interact; the bridge
    # prior is 0.5. q = 0.5 under pi_k = 0.2 is LR = (0.5/0.2)/(0.5/0.8) = 4, which under
    # pi = 0.5 is 4/(4 + 1) = 0.8. A kind without its own calibrator uses the pooled one.
    from readtheroom.decisions import DecisionModel, IdentityCalibrator

    ident = IdentityCalibrator().fit([0.0, 1.0], [0, 1])
    m = DecisionModel(
        calibrator=ident,
        bridge_prior=0.5,
        kind_calibrators={"gaze": ident},
        kind_priors={"gaze": 0.2},
    )
    assert m.calibrate(0.5, "gaze") == pytest.approx(0.8)
    assert m.calibrate(0.5, "tick") == pytest.approx(0.5)
    assert m.calibrate(0.5) == pytest.approx(0.5)
