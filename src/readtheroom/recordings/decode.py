"""Decode ROS image, depth, twist and audio messages into numpy arrays and records.

The functions read only field names shared by rosbags' message classes and live rclpy
messages (``encoding``, ``height``, ``width``, ``step``, ``is_bigendian``, ``data``,
``format``), so the ROS 2 node reuses them on messages it receives.
"""

from __future__ import annotations

from typing import Any

import cv2
import numpy as np
import numpy.typing as npt

from readtheroom.errors import RecordingError
from readtheroom.records import AudioChunk, FloatArray, ImageArray, Twist

IMAGE = "sensor_msgs/msg/Image"
COMPRESSED_IMAGE = "sensor_msgs/msg/CompressedImage"
IMAGE_TYPES = (IMAGE, COMPRESSED_IMAGE)
TWIST = "geometry_msgs/msg/Twist"
TWIST_STAMPED = "geometry_msgs/msg/TwistStamped"
TWIST_TYPES = (TWIST, TWIST_STAMPED)

# encoding -> (channels, cv2 conversion to RGB or None when already RGB).
_RAW_RGB: dict[str, tuple[int, int | None]] = {
    "rgb8": (3, None),
    "bgr8": (3, cv2.COLOR_BGR2RGB),
    "rgba8": (4, cv2.COLOR_RGBA2RGB),
    "bgra8": (4, cv2.COLOR_BGRA2RGB),
    "mono8": (1, cv2.COLOR_GRAY2RGB),
    "8uc1": (1, cv2.COLOR_GRAY2RGB),
    "8uc3": (3, cv2.COLOR_BGR2RGB),  # OpenCV's default channel order
    "8uc4": (4, cv2.COLOR_BGRA2RGB),
}
RGB_ENCODINGS: tuple[str, ...] = (
    "bgr8",
    "rgb8",
    "bgra8",
    "rgba8",
    "mono8",
    "8UC1",
    "8UC3",
    "8UC4",
    "CompressedImage jpeg",
    "CompressedImage png",
)
DEPTH_ENCODINGS: tuple[str, ...] = ("32FC1 (metres)", "16UC1 (millimetres)", "mono16 (mm)")


def _as_bytes(data: Any) -> npt.NDArray[np.uint8]:
    """``data`` as a flat uint8 array without copying when it already is one."""
    if isinstance(data, np.ndarray):
        return data.view(np.uint8).reshape(-1)
    return np.frombuffer(bytes(data), dtype=np.uint8)


def _rows(msg: Any, bytes_per_px: int, what: str) -> npt.NDArray[np.uint8]:
    """The image bytes as ``height x width*bytes_per_px``, honouring row padding (step)."""
    h, w = int(msg.height), int(msg.width)
    step = int(msg.step) or w * bytes_per_px
    buf = _as_bytes(msg.data)
    if h <= 0 or w <= 0 or step < w * bytes_per_px or buf.size < h * step:
        raise RecordingError(
            f"{what}: image data does not match its header "
            f"({w}x{h}, step {step}, {buf.size} bytes); the message is corrupt"
        )
    return buf[: h * step].reshape(h, step)[:, : w * bytes_per_px]


def decode_image(msg: Any, msgtype: str, *, topic: str = "image") -> ImageArray:
    """A sensor_msgs Image or CompressedImage as ``H x W x 3`` uint8 RGB.

    Raises :class:`RecordingError` naming ``topic`` for an unsupported encoding.
    """
    if msgtype == COMPRESSED_IMAGE or not hasattr(msg, "encoding"):
        buf = _as_bytes(msg.data)
        img = cv2.imdecode(buf, cv2.IMREAD_UNCHANGED) if buf.size else None
        if img is None:
            raise RecordingError(
                f"{topic}: cannot decode CompressedImage (format {msg.format!r}); "
                f"supported: {', '.join(RGB_ENCODINGS)}"
            )
        if img.dtype != np.uint8:  # a 16-bit PNG: keep the high byte
            img = (img.astype(np.uint16) >> 8).astype(np.uint8)
        if img.ndim == 2:
            return np.ascontiguousarray(cv2.cvtColor(img, cv2.COLOR_GRAY2RGB))
        code = cv2.COLOR_BGRA2RGB if img.shape[2] == 4 else cv2.COLOR_BGR2RGB
        return np.ascontiguousarray(cv2.cvtColor(img, code))
    enc = str(msg.encoding)
    spec = _RAW_RGB.get(enc.lower())
    if spec is None:
        raise RecordingError(
            f"{topic}: unsupported image encoding {enc!r}; supported: "
            f"{', '.join(RGB_ENCODINGS)} (record the camera in one of them)"
        )
    channels, conversion = spec
    rows = _rows(msg, channels, topic)
    img = rows.reshape(int(msg.height), int(msg.width), channels)
    if conversion is None:
        return np.ascontiguousarray(img)
    return np.ascontiguousarray(cv2.cvtColor(img, conversion))


