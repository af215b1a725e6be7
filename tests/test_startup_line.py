"""The start-up line of ``detect`` / ``run`` names the streams and what is off and why."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from readtheroom.cli.startup import startup_line
from readtheroom.recordings.writer import BagWriter


def _video(path: Path) -> Path:
    out = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), 10.0, (64, 48))
    for i in range(5):
        out.write(np.full((48, 64, 3), 20 * i, dtype=np.uint8))
    out.release()
    return path


def _bag_with_depth(path: Path) -> Path:
    with BagWriter(path) as w:
        for i in range(3):
            w.write_frame(i / 10, np.zeros((48, 64, 3), np.uint8), np.full((48, 64), 2.0))
    return path


def test_a_video_without_depth_says_the_proxemic_trigger_is_off(tmp_path: Path) -> None:
    line = startup_line("detect", _video(tmp_path / "clip.mp4"), pose="mediapipe", detector="g")
    assert line.startswith("readtheroom detect: clip.mp4: streams rgb ")
    assert "64x48 px, 10 fps" in line and "pose mediapipe" in line and "detector g" in line
    assert line.endswith("proxemic trigger off: no depth stream")
    assert "\n" not in line


def test_a_bag_with_depth_turns_nothing_off(tmp_path: Path) -> None:
    line = startup_line("run", _bag_with_depth(tmp_path / "bag"), pose="mediapipe", detector="g")
    assert "depth /zed/zed_node/depth/depth_registered" in line
    assert " off" not in line


def test_keypoints_without_distance_turn_the_proxemic_trigger_off(tmp_path: Path) -> None:
    video = _video(tmp_path / "clip.mp4")
    kp = tmp_path / "kp.parquet"
    line = startup_line(
        "detect", video, pose="mediapipe", detector="g", keypoints=kp, has_distance=False
    )
    assert f"keypoints {kp}" in line and "pose" not in line
    assert line.endswith("proxemic trigger off: the keypoints hold no distance")
    line = startup_line("detect", video, pose="m", detector="g", keypoints=kp, has_distance=True)
    assert " off" not in line


def test_run_summaries_print_counts_as_words_not_dicts() -> None:
    from readtheroom.cli.run import format_counts

    assert format_counts({"gaze": 25, "proxemic": 3}) == "gaze 25, proxemic 3"
    assert format_counts({}) == "none"
    assert format_counts(7) == "7"
