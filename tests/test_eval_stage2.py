import json

import pytest

from readtheroom.cli.main import main
from readtheroom.evaluation.behaviours import claimed_behaviours
from readtheroom.evaluation.rundir import load_run
from readtheroom.evaluation.stage2 import GroundTruth, stage2_metrics
from readtheroom.evaluation.verdicts import Verdict, VerdictStore
from test_review_fixture import build_run


def _group(metrics, kind, strategy="self-consistency"):
    return next(g for g in metrics.groups if g["kind"] == kind and g["strategy"] == strategy)


def test_claimed_behaviours_and_negation():
    assert claimed_behaviours("She looks at the robot, then waves.") == {"look toward", "wave"}
    assert claimed_behaviours("He does not wave and never looks at the robot.") == set()
    assert claimed_behaviours("They turn away and keep eating.") == {
        "look away",
        "continue activity",
    }


def test_metrics_against_simulated_truth(tmp_path):
    run = load_run(build_run(tmp_path, with_clips=False))
    assert run.episodes == ("ep1", "ep2")
    m = stage2_metrics(run, None, GroundTruth.for_run(run))
    gaze, prox, total = _group(m, "gaze"), _group(m, "proxemic"), _group(m, "all")
    assert (gaze["calls"], gaze["intent_correct"], gaze["intent_judged"]) == (2, 2, 2)
    assert gaze["log_judged"] == 0  # the behaviour log: expert verdicts only
    assert (gaze["action_right"], gaze["action_ambiguous"], gaze["invented_total"]) == (1, 1, 2)
    assert gaze["events_with_invented"] == 1
    assert (prox["calls"], prox["intent_correct"], prox["action_right"]) == (2, 1, 1)
    assert (prox["deferred"], prox["deferred_appropriate"], prox["invented_total"]) == (1, 1, 0)
    assert total["action_accuracy"] == pytest.approx(0.5)
    assert total["action_accuracy_with_ambiguous"] == pytest.approx(0.75)
    assert total["sources"] == {"auto": 4}
    conf = m.confusion["self-consistency"]["action"]
    # truth rows approach, leave, probe; columns predicted
    assert conf["matrix"] == [[1, 0, 0], [1, 0, 0], [1, 0, 1]]
    assert "self-consistency" in str(m) and "2/2 (100%)" in str(m)


def test_expert_verdicts_take_precedence_and_exclusion(tmp_path):
    root = build_run(tmp_path, with_clips=False)
    store = VerdictStore(root)
    store.put(Verdict("ep2/p2", log_correct=True, action="right", invented=3))
    store.put(Verdict("ep1/g2", excluded=True))
    run = load_run(root)
    m = stage2_metrics(run, VerdictStore(root), GroundTruth.for_run(run))
    prox, gaze = _group(m, "proxemic"), _group(m, "gaze")
    assert (prox["intent_correct"], prox["action_right"], prox["invented_total"]) == (1, 2, 3)
    assert (prox["log_correct"], prox["log_judged"]) == (1, 1)  # the expert's verdict
    assert prox["sources"] == {"auto": 1, "expert": 1}
    assert (gaze["calls"], gaze["excluded"], gaze["action_right"]) == (1, 1, 1)


def test_verdicts_only_without_truth(tmp_path):
    root = build_run(tmp_path, with_clips=False)
    (root / "run.json").write_text("{}")
    store = VerdictStore(root)
    store.put(Verdict("ep1/g1", log_correct=False, action="wrong", invented=1))
    m = stage2_metrics(load_run(root), store, None)
    gaze = _group(m, "gaze")
    assert (gaze["calls"], gaze["log_judged"], gaze["log_correct"]) == (2, 1, 0)
    assert (gaze["action_judged"], gaze["invented_total"]) == (1, 1)
    assert m.truth_source == "expert verdicts"


def test_cli_eval_stage2_writes_json(tmp_path, capsys):
    root = build_run(tmp_path, with_clips=False)
    assert main(["eval", "stage2", str(root), "--no-report"]) == 0
    out = capsys.readouterr().out
    assert "proxemic" in out and "gaze" in out
    data = json.loads((root / "metrics_stage2.json").read_text())
    assert data["truth_source"] == "ground truth"
    assert len(data["events"]) == 4


