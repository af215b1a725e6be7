"""The annotate page over a dataset folder, through the server: tracks, labels saved to
annotations.csv after every change (as `train` reads it), overlaps refused, deletes."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from own_footage import DURATION_S, own_folder
from readtheroom.cli.main import main
from readtheroom.errors import EvaluationError
from readtheroom.evaluation.review.server import ReviewServer
from readtheroom.formats import read_annotations, read_dataset
from readtheroom.formats.discover import init_dataset
from test_review_server import _req, _write_headers


@pytest.fixture(scope="module")
def own(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    base = tmp_path_factory.mktemp("own")
    videos = own_folder(base, ("day1/a.mp4", "day2/b.mp4"))
    return videos, base / "pose.parquet"


@pytest.fixture
def dataset(own: tuple[Path, Path], tmp_path: Path) -> Path:
    videos, pose = own
    root = tmp_path / "ds"
    for src in videos.rglob("*.mp4"):
        dst = root / src.relative_to(videos)
        dst.parent.mkdir(parents=True, exist_ok=True)
        dst.write_bytes(src.read_bytes())
    init_dataset(root)
    assert (
        main(
            [
                "keypoints",
                str(root),
                "--pose",
                "precomputed",
                "--option",
                f"path={pose}",
                "--no-progress",
            ]
        )
        == 0
    )
    return root


def _post(srv: ReviewServer, path: str, body: dict) -> tuple[int, dict]:
    status, _, raw = _req(srv, "POST", path, body, _write_headers(srv))
    return status, json.loads(raw)


def label(t0: float, t1: float, **kw: object) -> dict:
    return {
        "recording": "day1_a",
        "person_id": 1,
        "annotator": "a",
        "t_start_s": t0,
        "t_end_s": t1,
        **kw,
    }


def test_recordings_are_episodes_with_their_tracks(dataset: Path) -> None:
    with ReviewServer(dataset, port=0) as srv:
        status, _, raw = _req(srv, "GET", "/api/events")
        assert status == 200 and json.loads(raw) == {"run": "ds", "mode": "dataset", "items": []}
        recs = json.loads(_req(srv, "GET", "/api/recordings")[2])
        assert [(r["name"], r["people"], r["keypoints"]) for r in recs] == [
            ("day1_a", [1, 2], True),
            ("day2_b", [1, 2], True),
        ]
        tracks = json.loads(_req(srv, "GET", "/api/tracks?recording=day1_a")[2])
        assert (tracks["width_px"], tracks["height_px"]) == (320, 180)
        assert len(tracks["t_s"]) == len(tracks["x1"]) == 2 * round(DURATION_S * 15)
        assert tracks["track_id"][:2] == [1, 2] and tracks["x1"][0] < tracks["x2"][0]
        status, _, raw = _req(srv, "GET", recs[0]["url"], headers={"Range": "bytes=0-3"})
        assert status == 206
        status, _ = _post(srv, "/api/verdict", {"key": "x"})
        assert status == 404  # nothing to review in a dataset


def test_labels_go_to_the_csv_train_reads(dataset: Path) -> None:
    with ReviewServer(dataset, port=0) as srv:
        assert _post(srv, "/api/label", label(2.5, 3.6, preamble="gaze-shift")) == (
            200,
            {"ok": True},
        )
        assert (
            _post(srv, "/api/label", label(6.0, 8.0, preamble="none", decision="approach"))[0]
            == 200
        )
        status, body = _post(srv, "/api/label", label(3.0, 4.0))
        assert status == 400 and "overlaps the labelled 2.5-3.6 s" in body["error"]
        assert (
            _post(srv, "/api/label", label(3.6, 4.0, cue="look-away"))[0] == 200
        )  # touching is fine
        ds = read_dataset(dataset)
        assert [e.files.get("annotations") for e in ds.episodes] == ["annotations.csv"] * 2
        df = read_annotations(dataset / "annotations.csv", {e.episode_id for e in ds.episodes})
        assert list(
            zip(df["t_start_s"], df["t_end_s"], df["preamble"], df["cue"], strict=True)
        ) == [
            (2.5, 3.6, "gaze-shift", "none"),
            (3.6, 4.0, "none", "look-away"),
            (6.0, 8.0, "none", "none"),
        ]
        assert df["decision"].tolist() == ["probe", "probe", "approach"]
        key = {k: v for k, v in label(3.6, 0).items() if k != "t_end_s"}
        assert _post(srv, "/api/label/delete", key) == (200, {"ok": True, "deleted": True})
        assert _post(srv, "/api/label/delete", key) == (200, {"ok": True, "deleted": False})
        status, body = _post(srv, "/api/label/delete", {**key, "t_end_s": 1.0})
        assert status == 400 and "unknown field" in body["error"]
        status, body = _post(srv, "/api/label", label(8.5, 9.0))
        assert status == 400 and "outside the recording" in body["error"]
    assert len(read_annotations(dataset / "annotations.csv")) == 2

    # the CSV is the source of truth: an edit by hand shows when the page starts again
    text = (dataset / "annotations.csv").read_text().replace("gaze-shift", "proxemic-entry")
    (dataset / "annotations.csv").write_text(text)
    with ReviewServer(dataset, port=0) as srv:
        rows = json.loads(_req(srv, "GET", "/api/labels?recording=day1_a")[2])
        assert [r["preamble"] for r in rows] == ["proxemic-entry", "none"]


def test_episodes_without_keypoints_say_the_command(dataset: Path, tmp_path: Path) -> None:
    manifest = json.loads((dataset / "dataset.json").read_text())
    del manifest["episodes"][1]["files"]["keypoints"]
    manifest["episodes"][0]["files"]["annotations"] = "mine.csv"  # annotated elsewhere
    (dataset / "dataset.json").write_text(json.dumps(manifest))
    with ReviewServer(dataset, port=0) as srv:
        recs = json.loads(_req(srv, "GET", "/api/recordings")[2])
        assert [r["name"] for r in recs] == ["day2_b"]
        assert (
            recs[0]["people"] == []
            and f"readtheroom keypoints {dataset.resolve()}" in recs[0]["hint"]
        )
        assert [e.episode_id for e in srv.app.dataset.elsewhere] == ["day1_a"]
    with pytest.raises(EvaluationError, match="drop the other --annotate"):
        ReviewServer(dataset, port=0, annotate=[tmp_path])


def test_cli_needs_a_run_or_a_dataset(
    capsys: pytest.CaptureFixture[str], tmp_path: Path, dataset: Path
) -> None:
    capsys.readouterr()
    assert main(["review"]) == 2
    assert "give a RUN_DIR" in capsys.readouterr().err
    assert main(["review", "--annotate", str(tmp_path)]) == 2
    assert len(capsys.readouterr().err.strip().splitlines()) == 1
    assert main(["review", str(tmp_path), "--annotate", str(dataset)]) == 2
    assert "annotate a dataset on its own" in capsys.readouterr().err


def test_keypoints_of_a_dataset_keep_what_is_there(
    dataset: Path, own: tuple[Path, Path], capsys: pytest.CaptureFixture[str]
) -> None:
    _videos, pose = own
    capsys.readouterr()
    flags = ["--pose", "precomputed", "--option", f"path={pose}", "--no-progress"]
    assert main(["keypoints", str(dataset), *flags]) == 0
    out = capsys.readouterr().out.splitlines()
    assert out[0] == "day1_a: day1/a.keypoints.parquet: kept (--force recomputes)"
    assert out[-1] == f"next: readtheroom review --annotate {dataset}"
    assert main(["keypoints", str(dataset), *flags, "--start", "1"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "drop --start and --end" in err
    assert main(["keypoints", str(dataset / "day1" / "a.mp4"), *flags]) == 2
    assert "pass --out KP.parquet" in capsys.readouterr().err


def test_concurrent_labels_all_reach_the_csv(dataset: Path) -> None:
    from concurrent.futures import ThreadPoolExecutor

    with ReviewServer(dataset, port=0) as srv:
        bodies = [label(0.25 * i, 0.25 * (i + 1)) for i in range(24)]
        with ThreadPoolExecutor(8) as pool:
            codes = list(pool.map(lambda b: _post(srv, "/api/label", b)[0], bodies))
        assert codes == [200] * 24
    df = read_annotations(dataset / "annotations.csv")
    assert df["t_start_s"].tolist() == [0.25 * i for i in range(24)]
