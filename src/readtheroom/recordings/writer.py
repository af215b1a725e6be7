"""Write robot recordings as real ROS bags (sqlite3, MCAP, ROS 1) with rosbags.

The simulator and the tests use :class:`BagWriter`. Streams mirror the paper's robot: the
ZED's RGB (raw or image_transport-compressed) and 32FC1 depth, the wizard's /cmd_vel and
the ReSpeaker's audio_common AudioData. Every message's header stamp and log time are
``EPOCH_NS + t_s``. sqlite3 bags are written Humble-style by default (rosbag2 schema 3,
metadata version 5, no embedded message definitions), which is what the paper's robot
records and what forces the reader onto its default typestore.

A bag is assembled in a hidden sibling directory and renamed into place on success, so a
crash never leaves a half-written bag at ``path``.
"""

from __future__ import annotations

import logging
import shutil
import sqlite3
import uuid
from pathlib import Path
from types import TracebackType
from typing import Any, Literal

import cv2
import numpy as np
import numpy.typing as npt
import yaml
from rosbags.interfaces import Connection
from rosbags.rosbag1 import Writer as Writer1
from rosbags.rosbag2 import Writer as Writer2
from rosbags.rosbag2.enums import CompressionFormat, CompressionMode, StoragePlugin

from readtheroom.errors import ConfigError, RecordingError
from readtheroom.records import Twist

from .decode import COMPRESSED_IMAGE, IMAGE, TWIST
from .typestore import AUDIO_DATA, AUDIO_INFO, default_typestore

log = logging.getLogger(__name__)

DEFAULT_RGB_TOPIC = "/zed/zed_node/rgb/image_rect_color"
DEFAULT_DEPTH_TOPIC = "/zed/zed_node/depth/depth_registered"
DEFAULT_TWIST_TOPIC = "/cmd_vel"
DEFAULT_AUDIO_TOPIC = "/audio/audio"
# 2023-11-14T22:13:20Z: a fixed, plausible ROS time so bags are reproducible.
EPOCH_NS = 1_700_000_000 * 1_000_000_000

Storage = Literal["sqlite3", "mcap", "ros1"]
STORAGES: tuple[str, ...] = ("sqlite3", "mcap", "ros1")
RGB_WRITE_ENCODINGS: tuple[str, ...] = ("jpeg", "png", "bgr8", "rgb8", "bgra8", "rgba8", "mono8")
DEPTH_WRITE_ENCODINGS: tuple[str | None, ...] = ("32FC1", "16UC1", None)
_COMPRESSIONS: dict[str, tuple[str | None, ...]] = {
    "sqlite3": (None, "zstd"),
    "mcap": (None, "zstd"),
    "ros1": (None, "bz2"),
}
_RAW_CONVERSIONS: dict[str, tuple[int | None, int]] = {
    "rgb8": (None, 3),
    "bgr8": (cv2.COLOR_RGB2BGR, 3),
    "rgba8": (cv2.COLOR_RGB2RGBA, 4),
    "bgra8": (cv2.COLOR_RGB2BGRA, 4),
    "mono8": (cv2.COLOR_RGB2GRAY, 1),
}


def _choice(name: str, value: object, allowed: tuple[Any, ...]) -> None:
    if value not in allowed:
        raise ConfigError(f"BagWriter {name}={value!r}; choose one of {list(allowed)}")


