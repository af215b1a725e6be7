"""`readtheroom train`, `detect` and `eval stage1` on a small simulated dataset."""

from __future__ import annotations

import json
from pathlib import Path

import pandas as pd
import pytest

from readtheroom.atomic import read_jsonl
from readtheroom.cli.main import main
from readtheroom.errors import FormatError
from readtheroom.formats import read_dataset, read_keypoints
from readtheroom.stage1 import GazeShiftDetector, build_training_set

METRIC_KEYS = {
    "episodes",
    "ground_truth_interactants",
    "gate",
    "distance_only",
    "every_2s",
    "classifier",
}
METHOD_KEYS = {"calls", "candidates", "true_candidates", "main_selected", "correct_timing"}


@pytest.fixture(scope="module")
def dataset(tmp_path_factory: pytest.TempPathFactory) -> Path:
    from readtheroom.sim import simulate

    root = tmp_path_factory.mktemp("sim1")
    simulate(root, days=5, episodes=24, seed=1, keypoints_only=True, jobs=1)
    return root


@pytest.fixture(scope="module")
def model(dataset: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("model") / "m.skops"
    assert main(["train", str(dataset), "--out", str(out), "--grid", "tiny", "--folds", "2"]) == 0
    return out


def test_train_writes_model_and_metrics(model: Path, capsys: pytest.CaptureFixture[str]) -> None:
    metrics = json.loads(model.with_name("m.metrics.json").read_text())
    for k in ("val_f1", "test_f1", "test_accuracy", "test_auc", "confusion_matrix"):
        assert k in metrics
    assert metrics["train_days"] == [2, 3, 4] and metrics["test_days"] == [1, 5]
    det = GazeShiftDetector.load(model)
    assert det.metadata_["val_f1"] == metrics["val_f1"]
    (tn, fp), (fn, tp) = metrics["confusion_matrix"]
    assert tn + fp + fn + tp == metrics["n_test"]


def test_train_on_two_datasets_records_both(
    dataset: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from readtheroom.sim import simulate

    other = simulate(tmp_path / "sim2", days=5, episodes=12, seed=2, keypoints_only=True)
    out = tmp_path / "two.skops"
    argv = ["train", str(dataset), str(other.root), "--out", str(out), "--grid", "tiny"]
    assert main([*argv, "--folds", "2"]) == 0
    printed = capsys.readouterr().out
    det = GazeShiftDetector.load(out)
    sources = det.metadata_["trained_on"]
    assert [s["path"] for s in sources] == [str(dataset), str(other.root)]
    assert all(s["days"] == [2, 3, 4] and s["test_days"] == [1, 5] for s in sources)
    metrics = json.loads(out.with_name("two.metrics.json").read_text())
    assert metrics["n_train"] == sum(s["windows"] for s in sources)
    # one line says what the detector was trained on, in train and in detect
    line = det.describe()
    assert str(dataset) in line and str(other.root) in line and line in printed
    ep = read_dataset(dataset).split("test")[0]
    kp = read_dataset(dataset).path(ep, "keypoints")
    ev = tmp_path / "ev.jsonl"
    assert (
        main(["detect", str(kp), "--model", str(out), "--keypoints", str(kp), "--out", str(ev)])
        == 0
    )
    assert f"detector: {line}" in capsys.readouterr().out


def test_training_set_balancing(dataset: Path) -> None:
    ts = build_training_set(dataset, days=[2, 3, 4])
    assert set(ts.rows["day"]) <= {2, 3, 4}
    pos = ts.rows[ts.rows["label"] == 1]
    neg = ts.rows[ts.rows["label"] == 0]
    assert len(pos) > 5 and len(neg) <= len(pos) + ts.skipped
    # every negative is the 2 s just before a positive of the same person
    keyed = {(r.episode_id, r.person_id, r.t_start_s) for r in pos.itertuples()}
    assert all((r.episode_id, r.person_id, r.t_end_s) in keyed for r in neg.itertuples())
    more = build_training_set(dataset, days=[2, 3, 4], extra_negatives=2)
    assert (more.y == 0).sum() > (ts.y == 0).sum()


def test_detect_with_keypoints(dataset: Path, model: Path, tmp_path: Path) -> None:
    ds = read_dataset(dataset)
    ep = ds.split("test")[0]
    out = tmp_path / "events.jsonl"
    kp = ds.path(ep, "keypoints")
    assert (
        main(
            ["detect", str(kp), "--detector", str(model), "--keypoints", str(kp), "--out", str(out)]
        )
        == 0
    )
    rows = read_jsonl(out)
    tracks = set(read_keypoints(kp)["track_id"])
    assert all(r["track_id"] in tracks and r["kind"] in ("gaze", "proxemic") for r in rows)


def test_eval_stage1(dataset: Path, model: Path, tmp_path: Path) -> None:
    out = tmp_path / "ev"
    assert main(["eval", "stage1", str(dataset), "--detector", str(model), "--out", str(out)]) == 0
    m = json.loads((out / "metrics.json").read_text())
    assert set(m) == METRIC_KEYS
    for name in ("gate", "distance_only"):
        assert set(m[name]) == METHOD_KEYS
        assert set(m[name]["calls"]) == {"gaze", "proxemic", "total"}
        assert m[name]["true_candidates"] <= m[name]["candidates"]
        assert m[name]["correct_timing"] <= m["ground_truth_interactants"]
        assert m[name]["main_selected"] <= m["episodes"]
    assert m["distance_only"]["calls"]["gaze"] == 0
    assert set(m["every_2s"]) == {"calls"} and set(m["every_2s"]["calls"]) == {"total"}
    assert set(m["classifier"]) == {
        "val_f1",
        "test_f1",
        "test_accuracy",
        "test_auc",
        "confusion_matrix",
    }
    assert m["episodes"] == len(read_dataset(dataset).split("test"))
    for png in ("baselines.png", "preamble_distances.png"):
        assert (out / png).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    per = pd.read_csv(out / "episodes.csv")
    assert per["gate_gaze"].sum() + per["gate_proxemic"].sum() == m["gate"]["calls"]["total"]
    assert per["every_2s_calls"].sum() == m["every_2s"]["calls"]["total"]


def test_cli_bad_input(
    dataset: Path, model: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    ds = read_dataset(dataset)
    kp = read_keypoints(ds.path(ds.episodes[0], "keypoints"))
    broken = tmp_path / "broken.parquet"
    kp.drop(columns=["nose_x"]).to_parquet(broken)
    code = main(
        [
            "detect",
            "x.mp4",
            "--detector",
            str(model),
            "--keypoints",
            str(broken),
            "--out",
            str(tmp_path / "e.jsonl"),
        ]
    )
    err = capsys.readouterr().err
    assert code == 2 and "broken.parquet" in err and "nose_x" in err and "docs/formats.md" in err
    assert len(err.strip().splitlines()) == 1
    nan_ids = tmp_path / "nan_ids.parquet"
    bad = kp.astype({"track_id": "float64"})
    bad.loc[0, "track_id"] = float("nan")
    bad.to_parquet(nan_ids)
    code = main(
        [
            "detect",
            "x.mp4",
            "--detector",
            str(model),
            "--keypoints",
            str(nan_ids),
            "--out",
            str(tmp_path / "e.jsonl"),
        ]
    )
    err = capsys.readouterr().err
    assert code == 2 and "nan_ids.parquet" in err and "track_id" in err
    code = main(
        [
            "eval",
            "stage1",
            str(dataset),
            "--detector",
            str(tmp_path / "nope.skops"),
            "--out",
            str(tmp_path / "o"),
        ]
    )
    err = capsys.readouterr().err
    assert code == 2 and "nope.skops" in err and "readtheroom train" in err


def test_annotations_naming_unknown_episodes(dataset: Path, tmp_path: Path) -> None:
    import shutil

    copy = tmp_path / "ds"
    shutil.copytree(dataset, copy)
    ds = read_dataset(copy)
    ep = ds.split("train")[0]
    path = ds.path(ep, "annotations")
    ann = pd.read_csv(path, dtype={"episode_id": str})
    ann.loc[0, "episode_id"] = "d9_e999"
    ann.to_csv(path, index=False)
    with pytest.raises(FormatError, match=rf"{path.name}.*d9_e999.*episode_id"):
        build_training_set(copy, days=[ep.day])
