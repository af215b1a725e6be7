import pandas as pd
import pytest

from readtheroom.evaluation.agreement import cohen_kappa, decision_timing_kappa
from readtheroom.formats.merge import merge_earliest


def test_kappa_hand_computed():
    # 2x2 table: both yes 20, a-yes/b-no 5, a-no/b-yes 10, both no 15 (n=50)
    a = ["y"] * 20 + ["y"] * 5 + ["n"] * 10 + ["n"] * 15
    b = ["y"] * 20 + ["n"] * 5 + ["y"] * 10 + ["n"] * 15
    # po = 35/50 = 0.7; pe = (25*30 + 25*20)/2500 = 0.5; kappa = 0.4
    assert cohen_kappa(a, b) == pytest.approx(0.4)


def test_kappa_perfect_and_chance():
    assert cohen_kappa([1, 0, 1, 0], [1, 0, 1, 0]) == pytest.approx(1.0)
    assert cohen_kappa([1, 1, 0, 0], [1, 0, 1, 0]) == pytest.approx(0.0)


def _rows(annotator, decisions):
    return [
        {
            "episode_id": "e1",
            "person_id": 1,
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


def test_merge_takes_earlier_decision_timing():
    df = pd.DataFrame(
        _rows("a", ["probe", "probe", "approach", "approach"])
        + _rows("b", ["probe", "approach", "approach", "approach"])
    )
    merged = merge_earliest(df)
    assert list(merged["decision"]) == ["probe", "approach", "approach", "approach"]
    assert set(merged["annotator"]) == {"merged"}
    # one interval of four differs: po=0.75; a decided 2/4, b 3/4 -> pe = .5*.25+.5*.75=0.5
    assert decision_timing_kappa(df) == pytest.approx(0.5)
