"""Round trips through real bags (rosbags) and real videos (PyAV): write, read back, compare."""

from __future__ import annotations

from pathlib import Path

import av
import numpy as np
import pytest
from rosbags.highlevel import AnyReader, AnyReaderError

from readtheroom.recordings import (
    DEFAULT_RGB_TOPIC,
    BagWriter,
    Recording,
    decode_depth,
    decode_image,
    default_typestore,
    deserialize_zed_objects,
    open_recording,
)
from readtheroom.records import Twist

H, W = 24, 32
FPS = 15.0
RNG = np.random.default_rng(7)


def _rgb(i: int, smooth: bool = False) -> np.ndarray:
    if smooth:  # JPEG-friendly: gradients
        y, x = np.mgrid[0:H, 0:W]
        img = np.stack([x * 6 + i * 2, y * 9, (x + y) * 4], axis=-1)
        return img.astype(np.uint8)
    return RNG.integers(0, 256, (H, W, 3), dtype=np.uint8)


def _depth(i: int, h: int = H, w: int = W) -> np.ndarray:
    d = np.full((h, w), 1.0 + 0.1 * i, np.float32)
    d[0, 0], d[0, 1], d[0, 2], d[0, 3] = np.nan, np.inf, 0.0, -np.inf
    d[1, :] = np.linspace(0.3, 9.7, w, dtype=np.float32)
    return d


def _write(path: Path, n: int = 12, **kw: object) -> tuple[list[np.ndarray], list[np.ndarray]]:
    smooth = kw.get("rgb_encoding") == "jpeg"
    rgbs, depths = [], []
    with BagWriter(path, **kw) as w:  # type: ignore[arg-type]
        for i in range(n):
            t = i / FPS
            rgb = _rgb(i, smooth)
            if kw.get("rgb_encoding") == "mono8":
                rgb = np.repeat(rgb[..., :1], 3, axis=2)
            depth = _depth(i) if kw.get("depth_encoding", "32FC1") else None
            w.write_frame(t, rgb, depth)
            w.write_twist(t, Twist(linear_x_mps=0.1 * i, angular_z_radps=-0.05 * i))
            w.write_audio(t, np.arange(i * 100, i * 100 + 1067, dtype=np.int16))
            rgbs.append(rgb)
            depths.append(depth)
    return rgbs, depths


def _bag(tmp_path: Path, storage: str, name: str = "bag") -> Path:
    return tmp_path / (name + ".bag" if storage == "ros1" else name)


def _check(rec: Recording, rgbs: list, depths: list, exact: bool = True) -> None:
    frames = list(rec.frames())
    assert [f.index for f in frames] == list(range(len(rgbs)))
    assert [f.t_s for f in frames] == pytest.approx([i / FPS for i in range(len(rgbs))], abs=1e-6)
    assert rec.fps == pytest.approx(FPS, rel=1e-4)
    assert rec.frame_count == len(rgbs)
    assert (rec.width_px, rec.height_px) == (W, H)
    for i, f in enumerate(frames):
        assert f.rgb.shape == (H, W, 3) and f.rgb.dtype == np.uint8
        if exact:
            np.testing.assert_array_equal(f.rgb, rgbs[i])
        else:
            assert np.abs(f.rgb.astype(int) - rgbs[i].astype(int)).mean() < 4.0
        assert f.twist == Twist(
            linear_x_mps=pytest.approx(0.1 * i), angular_z_radps=pytest.approx(-0.05 * i)
        )
        assert len(f.audio) == 1 and f.audio[0].sample_rate_hz == 16000
        np.testing.assert_array_equal(f.audio[0].samples, np.arange(i * 100, i * 100 + 1067))
        if depths[i] is None:
            assert f.depth_m is None
        else:
            assert f.depth_m is not None and f.depth_m.dtype == np.float32
            assert np.isnan(f.depth_m[0, :4]).all()  # NaN, inf, 0, -inf are holes
            np.testing.assert_allclose(f.depth_m[2:], depths[i][2:], atol=6e-4)
            np.testing.assert_allclose(f.depth_m[1], depths[i][1], atol=6e-4)


@pytest.mark.parametrize("storage", ["sqlite3", "mcap", "ros1"])
@pytest.mark.parametrize("rgb_encoding", ["bgr8", "rgb8", "bgra8", "rgba8", "mono8", "png", "jpeg"])
def test_roundtrip_rgb_encodings_and_storages(
    tmp_path: Path, storage: str, rgb_encoding: str
) -> None:
    path = _bag(tmp_path, storage)
    rgbs, depths = _write(path, storage=storage, rgb_encoding=rgb_encoding)
    with open_recording(path) as rec:
        _check(rec, rgbs, depths, exact=rgb_encoding != "jpeg")
        assert rec.info().streams["rgb"].endswith("/compressed") == (
            rgb_encoding in ("png", "jpeg")
        )


