"""``eval decisions``: a run's per-person decisions scored against intents, by hand."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from readtheroom.cli.main import main
from readtheroom.evaluation.run_decisions import score_run_decisions
from readtheroom.formats import Dataset
from readtheroom.formats.manifest import EpisodeEntry, PersonEntry


def _row(t: float, track: int, action: str, event: str | None = None) -> dict[str, object]:
    return {"t_s": t, "track_id": track, "action": action, "event_id": event, "why": ""}


def _setup(tmp_path: Path) -> Path:
    people = (
        PersonEntry(1, "interact"),
        PersonEntry(2, "donot"),
        PersonEntry(3, "interact"),
        PersonEntry(4, "unaware", role="bystander"),
    )
    ds = tmp_path / "ds"
    Dataset(ds, (EpisodeEntry("e1", 1, "test", 20.0, {}, people),)).write()
    run = tmp_path / "run"
    (run / "e1").mkdir(parents=True)
    (run / "run.json").write_text(json.dumps({"dataset": str(ds)}))
    (run / "e1" / "events.jsonl").write_text("")
    rows = [
        _row(0.0, 1, "probe"), _row(0.0, 2, "probe"), _row(0.0, 3, "probe"),
        _row(0.0, 4, "probe"), _row(0.0, 9, "probe"),  # 9: nobody the dataset knows
        # 1 (interact): a probe answer at 2 s, Approach at 4 s, one more call at 6 s
        _row(2.0, 1, "probe", "a"), _row(4.0, 1, "approach", "b"), _row(6.0, 1, "leave", "c"),
        # 2 (donot): Approach at 3 s (an intrusion)
        _row(3.0, 2, "approach", "d"),
        # 3 (interact): Leave at 5 s, then Approach: the first decision counts (a miss)
        _row(5.0, 3, "leave", "e"), _row(7.0, 3, "approach", "f"),
        # 4 (unaware): never decided (a correct Leave, undecided)
        _row(8.0, 4, "probe", "g"),
    ]  # fmt: skip
    (run / "e1" / "decisions.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows))
    return run


def test_score_by_hand(tmp_path: Path) -> None:
    s = score_run_decisions(_setup(tmp_path))
    assert (s.people, s.interactants, s.approached) == (4, 2, 2)
    assert (s.intrusions, s.misses, s.errors, s.undecided) == (1, 1, 2, 1)
    assert s.accuracy == pytest.approx(0.5)
    # calls up to each decision: 1 -> 2 (a, b), 2 -> 1, 3 -> 1, 4 -> 1 (undecided: all)
    assert (s.vlm_calls, s.vlm_calls_total) == (5, 7)
    assert s.mean_time_to_decision_s == pytest.approx((4.0 + 3.0 + 5.0) / 3)


def test_cli(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    run = _setup(tmp_path)
    assert main(["eval", "decisions", str(run), "--out", str(tmp_path / "d.json")]) == 0
    assert "| 4 | 5 / 7 | 0.500 | 1 | 1 | 2 | 1 |" in capsys.readouterr().out
    assert json.loads((tmp_path / "d.json").read_text())[str(run)]["errors"] == 2


def test_run_without_a_dataset_is_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    run = tmp_path / "run"
    run.mkdir()
    (run / "events.jsonl").write_text("")
    assert main(["eval", "decisions", str(run)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "--dataset" in err
