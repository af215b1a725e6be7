"""The policy x gate replay and its scoring, on two people worked through by hand."""

from __future__ import annotations

import contextlib
import io
import json
from dataclasses import replace
from pathlib import Path

import pytest

from readtheroom.decisions import (
    Costs,
    DecisionModel,
    IdentityCalibrator,
    SensorModel,
    TransitionModel,
)
from readtheroom.decisions.voi import FOLLOWUP, TICK
from readtheroom.evaluation.policies import (
    Fitted,
    PersonStream,
    Tick,
    calibration_report,
    evaluate_streams,
    fit_on_train,
    format_table,
    preamble_ratios,
    write_outputs,
)
from readtheroom.records import Action, Intent, PreambleEvent, ReasoningResult, TriggerKind


def _answer(p: float, action: Action) -> ReasoningResult:
    return ReasoningResult(
        event_id="e",
        strategy="self-consistency",
        analyses=(),
        analysis_intents=(),
        synthesis="",
        contradictions="",
        intent=Intent.INCONCLUSIVE,
        uncertainty=0.0,
        action=action,
        justification=str(action),
        deferred=False,
        p_interact=p,
    )


def _pre(kind: TriggerKind, t_s: float) -> PreambleEvent:
    return PreambleEvent(f"e{t_s}", 1, kind, t_s - 2.0, t_s, t_s, 0.9)


# A wants to interact: no cue at 2 s (answer 0.8, VLM says Probe), a gaze shift at 4 s
# whose clip ends at 6 s (answer 1.0, VLM says Approach).
A = PersonStream(
    "ep",
    1,
    True,
    0.0,
    (
        Tick(2.0, None, _answer(0.8, Action.PROBE), 2.0),
        Tick(4.0, _pre(TriggerKind.GAZE, 4.0), _answer(1.0, Action.APPROACH), 6.0),
    ),
)
# B does not: a proxemic entry at 2 s (answer 0.4 but the action prompt says Approach),
# nothing at 4 s (answer 0.2, Leave).
B = PersonStream(
    "ep",
    2,
    False,
    0.0,
    (
        Tick(2.0, _pre(TriggerKind.PROXEMIC, 2.0), _answer(0.4, Action.APPROACH), 2.0),
        Tick(4.0, None, _answer(0.2, Action.LEAVE), 4.0),
    ),
)

UNIT = Costs(r_hit=1.0, c_intrude=1.0, c_miss=1.0, c_probe=0.05, c_vlm=0.02)
FITTED = Fitted(
    DecisionModel(
        calibrator=IdentityCalibrator().fit([0.0, 1.0], [0, 1]),
        prior_interact=0.5,
        bridge_prior=0.5,
        sensor=SensorModel.symmetric(0.8),
        transitions=TransitionModel.static(),
        preamble_lr={TriggerKind.GAZE: 3.0, TriggerKind.PROXEMIC: 1.0},
    )
)