def decode_depth(msg: Any, msgtype: str = IMAGE, *, topic: str = "depth") -> FloatArray:
    """A depth image as ``H x W`` float32 metres, NaN where there is no reading.

    32FC1 is metres (the ZED's depth_registered); 16UC1/mono16 is millimetres. NaN,
    +-inf, zero and negative values all mean "no reading".
    """
    if msgtype == COMPRESSED_IMAGE or not hasattr(msg, "encoding"):
        return _decode_compressed_depth(msg, topic)
    enc = str(msg.encoding)
    big = bool(getattr(msg, "is_bigendian", False))
    if enc.upper() == "32FC1":
        rows = _rows(msg, 4, topic)
        arr = np.ascontiguousarray(rows).view(">f4" if big else "<f4")
        out = arr.astype(np.float32, copy=True)
    elif enc.upper() in ("16UC1", "MONO16"):
        rows = _rows(msg, 2, topic)
        mm = np.ascontiguousarray(rows).view(">u2" if big else "<u2")
        out = mm.astype(np.float32) * np.float32(0.001)
    else:
        raise RecordingError(
            f"{topic}: unsupported depth encoding {enc!r}; supported: "
            f"{', '.join(DEPTH_ENCODINGS)} (pass another topic with --depth-topic)"
        )
    out[~np.isfinite(out) | (out <= 0)] = np.nan
    return out


def _decode_compressed_depth(msg: Any, topic: str) -> FloatArray:
    """image_transport's compressedDepth: a 12-byte config header, then a PNG."""
    fmt = str(getattr(msg, "format", ""))
    buf = _as_bytes(msg.data)
    if "compresseddepth" not in fmt.lower() or buf.size <= 12:
        raise RecordingError(
            f"{topic}: unsupported compressed depth format {fmt!r}; supported: "
            f"{', '.join(DEPTH_ENCODINGS)} or compressedDepth png"
        )
    img = cv2.imdecode(buf[12:], cv2.IMREAD_UNCHANGED)
    if img is None:
        raise RecordingError(f"{topic}: cannot decode compressedDepth PNG; the message is corrupt")
    if fmt.split(";")[0].strip().upper() == "32FC1":
        quant_a, quant_b = np.frombuffer(buf[4:12].tobytes(), "<f4")
        raw = img.astype(np.float32)
        with np.errstate(divide="ignore"):
            out = np.where(raw > 0, quant_a / (raw - quant_b), np.nan).astype(np.float32)
    else:
        out = img.astype(np.float32) * np.float32(0.001)
    out[~np.isfinite(out) | (out <= 0)] = np.nan
    return out


def decode_twist(msg: Any) -> Twist:
    """geometry_msgs Twist or TwistStamped as a :class:`Twist`."""
    tw = getattr(msg, "twist", msg)
    return Twist(
        linear_x_mps=float(tw.linear.x),
        linear_y_mps=float(tw.linear.y),
        linear_z_mps=float(tw.linear.z),
        angular_x_radps=float(tw.angular.x),
        angular_y_radps=float(tw.angular.y),
        angular_z_radps=float(tw.angular.z),
    )


def decode_audio(
    msg: Any, t_s: float, *, sample_rate_hz: int = 16000, channels: int = 1
) -> AudioChunk:
    """audio_common_msgs AudioData (or AudioDataStamped): uint8 bytes of int16 LE PCM."""
    data = getattr(getattr(msg, "audio", None), "data", None)
    buf = _as_bytes(msg.data if data is None else data)
    n = buf.size - buf.size % 2
    samples = np.frombuffer(buf[:n].tobytes(), dtype="<i2").astype(np.int16)
    return AudioChunk(t_s=t_s, samples=samples, sample_rate_hz=sample_rate_hz, channels=channels)


def stamp_ns(msg: Any) -> int:
    """header.stamp in ns, or 0 when the message has no header or a zero stamp."""
    header = getattr(msg, "header", None)
    if header is None:
        return 0
    stamp = header.stamp
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)