def test_cli_eval_stage2_annotations_override_and_bad_run(tmp_path, capsys):
    root = build_run(tmp_path, with_clips=False)
    ann = tmp_path / "dataset" / "ep1" / "annotations.csv"
    out = tmp_path / "m.json"
    assert main(["eval", "stage2", str(root), "--annotations", str(ann), "--out", str(out)]) == 0
    data = json.loads(out.read_text())
    scored = {e["key"]: e for e in data["events"]}
    assert scored["ep1/g1"]["source"] == "auto"
    assert scored["ep2/p2"]["source"] == "none"  # ep2 has no rows in that file
    assert main(["eval", "stage2", str(tmp_path / "nope")]) == 2
    assert "run directory not found" in capsys.readouterr().err


def test_report_self_contained_and_linked(tmp_path):
    from readtheroom.evaluation.report import build_report, write_report

    root = build_run(tmp_path)
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots()
    ax.plot([0, 1], [0, 1])
    (root / "figures").mkdir()
    fig.savefig(root / "figures" / "stage1_roc.png")
    plt.close(fig)
    VerdictStore(root).put(Verdict("ep1/g1", log_correct=True, action="right", note="fine <b>"))
    run = load_run(root)
    path = write_report(run, stage2_metrics(run, VerdictStore(root), GroundTruth.for_run(run)))
    page = path.read_text()
    assert page.count("data:video/mp4;base64,") == 4
    assert page.count('class="card"') == 4
    assert "stage1_roc.png" in page and page.count("data:image/png;base64,") >= 2
    assert "fine &lt;b&gt;" in page and "fine <b>" not in page
    assert 'src="/' not in page and "http" not in page.split("<body>")[1]
    linked = build_report(run, max_embed_mb=0.0)
    assert "data:video/mp4" not in linked and 'src="ep1/clips/g1.mp4"' in linked


def test_report_of_stage1_only_run_and_default_truth(tmp_path):
    from readtheroom.evaluation.report import build_report

    root = build_run(tmp_path, with_clips=False)
    page = build_report(load_run(root))  # no metrics given: ground truth from run.json
    assert "Judged by: ground truth." in page and "2/2 (100%)" in page
    for ep in ("ep1", "ep2"):
        (root / ep / "calls.jsonl").unlink()
    (root / "stage1").mkdir()
    (root / "stage1" / "comparison.md").write_text("| detector | F1 |\n| gbt | 0.80 |\n")
    page = build_report(load_run(root))
    assert "No Stage II calls." in page and "| gbt | 0.80 |" in page


def test_cli_two_runs_one_table(tmp_path, capsys):
    a = build_run(tmp_path / "a", strategy="consistency", with_clips=False)
    b = build_run(tmp_path / "b", strategy="critique", with_clips=False)
    assert main(["eval", "stage2", str(a), str(b), "--no-report"]) == 2
    assert "need --out" in capsys.readouterr().err
    out = tmp_path / "both.json"
    assert main(["eval", "stage2", str(a), str(b), "--out", str(out), "--no-report"]) == 0
    data = json.loads(out.read_text())
    assert {(g["strategy"], g["kind"]) for g in data["groups"]} == {
        (s, k) for s in ("consistency", "critique") for k in ("gaze", "proxemic", "all")
    }
    assert len({e["key"] for e in data["events"]}) == 8
    assert set(data["confusion"]) == {"consistency", "critique"}


def test_behaviour_grounding_by_time_and_kind():
    from readtheroom.evaluation.behaviours import grounding

    log = (
        "Final log:\n - [00:01] looks at the robot\n - [00:04] waves at the camera\n"
        " - [00:02] does not wave\n"  # negated: not a described behaviour
    )
    spans = [("look toward", 10.0, 12.0), ("wave", 20.0, 22.0)]
    # clip starts at 10 s: the look (11 s) is grounded, the wave (14 s) is not (kind right,
    # time wrong); moved to start at 18 s, the wave (22 s, within 1 s) is and the look is not
    assert grounding(log, 10.0, spans) == (1, 2)
    assert grounding(log, 18.0, spans) == (1, 2)
    assert grounding(log, 40.0, spans) == (0, 2)
    assert grounding("no stamps, just prose: looks at the robot", 10.0, spans) == (0, 0)


def test_old_rows_count_failures_apart_from_deferrals(tmp_path):
    from readtheroom.evaluation.stage2 import _status

    assert _status({"deferred": True, "justification": "backend failed: HTTP 503"}) == "failed"
    assert _status({"deferred": True, "justification": "fallback: unreadable"}) == "failed"
    assert _status({"deferred": True, "justification": "deferred: u_SC = 0.4"}) == "deferred"
    assert _status({"status": "answered", "deferred": False}) == "answered"
