"""Bad recordings: each gives one RecordingError line naming the file and the fix, and the
CLI turns it into exit 2 without a traceback, going on with the other recordings."""

from __future__ import annotations

import os
from collections.abc import Callable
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
    f.write_bytes(
        np.random.default_rng(7).integers(0, 256, 5000, dtype=np.uint8).tobytes()
    )  # seeded: random bytes sometimes parse as a container
    return f


def _damage(f: Path, at: float, n: int = 3000) -> None:
    data = bytearray(f.read_bytes())
    mid = int(len(data) * at)
    data[mid : mid + n] = np.random.default_rng(1).integers(0, 256, n, dtype=np.uint8).tobytes()
    f.write_bytes(bytes(data))


def _mid_file_mcap(tmp: Path) -> Path:
    # damage that leaves the summary intact: inspect used to call this bag fine (it read
    # only the first frames); reading it through finds messages the index lists missing
    bag = _bag(tmp / "mid_mcap", storage="mcap")
    _damage(bag / "mid_mcap.mcap", 0.5)
    return bag


def _with_chunk_crcs(f: Path) -> None:
    """Fill in the chunk CRCs (rosbags' writer leaves them 0; ros2's MCAP plugin writes
    them): MCAP records are opcode u8, length u64, body; a Chunk (0x06) body is start u64,
    end u64, uncompressed size u64, CRC32 u32, compression (u32-length string), records
    length u64, records."""
    import struct
    import zlib

    data = bytearray(f.read_bytes())
    i = 8  # magic
    while i < len(data) - 8:
        op, length = data[i], struct.unpack_from("<Q", data, i + 1)[0]
        body = i + 9
        if op == 0x06:
            clen = struct.unpack_from("<I", data, body + 28)[0]
            assert bytes(data[body + 32 : body + 32 + clen]) == b""  # uncompressed
            rlen = struct.unpack_from("<Q", data, body + 32 + clen)[0]
            records = data[body + 40 + clen : body + 40 + clen + rlen]
            struct.pack_into("<I", data, body + 24, zlib.crc32(records))
        i = body + length
    f.write_bytes(bytes(data))


def _payload_damage_mcap(tmp: Path) -> Path:
    # damage inside an image payload: only a chunk CRC can tell
    bag = _bag(tmp / "crc_mcap", storage="mcap")
    f = bag / "crc_mcap.mcap"
    _with_chunk_crcs(f)
    _damage(f, 0.85, 200)
    return bag


def _mid_file_db3(tmp: Path) -> Path:
    bag = _bag(tmp / "mid_sqlite")
    _damage(bag / "mid_sqlite.db3", 0.7)
    return bag


def _mid_file_ros1(tmp: Path) -> Path:
    bag = _bag(tmp / "mid.bag", storage="ros1")
    _damage(bag, 0.7)
    return bag


def _file(name: str, content: bytes) -> Callable[[Path], Path]:
    def make(tmp: Path) -> Path:
        (tmp / name).write_bytes(content)
        return tmp / name

    return make


def _metadata(text: str) -> Callable[[Path], Path]:
    def make(tmp: Path) -> Path:
        bag = _bag(tmp / "meta", n=3)
        (bag / "metadata.yaml").write_text(text)
        return bag

    return make


def _empty_rgb_topic(tmp: Path) -> Path:
    path = tmp / "silent_camera"
    store = default_typestore()
    with Writer(path, version=9) as w:
        w.add_connection(
            "/zed/zed_node/rgb/image_rect_color", "sensor_msgs/msg/Image", typestore=store
        )
        conn = w.add_connection("/cmd_vel", "geometry_msgs/msg/Twist", typestore=store)
        twist = store.types["geometry_msgs/msg/Twist"]
        vec = store.types["geometry_msgs/msg/Vector3"]
        msg = twist(linear=vec(x=0.0, y=0.0, z=0.0), angular=vec(x=0.0, y=0.0, z=0.0))
        w.write(conn, 1, store.serialize_cdr(msg, "geometry_msgs/msg/Twist"))
    return path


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
    "mid-file-mcap": (_mid_file_mcap, "truncated or corrupt"),
    "payload-damage-mcap-crc": (_payload_damage_mcap, "checksum mismatch"),
    "mid-file-db3": (_mid_file_db3, "truncated or corrupt"),
    "mid-file-ros1": (_mid_file_ros1, "truncated or corrupt"),
    "zero-db3": (_file("zero.db3", b""), "truncated or corrupt"),
    "zero-mcap": (_file("zero.mcap", b""), "truncated or corrupt"),
    "zero-ros1": (_file("zero.bag", b""), "truncated or corrupt"),
    "random-db3": (_file("noise.db3", os.urandom(4096)), "truncated or corrupt"),
    "random-ros1": (_file("noise.bag", os.urandom(4096)), "truncated or corrupt"),
    "invalid-yaml-metadata": (_metadata("rosbag2_bagfile_information: [x\n  : :"), "invalid YAML"),
    "foreign-yaml-metadata": (_metadata("just: a mapping\n"), "storage_identifier"),
    "empty-rgb-topic": (_empty_rgb_topic, "has no messages"),
}


def _read_all(path: Path) -> None:
    with open_recording(path) as rec:
        for _ in rec.frames():
            pass
        rec.verify()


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


# A bag without a camera is no error for inspect: it lists the topics (test_inspect_any_bag).
@pytest.mark.parametrize("case", sorted(set(CASES) - {"no-image-topic"}))
def test_bad_input_cli(tmp_path: Path, case: str, capsys: pytest.CaptureFixture[str]) -> None:
    # inspect reads every message through, so damage anywhere in a bag shows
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


def _truncated_mp4(tmp: Path, keep: float = 0.6) -> Path:
    from test_review_fixture import write_clip

    f = tmp / "cut.mp4"
    write_clip(f, n_frames=90)
    data = f.read_bytes()
    f.write_bytes(data[: int(len(data) * keep)])
    return f


def test_truncated_mp4_says_how_much_was_read(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], caplog: pytest.LogCaptureFixture
) -> None:
    f = _truncated_mp4(tmp_path)
    assert main(["inspect", str(f)]) == 0  # still usable
    out, err = capsys.readouterr()
    assert err == "" and "truncated:" in out and "of the 90 frames" in out
    with open_recording(f) as rec:
        n = sum(1 for _ in rec.frames())
    assert 0 < n < 90
    warnings = [r.getMessage() for r in caplog.records if r.levelname == "WARNING"]
    assert len(warnings) == 1 and f"{n} of the 90 frames" in warnings[0] and str(f) in warnings[0]


def test_mp4_cut_before_any_frame_is_exit_2(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    f = _truncated_mp4(tmp_path, keep=0.02)
    assert main(["inspect", str(f)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and str(f) in err[0] and "Traceback" not in err[0]


def test_mp4_damaged_mid_file_no_traceback(
    tmp_path: Path, capfd: pytest.CaptureFixture[str]
) -> None:
    from test_review_fixture import write_clip

    f = tmp_path / "damaged.mp4"
    write_clip(f, n_frames=90)
    _damage(f, 0.5, 500)
    code = main(["inspect", str(f)])
    _, err = capfd.readouterr()  # fd level: libav writing to stderr would show here
    assert code in (0, 2) and "Traceback" not in err
    assert len(err.strip().splitlines()) == (1 if code == 2 else 0), err
