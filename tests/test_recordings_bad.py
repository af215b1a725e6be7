"""Bad recordings: each gives one RecordingError line naming the file and the fix, and the
CLI turns it into exit 2 without a traceback, going on with the other recordings."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest
from rosbags.rosbag2 import Writer

from readtheroom.cli.main import main
from readtheroom.errors import RecordingError
from readtheroom.recordings import BagWriter, default_typestore, open_recording
from readtheroom.records import Twist


def _bag(path: Path, n: int = 40, **kw: object) -> Path:
    with BagWriter(path, **kw) as w:  # type: ignore[arg-type]
        for i in range(n):
            rgb = np.random.default_rng(i).integers(0, 256, (48, 64, 3), dtype=np.uint8)
            w.write_frame(i / 15, rgb, np.full((48, 64), 2.0, np.float32))
            w.write_twist(i / 15, Twist())
    return path


def _cut_half(f: Path) -> None:
    data = f.read_bytes()
    f.write_bytes(data[: len(data) // 2])


def _truncated_db3(tmp: Path) -> Path:
    bag = _bag(tmp / "cut_sqlite")
    _cut_half(bag / "cut_sqlite.db3")
    return bag


def _truncated_mcap(tmp: Path) -> Path:
    bag = _bag(tmp / "cut_mcap", storage="mcap")
    _cut_half(bag / "cut_mcap.mcap")
    return bag


def _truncated_ros1(tmp: Path) -> Path:
    bag = _bag(tmp / "cut.bag", storage="ros1")
    _cut_half(bag)
    return bag


def _garbage_mcap(tmp: Path) -> Path:
    bag = _bag(tmp / "garbage_mcap", storage="mcap")
    f = bag / "garbage_mcap.mcap"
    data = bytearray(f.read_bytes())
    mid = len(data) // 3
    data[mid : mid + 20000] = (
        np.random.default_rng(1).integers(0, 256, 20000, dtype=np.uint8).tobytes()
    )
    f.write_bytes(bytes(data))
    return bag


def _all_garbage_mcap(tmp: Path) -> Path:
    f = tmp / "noise.mcap"
    f.write_bytes(os.urandom(4096))
    return f


def _no_metadata(tmp: Path) -> Path:
    bag = _bag(tmp / "no_meta")
    (bag / "metadata.yaml").unlink()
    return bag


def _no_image_topic(tmp: Path) -> Path:
    path = tmp / "twist_only"
    with BagWriter(path) as w:
        for i in range(5):
            w.write_twist(i / 15, Twist(linear_x_mps=0.2))
    return path


def _unknown_encoding(tmp: Path) -> Path:
    path = tmp / "yuv"
    store = default_typestore()
    types = store.types
    with Writer(path, version=9) as w:
        conn = w.add_connection(
            "/zed/zed_node/rgb/image_rect_color", "sensor_msgs/msg/Image", typestore=store
        )
        for i in range(3):
            hdr = types["std_msgs/msg/Header"](
                stamp=types["builtin_interfaces/msg/Time"](sec=1, nanosec=i), frame_id=""
            )
            msg = types["sensor_msgs/msg/Image"](
                header=hdr, height=2, width=2, encoding="yuv422", is_bigendian=0, step=4,
                data=np.zeros(8, np.uint8),
            )  # fmt: skip
            w.write(conn, 1 + i, store.serialize_cdr(msg, "sensor_msgs/msg/Image"))
    return path


def _empty_video(tmp: Path) -> Path:
    f = tmp / "empty.mp4"
    f.write_bytes(b"")
    return f


def _unreadable_video(tmp: Path) -> Path:
    f = tmp / "noise.avi"
    f.write_bytes(os.urandom(5000))
    return f


CASES = {
    "truncated-db3": (_truncated_db3, "truncated or corrupt"),
    "truncated-mcap": (_truncated_mcap, "truncated or corrupt"),
    "truncated-ros1": (_truncated_ros1, "truncated or corrupt"),
    "garbage-in-mcap": (_garbage_mcap, "truncated or corrupt"),
    "garbage-mcap": (_all_garbage_mcap, "truncated or corrupt"),
    "no-metadata": (_no_metadata, "no metadata.yaml"),
    "no-image-topic": (_no_image_topic, "no RGB image topic"),
    "unknown-encoding": (_unknown_encoding, "unsupported image encoding 'yuv422'"),
    "empty-video": (_empty_video, "empty"),
    "unreadable-video": (_unreadable_video, "cannot open the video"),
}


def _read_all(path: Path) -> None:
    with open_recording(path) as rec:
        for _ in rec.frames():
            pass


@pytest.mark.parametrize("case", sorted(CASES))
def test_bad_input_library(tmp_path: Path, case: str) -> None:
    make, needle = CASES[case]
    path = make(tmp_path)
    with pytest.raises(RecordingError) as info:
        _read_all(path)
    msg = str(info.value)
    assert needle in msg
    assert str(path) in msg and "\n" not in msg
    if case == "unknown-encoding":
        assert "/zed/zed_node/rgb/image_rect_color" in msg and "bgr8" in msg and "jpeg" in msg


@pytest.mark.parametrize("case", sorted(set(CASES) - {"garbage-in-mcap"}))
def test_bad_input_cli(tmp_path: Path, case: str, capsys: pytest.CaptureFixture[str]) -> None:
    # (Damage inside an MCAP chunk shows only when frames are read, not by inspect.)
    make, needle = CASES[case]
    path = make(tmp_path)
    code = main(["inspect", str(path)])
    err = capsys.readouterr().err
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and needle in lines[0] and str(path) in lines[0]
    assert "Traceback" not in err


def test_no_metadata_points_at_the_storage_file(tmp_path: Path) -> None:
    path = _no_metadata(tmp_path)
    with pytest.raises(RecordingError, match=r"no_meta\.db3"):
        open_recording(path)
    with open_recording(path / "no_meta.db3") as rec:  # the suggested fix works
        assert rec.frame_count == 40


def test_bad_override_lists_candidates(tmp_path: Path) -> None:
    path = _bag(tmp_path / "ok", n=3)
    with pytest.raises(
        RecordingError, match=r"rgb topic '/nope' is not in the bag; rgb topics here: \["
    ):
        open_recording(path, rgb_topic="/nope")
    with pytest.raises(
        RecordingError, match="depth topic '/cmd_vel' has type geometry_msgs/msg/Twist"
    ):
        open_recording(path, depth_topic="/cmd_vel")


def test_cli_batch_reports_bad_and_goes_on(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    good = _bag(tmp_path / "good", n=5)
    bad = _no_metadata(tmp_path)
    video = _empty_video(tmp_path)
    code = main(["inspect", str(good), str(bad), str(video)])
    out, err = capsys.readouterr()
    assert code == 2
    assert str(good) in out and "/zed/zed_node/rgb/image_rect_color/compressed" in out
    assert len(err.strip().splitlines()) == 2


def test_cli_folder_of_bags_json(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    import json

    _bag(tmp_path / "ep1" / "bag", n=4)
    _bag(tmp_path / "ep2" / "bag", n=6, storage="mcap")
    assert main(["inspect", "--json", str(tmp_path)]) == 0
    reports = json.loads(capsys.readouterr().out)
    assert [r["frame_count"] for r in reports] == [4, 6]
    assert reports[1]["kind"] == "rosbag2-mcap"
    assert reports[0]["streams"]["twist"] == "/cmd_vel"


def test_missing_path(tmp_path: Path) -> None:
    with pytest.raises(RecordingError, match="no such file"):
        open_recording(tmp_path / "nothing")
    (tmp_path / "notes.txt").write_text("hi")
    with pytest.raises(RecordingError, match="not a recording"):
        open_recording(tmp_path / "notes.txt")