class BagWriter:
    """Write frames, depth, twist and audio into a new ROS bag at ``path``.

    ``path`` is the bag folder for sqlite3/MCAP (it will hold metadata.yaml) and a
    ``.bag`` file for ROS 1; it must not exist. Use as a context manager. Compressed RGB
    goes to ``<rgb_topic>/compressed`` as sensor_msgs/msg/CompressedImage, the
    image_transport convention. ``compression="zstd"`` compresses each message (sqlite3)
    or each chunk (MCAP); ROS 1 offers ``"bz2"`` chunks.
    """

    def __init__(
        self,
        path: str | Path,
        *,
        storage: Storage = "sqlite3",
        rgb_encoding: str = "jpeg",
        depth_encoding: str | None = "32FC1",
        rgb_topic: str = DEFAULT_RGB_TOPIC,
        depth_topic: str = DEFAULT_DEPTH_TOPIC,
        twist_topic: str = DEFAULT_TWIST_TOPIC,
        audio_topic: str = DEFAULT_AUDIO_TOPIC,
        jpeg_quality: int = 80,
        embed_definitions: bool = False,
        compression: str | None = None,
        audio_sample_rate_hz: int = 16000,
    ) -> None:
        _choice("storage", storage, STORAGES)
        _choice("rgb_encoding", rgb_encoding, RGB_WRITE_ENCODINGS)
        _choice("depth_encoding", depth_encoding, DEPTH_WRITE_ENCODINGS)
        _choice("compression", compression, _COMPRESSIONS[storage])
        self.path = Path(path)
        if storage == "ros1" and self.path.suffix != ".bag":
            raise ConfigError(f"{self.path}: a ROS 1 bag must be a file ending in .bag")
        if self.path.exists():
            raise RecordingError(f"{self.path} exists already; remove it or choose a new path")
        self.storage = storage
        self.rgb_encoding = rgb_encoding
        self.depth_encoding = depth_encoding
        self.rgb_topic = rgb_topic + ("/compressed" if rgb_encoding in ("jpeg", "png") else "")
        self.depth_topic = depth_topic
        self.twist_topic = twist_topic
        self.audio_topic = audio_topic
        self.jpeg_quality = int(jpeg_quality)
        self.embed_definitions = embed_definitions
        self.compression = compression
        self.audio_sample_rate_hz = int(audio_sample_rate_hz)
        self._store = default_typestore()
        self._types = self._store.types
        self._tmp = self.path.with_name(f".{self.path.name}.{uuid.uuid4().hex[:8]}.tmp")
        self._writer: Writer1 | Writer2 | None = None
        self._conns: dict[str, Connection] = {}
        self.counts: dict[str, int] = {}

    # -- lifecycle -------------------------------------------------------------------
    def open(self) -> BagWriter:
        self.path.parent.mkdir(parents=True, exist_ok=True)
        if self.storage == "ros1":
            w1 = Writer1(self._tmp)
            if self.compression == "bz2":
                w1.set_compression(Writer1.CompressionFormat.BZ2)
            self._writer = w1
        else:
            plugin = StoragePlugin.SQLITE3 if self.storage == "sqlite3" else StoragePlugin.MCAP
            w2 = Writer2(self._tmp, version=9, storage_plugin=plugin)
            if self.compression == "zstd":
                mode = (
                    CompressionMode.MESSAGE
                    if self.storage == "sqlite3"
                    else CompressionMode.STORAGE
                )
                w2.set_compression(mode, CompressionFormat.ZSTD)
            self._writer = w2
        self._writer.open()
        return self

    def close(self) -> None:
        writer, self._writer = self._writer, None
        if writer is None:
            return
        writer.close()
        if self.storage == "sqlite3" and not self.embed_definitions:
            self._make_humble()
        if self.storage != "ros1":
            # The storage file is named after the folder; keep it consistent after renaming.
            for f in self._tmp.iterdir():
                if f.name.startswith(self._tmp.name):
                    f.rename(self._tmp / f.name.replace(self._tmp.name, self.path.name, 1))
            meta = self._tmp / "metadata.yaml"
            meta.write_text(meta.read_text().replace(self._tmp.name, self.path.name))
        self._tmp.rename(self.path)

    def abort(self) -> None:
        writer, self._writer = self._writer, None
        if writer is not None:
            try:
                writer.abort()
            except Exception:  # the bag is being thrown away anyway
                log.debug("abort of %s failed", self._tmp, exc_info=True)
        if self._tmp.is_dir():
            shutil.rmtree(self._tmp, ignore_errors=True)
        elif self._tmp.exists():
            self._tmp.unlink()

    def __enter__(self) -> BagWriter:
        return self.open()

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        if exc_type is None:
            self.close()
        else:
            self.abort()

    # -- streams ---------------------------------------------------------------------
    def write_frame(
        self,
        t_s: float,
        rgb: npt.NDArray[np.uint8],
        depth_m: npt.NDArray[np.floating] | None = None,
    ) -> None:
        """One camera frame (``H x W x 3`` uint8 RGB), with its depth if given."""
        rgb = np.asarray(rgb)
        if rgb.ndim != 3 or rgb.shape[2] != 3 or rgb.dtype != np.uint8:
            raise ConfigError(f"write_frame: rgb must be HxWx3 uint8, got {rgb.shape} {rgb.dtype}")
        header = self._header(t_s, "zed_left_camera_optical_frame")
        if self.rgb_encoding in ("jpeg", "png"):
            bgr = cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR)
            if self.rgb_encoding == "jpeg":
                ok, buf = cv2.imencode(".jpg", bgr, [cv2.IMWRITE_JPEG_QUALITY, self.jpeg_quality])
            else:
                ok, buf = cv2.imencode(".png", bgr, [cv2.IMWRITE_PNG_COMPRESSION, 1])
            assert ok
            msg = self._types[COMPRESSED_IMAGE](
                header=header,
                format=f"bgr8; {self.rgb_encoding} compressed bgr8",
                data=buf.reshape(-1),
            )
            self._write(self.rgb_topic, COMPRESSED_IMAGE, t_s, msg)
        else:
            code, channels = _RAW_CONVERSIONS[self.rgb_encoding]
            img = rgb if code is None else cv2.cvtColor(rgb, code)
            h, w = rgb.shape[:2]
            msg = self._types[IMAGE](
                header=header,
                height=h,
                width=w,
                encoding=self.rgb_encoding,
                is_bigendian=0,
                step=w * channels,
                data=np.ascontiguousarray(img).reshape(-1),
            )
            self._write(self.rgb_topic, IMAGE, t_s, msg)
        if depth_m is not None:
            self.write_depth(t_s, depth_m)

    def write_depth(self, t_s: float, depth_m: npt.NDArray[np.floating]) -> None:
        """One depth image, ``H x W`` metres (NaN = no reading), any resolution."""
        if self.depth_encoding is None:
            raise ConfigError("write_depth: this BagWriter was made with depth_encoding=None")
        depth = np.asarray(depth_m, dtype=np.float32)
        if depth.ndim != 2:
            raise ConfigError(f"write_depth: depth must be HxW, got shape {depth.shape}")
        h, w = depth.shape
        if self.depth_encoding == "32FC1":
            data = np.ascontiguousarray(depth, dtype="<f4").view(np.uint8).reshape(-1)
            step = 4 * w
        else:
            mm = np.where(np.isfinite(depth) & (depth > 0), np.rint(depth * 1000.0), 0)
            data = np.clip(mm, 0, 65535).astype("<u2").view(np.uint8).reshape(-1)
            step = 2 * w
        msg = self._types[IMAGE](
            header=self._header(t_s, "zed_left_camera_optical_frame"),
            height=h,
            width=w,
            encoding=self.depth_encoding,
            is_bigendian=0,
            step=step,
            data=data,
        )
        self._write(self.depth_topic, IMAGE, t_s, msg)

    def write_twist(self, t_s: float, twist: Twist) -> None:
        """One velocity command as geometry_msgs/msg/Twist (no header: log time only)."""
        vec = self._types["geometry_msgs/msg/Vector3"]
        msg = self._types[TWIST](
            linear=vec(x=twist.linear_x_mps, y=twist.linear_y_mps, z=twist.linear_z_mps),
            angular=vec(x=twist.angular_x_radps, y=twist.angular_y_radps, z=twist.angular_z_radps),
        )
        self._write(self.twist_topic, TWIST, t_s, msg)

    def write_audio(self, t_s: float, samples: npt.NDArray[np.int16]) -> None:
        """One chunk of int16 mono PCM as audio_common_msgs/msg/AudioData."""
        if self.audio_topic not in self._conns:
            info = self._types[AUDIO_INFO](
                channels=1,
                sample_rate=self.audio_sample_rate_hz,
                sample_format="S16LE",
                bitrate=16 * self.audio_sample_rate_hz,
                coding_format="wave",
            )
            self._write(self.audio_topic + "_info", AUDIO_INFO, t_s, info)
        pcm = np.ascontiguousarray(np.asarray(samples, dtype="<i2")).view(np.uint8).reshape(-1)
        self._write(self.audio_topic, AUDIO_DATA, t_s, self._types[AUDIO_DATA](data=pcm))

    def write_message(self, topic: str, msgtype: str, t_s: float, msg: Any) -> None:
        """Any other message (e.g. zed_msgs/msg/ObjectsStamped), built from
        ``default_typestore().types[msgtype]``; log time ``EPOCH_NS + t_s``."""
        self._write(topic, msgtype, t_s, msg)

    def header(self, t_s: float, frame_id: str = "") -> Any:
        """A std_msgs/Header stamped ``EPOCH_NS + t_s``, for :meth:`write_message`."""
        return self._header(t_s, frame_id)

    # -- internals -------------------------------------------------------------------
    def _header(self, t_s: float, frame_id: str) -> Any:
        ns = _time_ns(t_s)
        stamp = self._types["builtin_interfaces/msg/Time"](
            sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000
        )
        return self._types["std_msgs/msg/Header"](stamp=stamp, frame_id=frame_id)

    def _write(self, topic: str, msgtype: str, t_s: float, msg: Any) -> None:
        if self._writer is None:
            raise RecordingError(f"{self.path}: BagWriter is not open; use it as a context manager")
        conn = self._conns.get(topic)
        if conn is None:
            conn = self._writer.add_connection(topic, msgtype, typestore=self._store)
            self._conns[topic] = conn
        if isinstance(self._writer, Writer1):
            raw = self._store.serialize_ros1(msg, msgtype)
        else:
            raw = self._store.serialize_cdr(msg, msgtype)
        self._writer.write(conn, _time_ns(t_s), raw)
        self.counts[topic] = self.counts.get(topic, 0) + 1

    def _make_humble(self) -> None:
        """Rewrite the bag as ROS 2 Humble records it: no message definitions stored."""
        (db,) = self._tmp.glob("*.db3")
        con = sqlite3.connect(db)
        try:
            con.executescript(
                "DROP TABLE message_definitions;"
                "UPDATE schema SET schema_version = 3, ros_distro = 'humble';"
                "DELETE FROM metadata;"
            )
            con.commit()
        finally:
            con.close()
        meta_path = self._tmp / "metadata.yaml"
        meta = yaml.safe_load(meta_path.read_text())
        info = meta["rosbag2_bagfile_information"]
        info["version"] = 5
        for key in ("custom_data", "ros_distro"):
            info.pop(key, None)
        for topic in info["topics_with_message_count"]:
            topic["topic_metadata"].pop("type_description_hash", None)
        meta_path.write_text(yaml.safe_dump(meta, sort_keys=False))


def _time_ns(t_s: float) -> int:
    return EPOCH_NS + round(float(t_s) * 1e9)