@pytest.mark.parametrize("storage", ["sqlite3", "mcap", "ros1"])
@pytest.mark.parametrize("depth_encoding", ["32FC1", "16UC1", None])
def test_roundtrip_depth_encodings(
    tmp_path: Path, storage: str, depth_encoding: str | None
) -> None:
    path = _bag(tmp_path, storage)
    rgbs, depths = _write(path, storage=storage, rgb_encoding="rgb8", depth_encoding=depth_encoding)
    with open_recording(path) as rec:
        _check(rec, rgbs, depths)
        assert (rec.info().streams["depth"] is None) == (depth_encoding is None)


@pytest.mark.parametrize(
    ("storage", "compression"), [("sqlite3", "zstd"), ("mcap", "zstd"), ("ros1", "bz2")]
)
def test_compressed_bags_read_back_and_shrink(
    tmp_path: Path, storage: str, compression: str
) -> None:
    plain, packed = _bag(tmp_path, storage, "plain"), _bag(tmp_path, storage, "packed")
    _write(plain, storage=storage, rgb_encoding="rgb8")
    rgbs, _ = _write(packed, storage=storage, rgb_encoding="rgb8", compression=compression)

    def size(p: Path) -> int:
        return sum(f.stat().st_size for f in p.rglob("*")) if p.is_dir() else p.stat().st_size

    # Depth of a constant-ish scene compresses well; random RGB does not, so expect a
    # clear but modest saving.
    assert size(packed) < 0.8 * size(plain)
    with open_recording(packed) as rec:
        frames = list(rec.frames())
        assert len(frames) == len(rgbs)
        np.testing.assert_array_equal(frames[-1].rgb, rgbs[-1])


def test_sqlite3_is_humble_style_unless_asked(tmp_path: Path) -> None:
    humble, embedded = tmp_path / "humble", tmp_path / "embedded"
    _write(humble, n=3)
    _write(embedded, n=3, embed_definitions=True)
    # Without a default typestore rosbags refuses a Humble bag: no definitions inside.
    with pytest.raises(AnyReaderError, match="no type definitions"), AnyReader([humble]):
        pass
    with AnyReader([embedded]) as r:
        assert r.message_count > 0
    assert "version: 5" in (humble / "metadata.yaml").read_text()
    for p in (humble, embedded, humble / "humble.db3"):
        with open_recording(p) as rec:
            assert len(list(rec.frames())) == 3