def test_replay_by_hand() -> None:
    # prompt/preamble (the paper): A probes at 2 s (no preamble, no call), calls at 4 s and
    #   approaches when the clip ends at 6 s. B: call at 2 s, the prompt says Approach: an
    #   intrusion. Calls 2, accuracy 1/2, mean time (6 + 2) / 2 = 4 s.
    # threshold/voi (unit costs, 80 % sensor): A at 2 s: EVOI(0.5) = 0.275 > 0.02, call,
    #   b = 0.8, U_A = 0.6 -> Approach at 2 s. B at 2 s: call, b = 0.4 -> U = (-0.2, -0.4,
    #   -0.05): Probe. At 4 s: EVOI(0.4) = 0.44*0.4545 - 0.56*0.05 + 0.05 = 0.222 > 0.02,
    #   call, q = 0.2 -> b = 0.1/0.7 = 0.143: still Probe (U_L = -0.143 < -0.05); the
    #   person leaves undecided -> Leave at 4 s, correct. Calls 3, accuracy 1, time 3 s.
    rows = evaluate_streams(
        [A, B], FITTED, UNIT, policies=("threshold", "prompt"), gates=("voi", "preamble")
    )
    assert (rows[0].policy, rows[0].gate) == ("prompt", "preamble")  # the paper first
    paper = rows[0]
    assert (paper.vlm_calls, paper.accuracy, paper.intrusions, paper.misses) == (2, 0.5, 1, 0)
    assert paper.mean_time_to_decision_s == pytest.approx(4.0)
    tv = next(r for r in rows if (r.policy, r.gate) == ("threshold", "voi"))
    assert (tv.vlm_calls, tv.accuracy, tv.intrusions, tv.misses, tv.undecided) == (3, 1.0, 0, 0, 1)
    assert tv.mean_time_to_decision_s == pytest.approx(3.0)
    assert len(rows) == 4
    # both: at preambles and on follow-up clips. A at 4 s: gaze LR 3 from 0.5 -> 0.75,
    # EVOI > 0.02: call. B at 2 s: its proxemic entry; at 4 s: a follow-up clip (within
    # 8 s of the entry, as the engine's decision layer classes it): a third call.
    both = evaluate_streams([A, B], FITTED, UNIT, policies=("threshold",), gates=("both",))[0]
    assert both.vlm_calls == paper.vlm_calls + 1


def test_follow_up_clips_are_where_the_gates_spend() -> None:
    # C wants to interact: a cold tick at 2 s, a gaze shift at 4 s whose answer is weak
    # (0.45), a follow-up clip at 6 s whose answer is strong (0.9). Sensors by kind: a cold
    # tick is useless, gaze and follow-up clips the 80 % sensor; prior 0.3.
    # threshold/both (unit costs): 2 s: cold, no call; b = 0.3 -> Probe. 4 s: gaze LR 3
    #   moves 0.3 to 0.5625, EVOI 0.214 > 0.02: call; b = 0.135 / 0.52 = 0.26 -> Probe
    #   (U_A -0.48, U_L -0.26). 6 s: follow-up, EVOI(0.26) = 0.077: call;
    #   b = 0.2336 / 0.3076 = 0.76 -> Approach. Two calls, a hit.
    # threshold/voi: the same calls (the cold tick is worth nothing under its sensor).
    # threshold/preamble: one call at 4 s, Probe, and C is left undecided: a miss.
    c = PersonStream(
        "ep",
        3,
        True,
        0.0,
        (
            Tick(2.0, None, _answer(0.9, Action.APPROACH), 2.0, TICK),
            Tick(4.0, _pre(TriggerKind.GAZE, 4.0), _answer(0.45, Action.PROBE), 4.0, "gaze"),
            Tick(6.0, None, _answer(0.9, Action.APPROACH), 6.0, FOLLOWUP),
        ),
    )
    s80, useless = SensorModel.symmetric(0.8), SensorModel.symmetric(0.5)
    fitted = Fitted(
        replace(
            FITTED.model,
            kind_sensors={TICK: useless, "gaze": s80, FOLLOWUP: s80},
            sensor=useless,
            prior_interact=0.3,
        )
    )
    rows = evaluate_streams([c], fitted, UNIT, policies=("threshold",))
    by = {r.gate: r for r in rows}
    assert (by["both"].vlm_calls, by["both"].misses, by["both"].approached) == (2, 0, 1)
    assert by["both"].mean_time_to_decision_s == pytest.approx(6.0)
    assert (by["voi"].vlm_calls, by["voi"].misses) == (2, 0)
    assert (by["preamble"].vlm_calls, by["preamble"].misses, by["preamble"].undecided) == (1, 1, 1)


