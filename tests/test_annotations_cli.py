import pandas as pd
import pytest

from readtheroom.cli.main import main
from readtheroom.evaluation.verdicts import VerdictStore
from readtheroom.formats.annotations import read_annotations, write_annotations
from test_review_fixture import build_run


def _rows(annotator, decisions, ep="e1", pid=1):
    return [
        {
            "episode_id": ep,
            "person_id": pid,
            "annotator": annotator,
            "t_start_s": 2.0 * i,
            "t_end_s": 2.0 * i + 2.0,
            "preamble": "none",
            "cue": "none",
            "signal": "none",
            "decision": d,
        }
        for i, d in enumerate(decisions)
    ]


def test_cli_kappa_hand_computed_one_file(tmp_path, capsys):
    # 10 shared intervals over two people. "decided" (not probe) per interval:
    # person 1: a = 0 0 1 1 1, b = 0 1 1 1 1; person 2: a = 0 0 0 1 1, b = 0 0 0 0 1
    # table: both yes 4, a-only 1, b-only 1, both no 4 -> po = 0.8;
    # a yes 5/10, b yes 5/10 -> pe = .5*.5 + .5*.5 = 0.5 -> kappa = 0.3/0.5 = 0.6
    rows = (
        _rows("ann1", ["probe", "probe", "approach", "approach", "approach"])
        + _rows("ann2", ["probe", "approach", "approach", "approach", "approach"])
        + _rows("ann1", ["probe", "probe", "probe", "leave", "leave"], pid=2)
        + _rows("ann2", ["probe", "probe", "probe", "probe", "leave"], pid=2)
    )
    path = tmp_path / "both.csv"
    write_annotations(path, pd.DataFrame(rows))
    assert main(["annotations", "kappa", str(path), "--first", "ann1", "--second", "ann2"]) == 0
    out = capsys.readouterr().out
    assert "decision timing: 0.600" in out
    assert "10 shared intervals, 2 people" in out
    assert "mean decision-timing gap:       2.00 s" in out


def test_cli_kappa_two_files_and_missing_annotator(tmp_path, capsys):
    a, b = tmp_path / "a.csv", tmp_path / "b.csv"
    write_annotations(a, pd.DataFrame(_rows("x", ["probe", "probe", "approach", "approach"])))
    write_annotations(b, pd.DataFrame(_rows("y", ["probe", "approach", "approach", "approach"])))
    assert main(["annotations", "kappa", str(a), str(b)]) == 0
    # po = 0.75, pe = .5*.25 + .5*.75 = 0.5 -> 0.5 (the case in test_agreement.py)
    assert "decision timing: 0.500" in capsys.readouterr().out
    assert main(["annotations", "kappa", str(a), "--first", "x", "--second", "zz"]) == 2
    err = capsys.readouterr().err
    assert (
        "no annotator 'zz'" in err and "a.csv" in err and err[-1] == "\n" and err.count("\n") == 1
    )


def test_cli_merge_earliest(tmp_path, capsys):
    src, out = tmp_path / "in.csv", tmp_path / "out.csv"
    rows = _rows("a", ["probe", "probe", "leave"]) + _rows("b", ["probe", "leave", "leave"])
    write_annotations(src, pd.DataFrame(rows))
    assert main(["annotations", "merge", str(src), "--out", str(out)]) == 0
    df = read_annotations(out)
    merged = df[df["annotator"] == "merged"]
    assert list(merged["decision"]) == ["probe", "leave", "leave"]
    assert set(df["annotator"]) == {"a", "b", "merged"}
    assert (
        main(["annotations", "merge", str(out), "--out", str(out), "--annotators", "a", "q"]) == 2
    )


def test_cli_template_and_export(tmp_path, capsys):
    root = build_run(tmp_path, with_clips=False)
    tpl = tmp_path / "tpl.csv"
    assert main(["annotations", "template", str(root), "--out", str(tpl)]) == 0
    df = read_annotations(tpl)
    ep1 = df[df["episode_id"] == "ep1"]
    # g1 triggered at 4 s, g2 at 2 s -> gaze-shift prefilled in [2,4) and [4,6)
    assert list(ep1.loc[ep1["preamble"] != "none", "t_start_s"]) == [2.0, 4.0]
    assert set(df["decision"]) == {"probe"}
    assert main(["annotations", "export", str(root), "--out", str(tmp_path / "x.csv")]) == 2
    store = VerdictStore(root)
    store.put_label(
        {"recording": "rec", "person_id": 2, "t_start_s": 0, "t_end_s": 2, "cue": "wave"}
    )
    assert main(["annotations", "export", str(root), "--out", str(tmp_path / "x.csv")]) == 0
    back = read_annotations(tmp_path / "x.csv")
    assert list(back["cue"]) == ["wave"] and list(back["episode_id"]) == ["rec"]


def test_label_validation(tmp_path):
    store = VerdictStore(tmp_path)
    from readtheroom.errors import EvaluationError

    with pytest.raises(EvaluationError, match="cue must be one of"):
        store.put_label(
            {"recording": "r", "person_id": 1, "t_start_s": 0, "t_end_s": 2, "cue": "dance"}
        )