def test_lower_rate_and_lower_resolution_depth_syncs_to_latest(tmp_path: Path) -> None:
    path = tmp_path / "bag"
    with BagWriter(path, rgb_encoding="rgb8") as w:
        for i in range(15):
            w.write_frame(i / FPS, _rgb(i))
            if i % 3 == 0:  # 5 fps depth at half resolution
                w.write_depth(i / FPS, np.full((H // 2, W // 2), float(i + 1), np.float32))
    with open_recording(path) as rec:
        frames = list(rec.frames())
    got = [None if f.depth_m is None else float(f.depth_m[0, 0]) for f in frames]
    assert got == [float(i - i % 3 + 1) for i in range(15)]
    assert frames[4].depth_m is not None and frames[4].depth_m.shape == (H // 2, W // 2)


def test_twist_and_audio_between_frames(tmp_path: Path) -> None:
    path = tmp_path / "bag"
    with BagWriter(path, rgb_encoding="rgb8", depth_encoding=None) as w:
        for i in range(4):
            w.write_frame(i / FPS, _rgb(i))
        w.write_twist(0.01, Twist(linear_x_mps=1.0))
        w.write_twist(0.02, Twist(linear_x_mps=2.0))
        for k in range(6):  # 3 chunks between frame 1 and frame 2
            w.write_audio(0.07 + 0.02 * k, np.full(10, k, np.int16))
    with open_recording(path) as rec:
        frames = list(rec.frames())
    assert frames[0].twist is None and frames[1].twist == Twist(linear_x_mps=2.0)
    assert [len(f.audio) for f in frames] == [0, 0, 4, 2]
    assert [int(c.samples[0]) for c in frames[2].audio] == [0, 1, 2, 3]


def test_frames_window_keeps_ordinal_indices(tmp_path: Path) -> None:
    path = tmp_path / "bag"
    rgbs, _ = _write(path, n=30, rgb_encoding="rgb8")
    with open_recording(path) as rec:
        window = list(rec.frames(start_s=1.0, end_s=1.5))
    assert [f.index for f in window] == list(range(15, 23))
    assert window[0].depth_m is not None and window[0].twist is not None
    np.testing.assert_array_equal(window[0].rgb, rgbs[15])


def test_topics_found_by_type_when_defaults_absent(tmp_path: Path) -> None:
    path = tmp_path / "bag"
    with (
        BagWriter(path, rgb_encoding="rgb8", rgb_topic="/cam/left/image_raw",
                  depth_topic="/cam/depth/image", twist_topic="/robot/cmd_vel") as w,
        BagWriter(tmp_path / "other", rgb_encoding="rgb8") as _,
    ):  # fmt: skip
        for i in range(3):
            w.write_frame(i / FPS, _rgb(i), _depth(i))
            w.write_twist(i / FPS, Twist())
    with open_recording(path) as rec:
        info = rec.info()
        assert info.streams["rgb"] == "/cam/left/image_raw"
        assert info.streams["depth"] == "/cam/depth/image"
        assert info.streams["twist"] == "/robot/cmd_vel"
        assert "skeletons" in info.to_dict()["streams"]
        assert "/cam/left/image_raw" in str(info)


def test_several_image_topics_pick_by_rule_and_override(tmp_path: Path) -> None:
    path = tmp_path / "bag"
    with BagWriter(path, rgb_encoding="rgb8", rgb_topic="/zed/zed_node/left/image_rect_color") as w:
        w2_topic = "/zed/zed_node/right/image_raw"
        for i in range(3):
            w.write_frame(i / FPS, _rgb(i))
        # A second camera topic on the same bag: reuse the writer's internals for the topic.
        w.rgb_topic = w2_topic
        for i in range(5):
            w.write_frame(i / FPS, _rgb(i))
    with open_recording(path) as rec:
        info = rec.info()
        assert info.streams["rgb"] == "/zed/zed_node/left/image_rect_color"  # mentions color
        assert any("several rgb topics" in n for n in info.notes)
    with open_recording(path, rgb_topic=w2_topic) as rec:
        assert rec.frame_count == 5


def test_decoders_on_message_like_objects() -> None:
    class Msg:
        def __init__(self, **kw: object) -> None:
            self.__dict__.update(kw)

    rgb = RNG.integers(0, 256, (4, 5, 3), dtype=np.uint8)
    bgra = np.concatenate([rgb[..., ::-1], np.full((4, 5, 1), 255, np.uint8)], axis=2)
    padded = np.zeros((4, 5 * 4 + 4), np.uint8)  # rows padded to a 24-byte step
    padded[:, :20] = bgra.reshape(4, 20)
    msg = Msg(encoding="bgra8", height=4, width=5, step=24, is_bigendian=0, data=padded.reshape(-1))
    np.testing.assert_array_equal(decode_image(msg, "sensor_msgs/msg/Image"), rgb)
    mm = np.array([[0, 1500], [65535, 250]], ">u2")
    dmsg = Msg(
        encoding="16UC1",
        height=2,
        width=2,
        step=4,
        is_bigendian=1,
        data=np.frombuffer(mm.tobytes(), np.uint8),
    )
    d = decode_depth(dmsg, "sensor_msgs/msg/Image")
    assert np.isnan(d[0, 0]) and d[0, 1] == pytest.approx(1.5) and d[1, 1] == pytest.approx(0.25)
    # image_transport compressedDepth: 12-byte config header, then a 16-bit PNG of mm.
    import cv2

    ok, png = cv2.imencode(".png", mm.astype(np.uint16))
    assert ok
    cmsg = Msg(
        format="16UC1; compressedDepth png",
        data=np.concatenate([np.zeros(12, np.uint8), png.reshape(-1)]),
    )
    c = decode_depth(cmsg, "sensor_msgs/msg/CompressedImage")
    np.testing.assert_allclose(c, d, equal_nan=True)


def test_zed_objects_current_and_legacy_layouts() -> None:
    store = default_typestore()
    types = store.types
    kp2i = types["zed_msgs/msg/Keypoint2Di"]
    kp2f = types["zed_msgs/msg/Keypoint2Df"]
    kp3 = types["zed_msgs/msg/Keypoint3D"]

    def obj(extra: bool) -> object:
        fields = dict(
            label="Person", label_id=7, sublabel="", confidence=88.0,
            position=np.zeros(3, np.float32), position_covariance=np.zeros(6, np.float32),
            velocity=np.zeros(3, np.float32), tracking_available=True, tracking_state=1,
            action_state=0,
            bounding_box_2d=types["zed_msgs/msg/BoundingBox2Di"](corners=[kp2i(kp=np.array([i, i], np.uint32)) for i in range(4)]),
            bounding_box_3d=types["zed_msgs/msg/BoundingBox3D"](corners=[kp3(kp=np.zeros(3, np.float32))] * 8),
            dimensions_3d=np.zeros(3, np.float32), skeleton_available=True, body_format=0,
            head_bounding_box_2d=types["zed_msgs/msg/BoundingBox2Df"](corners=[kp2f(kp=np.zeros(2, np.float32))] * 4),
            head_bounding_box_3d=types["zed_msgs/msg/BoundingBox3D"](corners=[kp3(kp=np.zeros(3, np.float32))] * 8),
            head_position=np.zeros(3, np.float32),
            skeleton_2d=types["zed_msgs/msg/Skeleton2D"](keypoints=[kp2f(kp=np.array([k, k], np.float32)) for k in range(70)]),
            skeleton_3d=types["zed_msgs/msg/Skeleton3D"](keypoints=[kp3(kp=np.zeros(3, np.float32))] * 70),
        )  # fmt: skip
        fields["skeleton_keypoint_confidence"] = np.ones(70, np.float32)
        return types["zed_msgs/msg/Object"](**fields)

    header = types["std_msgs/msg/Header"](
        stamp=types["builtin_interfaces/msg/Time"](sec=1, nanosec=2), frame_id="f"
    )
    msg = types["zed_msgs/msg/ObjectsStamped"](header=header, objects=[obj(True), obj(True)])
    raw = bytes(store.serialize_cdr(msg, "zed_msgs/msg/ObjectsStamped"))
    back = deserialize_zed_objects(raw)
    assert len(back.objects) == 2 and back.objects[1].skeleton_2d.keypoints[69].kp[0] == 69.0
    # The legacy layout is the same bytes without the trailing 70 confidences per object.
    from readtheroom.recordings import typestore as ts

    legacy = ts._legacy_zed_typestore()
    ltypes = legacy.types
    lobj = back.objects[0]
    fields = {
        k: getattr(lobj, k)
        for k in ltypes["zed_msgs/msg/Object"].__dataclass_fields__
        if k != "__msgtype__"
    }
    lmsg = ltypes["zed_msgs/msg/ObjectsStamped"](
        header=header, objects=[ltypes["zed_msgs/msg/Object"](**fields)] * 3
    )
    lraw = bytes(legacy.serialize_cdr(lmsg, "zed_msgs/msg/ObjectsStamped"))
    lback = deserialize_zed_objects(lraw)
    assert len(lback.objects) == 3 and not hasattr(lback.objects[0], "skeleton_keypoint_confidence")


def test_skeleton_topic_in_a_humble_bag(tmp_path: Path) -> None:
    types = default_typestore().types
    path = tmp_path / "bag"
    topic = "/zed/zed_node/body_trk/skeletons"
    with BagWriter(path, rgb_encoding="rgb8") as w:
        for i in range(4):
            w.write_frame(i / FPS, _rgb(i))
            msg = types["zed_msgs/msg/ObjectsStamped"](header=w.header(i / FPS), objects=[])
            w.write_message(topic, "zed_msgs/msg/ObjectsStamped", i / FPS, msg)
        note = types["std_msgs/msg/String"](data="wizard: approach")
        w.write_message("/wizard/note", "std_msgs/msg/String", 0.1, note)
    with open_recording(path) as rec:
        assert rec.info().streams["skeletons"] == topic
        got = list(rec.messages(topic))
    assert [t for t, _ in got] == pytest.approx([i / FPS for i in range(4)], abs=1e-6)
    assert got[2][1].header.stamp.nanosec > 0 and got[2][1].objects == []
    with open_recording(path) as rec:  # a type outside the pipeline's, no definitions inside
        assert [m.data for _, m in rec.messages("/wizard/note")] == ["wizard: approach"]


def _write_video(
    path: Path, codec: str, pix_fmt: str, n: int = 12, fps: int = 15
) -> list[np.ndarray]:
    frames = []
    with av.open(str(path), "w") as c:
        s = c.add_stream(codec, rate=fps)
        s.width, s.height, s.pix_fmt = 64, 48, pix_fmt
        for i in range(n):
            img = np.zeros((48, 64, 3), np.uint8)
            img[:, i * 4 : i * 4 + 8] = (255, 255, 255)
            frames.append(img)
            for pkt in s.encode(av.VideoFrame.from_ndarray(img, format="rgb24")):
                c.mux(pkt)
        for pkt in s.encode():
            c.mux(pkt)
    return frames


@pytest.mark.parametrize(
    ("name", "codec", "pix_fmt", "fps"),
    [("clip.mp4", "libx264", "yuv420p", 15), ("clip.gif", "gif", "rgb8", 10)],
)
@pytest.mark.parametrize("sidecar", [None, "float32", "uint16"])
def test_video_with_and_without_depth_sidecar(
    tmp_path: Path, name: str, codec: str, pix_fmt: str, fps: int, sidecar: str | None
) -> None:
    # GIF delays are whole centiseconds, so the GIF case runs at 10 fps.
    path = tmp_path / name
    truth = _write_video(path, codec, pix_fmt, fps=fps)
    if sidecar == "float32":
        depth = np.stack([np.full((24, 32), 1.0 + i, np.float32) for i in range(12)])
        depth[:, 0, 0] = np.nan
        np.save(tmp_path / "clip.depth.npy", depth)
    elif sidecar == "uint16":
        depth = np.stack([np.full((24, 32), 1000 * (1 + i), np.uint16) for i in range(12)])
        depth[:, 0, 0] = 0
        np.save(tmp_path / "clip.depth.npy", depth)
    with open_recording(path) as rec:
        assert rec.fps == pytest.approx(fps)
        frames = list(rec.frames())
        info = rec.info()
    assert [f.index for f in frames] == list(range(12))
    assert [f.t_s for f in frames] == pytest.approx([i / fps for i in range(12)], abs=1e-3)
    for f, img in zip(frames, truth, strict=True):
        assert f.rgb.shape == (48, 64, 3)
        # Lossy codecs: the bright bar must be where it was drawn.
        assert np.abs(f.rgb.astype(int) - img.astype(int)).mean() < 12
        if sidecar is None:
            assert f.depth_m is None
        else:
            assert f.depth_m is not None and np.isnan(f.depth_m[0, 0])
            assert f.depth_m[5, 5] == pytest.approx(1.0 + f.index)
    assert info.streams["depth"] == (None if sidecar is None else "clip.depth.npy")


def test_video_explicit_sidecar_and_window(tmp_path: Path) -> None:
    path = tmp_path / "a.mp4"
    _write_video(path, "libx264", "yuv420p", n=30)
    side = tmp_path / "elsewhere.npy"
    np.save(side, np.full((10, 4, 4), 2.0, np.float32))
    with open_recording(path, depth_sidecar=side) as rec:
        frames = list(rec.frames(start_s=0.5, end_s=1.0))
        assert any("sidecar has 10 frames" in n for n in rec.info().notes)
    assert [f.index for f in frames] == list(range(8, 16))
    assert frames[0].depth_m is not None and frames[-1].depth_m is None


def test_writer_rejects_bad_options(tmp_path: Path) -> None:
    from readtheroom.errors import ConfigError, RecordingError

    with pytest.raises(ConfigError, match="rgb_encoding"):
        BagWriter(tmp_path / "x", rgb_encoding="yuv422")
    with pytest.raises(ConfigError, match=r"\.bag"):
        BagWriter(tmp_path / "x", storage="ros1")
    (tmp_path / "exists").mkdir()
    with pytest.raises(RecordingError, match="exists already"):
        BagWriter(tmp_path / "exists")
    # A failure inside the with-block leaves nothing behind.
    with pytest.raises(RuntimeError), BagWriter(tmp_path / "aborted") as w:
        w.write_frame(0.0, _rgb(0))
        raise RuntimeError("boom")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["exists"]


def test_default_topic_constant() -> None:
    assert DEFAULT_RGB_TOPIC == "/zed/zed_node/rgb/image_rect_color"


@pytest.mark.realdata
def test_real_mp4_streams_frames(realdata: Path) -> None:
    with open_recording(realdata / "two_girls_turns.mp4") as rec:
        # The stream says 30 fps (214 frames), whatever realdata/README.md says.
        assert rec.fps == pytest.approx(30.0, rel=0.01)
        assert rec.frame_count == 214
        assert (rec.width_px, rec.height_px) == (1280, 720)
        assert rec.duration_s == pytest.approx(7.1, abs=0.3)
        frames = list(rec.frames(start_s=2.0, end_s=2.5))
    assert [f.index for f in frames] == list(range(60, 76))
    assert frames[0].t_s == pytest.approx(2.0, abs=0.02)
    assert frames[0].rgb.shape == (720, 1280, 3) and frames[0].rgb.std() > 10  # real content