def test_a_stream_survives_the_json_an_episode_task_returns() -> None:
    from readtheroom.decisions.streams import ClipAnswer
    from readtheroom.evaluation.stream_tasks import stream_from_dict, stream_to_dict

    gaze = replace(_pre(TriggerKind.GAZE, 4.0), distance_m=1.1)  # NaN would equal nothing
    full = PersonStream(
        "ep",
        1,
        True,
        0.5,
        (
            Tick(2.0, None, None, 2.0),
            Tick(4.0, gaze, _answer(1.0, Action.APPROACH), 6.0, "gaze"),
        ),
        t_annotated_s=5.5,
        day=2,
        frames=((0.5, 3.5), (0.5 + 1 / 15, 3.25)),
        preambles=(gaze,),
        answers={
            "e4.0": ClipAnswer(_answer(1.0, Action.APPROACH), 6.0),
            "t2": ClipAnswer(None, 2.0),
        },
        n_frames=90,
        fps=30.0,
    )
    assert stream_from_dict(json.loads(json.dumps(stream_to_dict(full)))) == full


def test_an_interactant_never_approached_is_a_miss() -> None:
    quiet = PersonStream("ep", 3, True, 0.0, (Tick(2.0, None, _answer(0.9, Action.APPROACH), 2.0),))
    row = evaluate_streams([quiet], FITTED, UNIT, policies=("prompt",), gates=("preamble",))[0]
    assert (row.misses, row.undecided, row.vlm_calls, row.accuracy) == (1, 1, 0, 0.0)


def test_fit_and_outputs(tmp_path: Path) -> None:
    train = [A, B] * 10
    fitted = fit_on_train(train, calibrate=True)
    assert 0 < fitted.model.prior_interact < 1 and fitted.calibration["calibrator"] in {
        "temperature",
        "platt",
        "isotonic",
    }
    # Gaze fires in 1 of A's 2 ticks and never for B: LR = ((10+1)/(20+2)) / (1/(20+2)) = 11.
    assert preamble_ratios(train)[TriggerKind.GAZE] == pytest.approx(11.0)
    rows = evaluate_streams([A, B], fitted, UNIT)
    report = calibration_report(fitted, [A, B], tmp_path)
    assert report["test_clips"] == 4 and "ece_calibrated" in report
    # one recording (no day): the floor, but no day to hold out
    with_train = calibration_report(fitted, [A, B], train=train)
    assert with_train["ece_floor_at_test_size"]["people"] == 2
    assert "leave_one_day_out" not in with_train
    # The belief's log loss by evidence weight is reported, and the model keeps w = 1.
    losses = fitted.calibration["belief_log_loss_by_evidence_weight"]
    assert set(losses) == {"0.2", "0.3", "0.4", "0.5", "0.6", "0.7", "0.8", "0.9", "1"}
    assert fitted.model.evidence_weight == 1.0
    assert losses[f"{fitted.calibration['evidence_weight_by_log_loss']:g}"] == min(losses.values())
    write_outputs(tmp_path, rows, report, {"test_people": 2})
    table = json.loads((tmp_path / "policies.json").read_text())
    assert len(table) == 9 and table[0]["policy"] == "prompt" and table[0]["gate"] == "preamble"
    assert set(table[0]) >= {
        "policy",
        "gate",
        "vlm_calls",
        "accuracy",
        "intrusions",
        "misses",
        "mean_time_to_decision_s",
    }
    for png in ("policies.png", "reliability.png"):
        assert (tmp_path / png).read_bytes()[:4] == b"\x89PNG"
    assert format_table(rows).count("\n") == 10


