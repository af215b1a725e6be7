"""`readtheroom dataset init FOLDER`: a manifest for a folder of one's own recordings."""

from __future__ import annotations

import json
import os
from datetime import UTC, datetime
from pathlib import Path

import av
import numpy as np
import pytest

from readtheroom.cli.main import main
from readtheroom.formats import read_dataset
from readtheroom.formats.discover import folder_day, init_dataset, keypoints_path, pick_test_days
from readtheroom.recordings import BagWriter


def write_video(path: Path, frames: int = 8, size: tuple[int, int] = (64, 48)) -> Path:
    """A tiny H.264 mp4 (solid frames)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    w, h = size
    with av.open(str(path), "w") as container:
        stream = container.add_stream("libx264", rate=10)
        stream.width, stream.height, stream.pix_fmt = w, h, "yuv420p"
        for i in range(frames):
            img = np.full((h, w, 3), 20 * i % 255, np.uint8)
            for packet in stream.encode(av.VideoFrame.from_ndarray(img, format="rgb24")):
                container.mux(packet)
        for packet in stream.encode():
            container.mux(packet)
    return path


def write_bag(path: Path, frames: int = 3, depth: bool = True, storage: str = "sqlite3") -> Path:
    encoding = "32FC1" if depth else None
    with BagWriter(path, rgb_encoding="rgb8", depth_encoding=encoding, storage=storage) as w:  # type: ignore[arg-type]
        for i in range(frames):
            w.write_frame(i / 10, np.full((24, 32, 3), i, np.uint8))
            if depth:
                w.write_depth(i / 10, np.full((24, 32), 2.0, np.float32))
    return path


def test_day_folders_give_days_and_the_last_quarter_is_test(tmp_path: Path) -> None:
    for day in (1, 2, 3, 4):
        write_video(tmp_path / f"day{day}" / "cafe.mp4")
    write_video(tmp_path / "day4" / "extra.MOV")  # any case of a video suffix
    result = init_dataset(tmp_path)
    ds = read_dataset(tmp_path)  # what formats.read_dataset reads back
    assert [(e.episode_id, e.day, e.split) for e in ds.episodes] == [
        ("day1_cafe", 1, "train"),
        ("day2_cafe", 2, "train"),
        ("day3_cafe", 3, "train"),
        ("day4_cafe", 4, "test"),
        ("day4_extra", 4, "test"),
    ]
    assert ds.episodes[0].files == {"bag": "day1/cafe.mp4"}
    assert ds.episodes[0].duration_s == pytest.approx(0.8, abs=0.11)
    assert ds.fps == pytest.approx(10.0)
    assert result.days_from == "folder names"
    text = str(result)
    assert "missing: keypoints (5 of 5 episodes); annotations (5 of 5 episodes); depth" in text
    assert text.splitlines()[-1] == f"next: readtheroom keypoints {tmp_path} --pose mediapipe"


def test_date_folders_are_ranked_and_bags_found(tmp_path: Path) -> None:
    write_bag(tmp_path / "2024-05-07" / "run1")  # a ROS 2 bag folder
    write_video(tmp_path / "2024-05-03" / "a.mp4")
    write_video(tmp_path / "2024-05-03" / "sub" / "b.mkv")
    result = init_dataset(tmp_path)
    days = {e.files["bag"]: (e.day, e.split) for e in result.dataset.episodes}
    assert days == {
        "2024-05-03/a.mp4": (1, "train"),
        "2024-05-03/sub/b.mkv": (1, "train"),
        "2024-05-07/run1": (2, "test"),
    }
    bag = next(f for f in result.found if f.kind == "ros2 bag")
    assert bag.has_depth and bag.started_from == "bag metadata"
    assert "depth (2 of 3" in str(result)  # the videos have no depth sidecar


def test_days_from_recording_times_without_day_folders(tmp_path: Path) -> None:
    def at(path: Path, iso: str) -> None:
        t = datetime.fromisoformat(iso).replace(tzinfo=UTC).timestamp()
        os.utime(path, (t, t))

    at(write_video(tmp_path / "morning.mp4"), "2025-03-01T09:00:00")
    at(write_video(tmp_path / "noon.mp4"), "2025-03-01T12:00:00")
    at(write_video(tmp_path / "next.mp4"), "2025-03-02T09:00:00")
    bag = write_bag(tmp_path / "bags" / "b1", depth=False)  # 1_700_000_000 s: 2023-11-14
    result = init_dataset(tmp_path)
    by_file = {e.files["bag"]: e.day for e in result.dataset.episodes}
    assert by_file == {"bags/b1": 1, "morning.mp4": 2, "noon.mp4": 2, "next.mp4": 3}
    assert result.days_from == "recording times: bag metadata, file mtime"
    assert {e.day for e in result.dataset.split("test")} == {3}
    assert bag.is_dir()


def test_one_day_has_no_test_split_and_says_so(tmp_path: Path) -> None:
    write_video(tmp_path / "a.mp4")
    result = init_dataset(tmp_path)
    assert {e.split for e in result.dataset.episodes} == {"train"}
    assert "test days (one day only" in str(result)
    assert pick_test_days([1]) == set() and pick_test_days([1, 2, 3, 5, 8]) == {8}
    assert pick_test_days(list(range(1, 9))) == {7, 8}


def test_sidecars_are_picked_up_and_dot_folders_skipped(tmp_path: Path) -> None:
    write_video(tmp_path / "day1" / "a.mp4")
    write_video(tmp_path / "day2" / "b.mp4")
    write_video(tmp_path / ".readtheroom" / "annotate" / "a.mp4")  # the page's own copies
    (tmp_path / keypoints_path("day1/a.mp4")).write_bytes(b"")
    (tmp_path / "annotations.csv").write_text("")
    result = init_dataset(tmp_path)
    files = [e.files for e in result.dataset.episodes]
    assert files == [
        {
            "bag": "day1/a.mp4",
            "keypoints": "day1/a.keypoints.parquet",
            "annotations": "annotations.csv",
        },
        {"bag": "day2/b.mp4", "annotations": "annotations.csv"},
    ]
    assert result.next_command().startswith("readtheroom keypoints")


def test_folder_day_names() -> None:
    assert folder_day("day3/x.mp4") == 3
    assert folder_day("Day_12/a/x.mp4") == 12
    assert str(folder_day("2024_05_03_cafe/x.mp4")) == "2024-05-03"
    assert folder_day("x.mp4") is None and folder_day("2024-13-40/x.mp4") is None


def test_cli_refuses_overwrite_and_bad_input(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    write_video(tmp_path / "day1" / "a.mp4")
    write_video(tmp_path / "day2" / "b.mp4")
    assert main(["dataset", "init", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "2 episode(s) over 2 day(s)" in out
    before = (tmp_path / "dataset.json").read_text()

    assert main(["dataset", "init", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip()
    assert (
        err
        == f"readtheroom dataset: error: {tmp_path / 'dataset.json'}: already exists; pass --force to write it afresh"
    )
    assert (tmp_path / "dataset.json").read_text() == before

    (tmp_path / "day2" / "broken.mp4").write_bytes(b"not a video")
    assert main(["dataset", "init", str(tmp_path), "--force", "--test-days", "1"]) == 2
    captured = capsys.readouterr()
    assert len(captured.err.strip().splitlines()) == 1 and "broken.mp4" in captured.err
    manifest = json.loads((tmp_path / "dataset.json").read_text())
    assert [(e["episode_id"], e["split"]) for e in manifest["episodes"]] == [
        ("day1_a", "test"),
        ("day2_b", "train"),
    ]

    empty = tmp_path / "empty"
    empty.mkdir()
    assert main(["dataset", "init", str(empty)]) == 2
    assert "no recordings found" in capsys.readouterr().err
    assert main(["dataset", "init", str(tmp_path / "nope")]) == 2
    assert "not a folder" in capsys.readouterr().err
    assert main(["dataset", "init", str(tmp_path), "--force", "--test-days", "9"]) == 2
    assert "test day(s) 9 not among the days" in capsys.readouterr().err


def test_mcap_and_ros1_bags_are_episodes(tmp_path: Path) -> None:
    write_bag(tmp_path / "day1" / "m", storage="mcap")
    write_bag(tmp_path / "day2" / "r.bag", storage="ros1")
    result = init_dataset(tmp_path)
    assert [(e.files["bag"], e.day) for e in result.dataset.episodes] == [
        ("day1/m", 1),
        ("day2/r.bag", 2),
    ]
    assert [f.kind for f in result.found] == ["ros2 bag", "ros1 bag"]
    assert {f.started_from for f in result.found} == {"bag metadata"}
    assert keypoints_path("day1/m") == "day1/m.keypoints.parquet"
    assert keypoints_path("day2/r.bag") == "day2/r.keypoints.parquet"
