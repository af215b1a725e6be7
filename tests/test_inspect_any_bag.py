"""``inspect`` lists any bag, one without a camera included (the ROS4HRI test bags hold
only TF and /humans topics), the way ``ros2 bag info`` would, and exits 0."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from readtheroom.cli.main import main
from readtheroom.recordings.writer import BagWriter, Storage


def _tf_and_humans_bag(path: Path, storage: Storage = "sqlite3") -> Path:
    """2 s of /tf at 10 Hz and /humans/bodies/tracked at 5 Hz, no image topic."""
    with BagWriter(path, storage=storage) as w:
        types = w._store.types
        for i in range(20):
            tf = types["tf2_msgs/msg/TFMessage"](transforms=[])
            w.write_message("/tf", "tf2_msgs/msg/TFMessage", i * 0.1, tf)
        for i in range(10):
            ids = types["std_msgs/msg/String"](data="b1")
            w.write_message("/humans/bodies/tracked", "std_msgs/msg/String", i * 0.2, ids)
    return path


@pytest.mark.parametrize("storage", ["sqlite3", "mcap"])  # rosbag2's two storages
def test_inspect_lists_a_bag_without_a_camera(
    storage: Storage, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    bag = _tf_and_humans_bag(tmp_path / "hri", storage)
    assert main(["inspect", str(bag)]) == 0
    captured = capsys.readouterr()
    assert captured.err == ""
    rows = {line.split()[0]: line.split()[1:] for line in captured.out.splitlines()[3:5]}
    assert rows["/tf"][:3] == ["tf2_msgs/msg/TFMessage", "20", "10.00"]
    assert rows["/humans/bodies/tracked"][:3] == ["std_msgs/msg/String", "10", "5.00"]
    missing = [line for line in captured.out.splitlines() if "missing:" in line]
    assert len(missing) == 1
    assert "rgb (no camera" in missing[0] and "depth (" in missing[0]
    assert "no camera" in captured.out.splitlines()[1]


def test_inspect_json_of_a_bag_without_a_camera(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    bag = _tf_and_humans_bag(tmp_path / "hri")
    assert main(["inspect", "--json", str(bag)]) == 0
    (report,) = json.loads(capsys.readouterr().out)
    assert report["streams"]["rgb"] is None
    assert {t["name"]: t["count"] for t in report["topics"]} == {
        "/tf": 20,
        "/humans/bodies/tracked": 10,
    }


def test_a_bag_without_a_camera_names_no_flag_the_command_lacks(tmp_path: Path) -> None:
    """The advice used to be "pass --rgb-topic", a flag only `ros2 run` has."""
    from readtheroom.errors import RecordingError
    from readtheroom.recordings import open_recording

    bag = _tf_and_humans_bag(tmp_path / "bag")
    with pytest.raises(RecordingError) as err:
        open_recording(bag)
    assert "--rgb-topic" not in str(err.value)
    assert "record the camera" in str(err.value)