@pytest.fixture(scope="module")
def tiny_dataset(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    """A small simulated deployment (keypoints only) and a Stage I model fitted on it."""
    from readtheroom.sim import simulate
    from readtheroom.stage1 import GazeShiftDetector, build_training_set

    root = tmp_path_factory.mktemp("policies_sim")
    # 30 episodes: calibration is judged on the test days' clips, which 10 episodes
    # leave too few of for an ECE to mean anything
    ds = simulate(root / "sim", keypoints_only=True, seed=1, episodes=30, days=5)
    ts = build_training_set(ds)
    model = root / "gaze.skops"
    GazeShiftDetector(max_iter=30).fit(ts.X, ts.y).save(model)
    return root / "sim", model


@pytest.fixture(scope="module")
def policies_run(
    tiny_dataset: tuple[Path, Path], tmp_path_factory: pytest.TempPathFactory
) -> tuple[int, str, Path]:
    """`eval policies` on the tiny dataset, run once for the tests below (the slowest
    command of the suite): its exit code, its stdout and its output folder."""
    from readtheroom.cli.main import main

    sim, model = tiny_dataset
    out = tmp_path_factory.mktemp("policies_eval") / "eval"
    printed = io.StringIO()
    with contextlib.redirect_stdout(printed):
        code = main(["eval", "policies", str(sim), "--detector", str(model), "--out", str(out)])
    return code, printed.getvalue(), out


@pytest.mark.slow
def test_eval_policies_cli_end_to_end(policies_run: tuple[int, str, Path]) -> None:
    code, printed, out = policies_run
    assert code == 0
    assert "| prompt | preamble |" in printed.splitlines()[2]  # the paper's row first
    rows = json.loads((out / "policies.json").read_text())
    assert (rows[0]["policy"], rows[0]["gate"]) == ("prompt", "preamble") and len(rows) == 9
    n = rows[0]["people"]
    for r in rows:
        assert r["people"] == n and 0.0 <= r["accuracy"] <= 1.0
        assert r["intrusions"] + r["misses"] == round(n * (1 - r["accuracy"]))
    cal = json.loads((out / "calibration.json").read_text())
    assert cal["test_clips"] > 0 and cal["ece_calibrated"] < cal["ece_raw"]
    floor = cal["ece_floor_at_test_size"]
    assert floor["people"] == cal["test_people"] and floor["p05"] <= floor["median"] <= floor["p95"]
    held = cal["leave_one_day_out"]  # every clip of every day, each calibrated without its day
    assert held["days"] == 5 and held["clips"] > cal["test_clips"]
    assert held["ece_calibrated"] < held["ece_raw"] and sum(held["calibrators"].values()) == 5
    assert "every day held out in turn" in printed
    for png in ("policies.png", "reliability.png"):
        assert (out / png).read_bytes()[:4] == b"\x89PNG"


def test_eval_policies_cli_bad_model(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from readtheroom.cli.main import main
    from readtheroom.formats import Dataset
    from readtheroom.formats.manifest import EpisodeEntry

    Dataset(
        tmp_path, (EpisodeEntry("e1", 1, "train", 1.0, {}), EpisodeEntry("e2", 5, "test", 1.0, {}))
    ).write()
    code = main(
        [
            "eval",
            "policies",
            str(tmp_path),
            "--detector",
            str(tmp_path / "none.skops"),
            "--out",
            str(tmp_path / "o"),
        ]
    )
    err = capsys.readouterr().err
    assert code == 2 and "none.skops" in err and len(err.strip().splitlines()) == 1


@pytest.mark.slow
def test_train_decisions_writes_what_eval_policies_fits(
    tiny_dataset: tuple[Path, Path], policies_run: tuple[int, str, Path], tmp_path: Path
) -> None:
    """`train decisions` fits the production model on the train split, as `eval policies`
    does before it replays the test split: the same decision_model.json."""
    from readtheroom.cli.main import main
    from readtheroom.decisions import DecisionModel

    sim, model = tiny_dataset
    out = tmp_path / "decision_model.json"
    args = ["train", "decisions", str(sim), "--detector", str(model), "--out", str(out)]
    assert main(args) == 0
    fitted = DecisionModel.from_dict(json.loads(out.read_text()))
    assert fitted.kind_sensors and 0.0 < fitted.prior_interact < 1.0
    code, _, evald = policies_run
    assert code == 0
    assert json.loads(out.read_text()) == json.loads((evald / "decision_model.json").read_text())


def test_train_decisions_needs_a_detector(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from readtheroom.cli.main import main

    code = main(["train", "decisions", str(tmp_path), "--out", str(tmp_path / "m.json")])
    err = capsys.readouterr().err
    assert code == 2 and "--detector" in err and len(err.strip().splitlines()) == 1
