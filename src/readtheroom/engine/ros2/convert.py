"""ROS 2 messages <-> readtheroom records, without importing rclpy.

Everything here works on duck-typed message objects (anything with the fields of
sensor_msgs/Image, builtin_interfaces/Time, ...), so it is tested without ROS installed and
works the same on the messages rclpy delivers and on the ones rosbags deserialises.
Decoding the pixels is :mod:`readtheroom.recordings`' job; this module only pairs, clocks
and assembles.
"""

from __future__ import annotations

import array
import json
import logging
from collections import deque
from dataclasses import dataclass
from typing import Any, Generic, TypeVar

import numpy as np

from readtheroom.records import Decision, FloatArray, Frame, ImageArray, Twist

logger = logging.getLogger(__name__)

R = TypeVar("R")
D = TypeVar("D")


def stamp_s(stamp: Any) -> float:
    """builtin_interfaces/Time -> seconds."""
    return float(stamp.sec) + 1e-9 * float(stamp.nanosec)


@dataclass(frozen=True, slots=True)
class Paired(Generic[R, D]):
    """One RGB message and the depth message that goes with it (or none)."""

    stamp_s: float
    rgb: R
    depth: D | None


class StampPairer(Generic[R, D]):
    """Pairs each RGB message with a depth message by header stamp, as the bag reader does.

    The rule is :mod:`readtheroom.recordings.bag`'s, so the node and an offline run see
    the same frames: an RGB at ``t`` gets the latest depth stamped at or before
    ``t + half_period_s``, if that depth is at most ``max_age_s`` old (a 5 Hz depth
    stream thus serves three 15 fps frames). Streaming: ``add_rgb`` / ``add_depth``
    return the pairs that became final, in RGB order. An RGB is final once a depth
    stamped after ``t - half_period_s`` has arrived (depth comes in stamp order, so no
    better one can follow), or once the newest stamp seen is ``max_wait_s`` past ``t``
    (a late or dead depth topic costs that much latency, never memory: both queues are
    bounded). With ``use_depth=False`` every RGB goes out at once.
    """

    def __init__(
        self,
        *,
        use_depth: bool = True,
        half_period_s: float = 0.5 / 15.0,
        max_age_s: float = 1.0,
        max_wait_s: float = 0.3,
        max_pending: int = 64,
    ) -> None:
        self.use_depth = use_depth
        self.half_period_s = half_period_s
        self.max_age_s = max_age_s
        self.max_wait_s = max_wait_s
        self.max_pending = max_pending
        self.reset()

    def reset(self) -> None:
        self._rgb: deque[tuple[float, R]] = deque()
        self._depth: deque[tuple[float, D]] = deque(maxlen=self.max_pending)
        self._current: tuple[float, D] | None = None  # the latest depth handed out
        self._newest_s = float("-inf")
        self._newest_depth_s = float("-inf")

    def add_rgb(self, t_s: float, rgb: R) -> list[Paired[R, D]]:
        if not self.use_depth:
            return [Paired(t_s, rgb, None)]
        self._rgb.append((t_s, rgb))
        self._newest_s = max(self._newest_s, t_s)
        out = self._release()
        while len(self._rgb) > self.max_pending:  # depth far behind: give up on the oldest
            out.append(self._emit_head())
        return out

    def add_depth(self, t_s: float, depth: D) -> list[Paired[R, D]]:
        if not self.use_depth:
            return []
        self._depth.append((t_s, depth))
        self._newest_s = max(self._newest_s, t_s)
        self._newest_depth_s = max(self._newest_depth_s, t_s)
        return self._release()

    def flush(self) -> list[Paired[R, D]]:
        """Everything still waiting, paired as well as it can be now (end of stream)."""
        out = []
        while self._rgb:
            out.append(self._emit_head())
        return out

    def _release(self) -> list[Paired[R, D]]:
        out: list[Paired[R, D]] = []
        while self._rgb:
            t_s = self._rgb[0][0]
            final = self._newest_depth_s > t_s - self.half_period_s
            if not final and self._newest_s - t_s < self.max_wait_s:
                break
            out.append(self._emit_head())
        return out

    def _emit_head(self) -> Paired[R, D]:
        t_s, rgb = self._rgb.popleft()
        limit = t_s + self.half_period_s
        while self._depth and self._depth[0][0] <= limit:
            self._current = self._depth.popleft()
        depth = None
        if self._current is not None and t_s - self._current[0] <= self.max_age_s:
            depth = self._current[1]
        return Paired(t_s, rgb, depth)


class FrameClock:
    """Header stamps -> frame index and ``t_s`` relative to the first frame.

    A stamp that does not move forward (a duplicate, a reordered message, a bag played
    again from its start) is refused: the engine's windows assume time increases.
    """

    def __init__(self) -> None:
        self.reset()

    def reset(self) -> None:
        self.t0_s: float | None = None
        self._last_s = float("-inf")
        self._index = 0

    def tick(self, stamp_s: float) -> tuple[int, float] | None:
        if stamp_s <= self._last_s:
            return None
        if self.t0_s is None:
            self.t0_s = stamp_s
        self._last_s = stamp_s
        index = self._index
        self._index += 1
        return index, stamp_s - self.t0_s


def make_frame(
    index: int,
    t_s: float,
    rgb: ImageArray,
    depth_m: FloatArray | None,
    twist: Twist | None,
) -> Frame:
    # Depth keeps its own resolution, as in frames read from a bag: perception scales
    # pixel coordinates, and resampling here would make the node differ from offline runs.
    return Frame(index=index, t_s=t_s, rgb=rgb, depth_m=depth_m, twist=twist)


def image_fields(rgb: ImageArray) -> dict[str, Any]:
    """The fields of a sensor_msgs/Image (rgb8) holding ``rgb``, header excluded."""
    if rgb.ndim != 3 or rgb.shape[2] != 3 or rgb.dtype != np.uint8:
        raise ValueError(f"expected an HxWx3 uint8 RGB image, got {rgb.shape} {rgb.dtype}")
    height, width = int(rgb.shape[0]), int(rgb.shape[1])
    # array('B') is what rclpy stores uint8[] as; handing it bytes would copy per element.
    data = array.array("B")
    data.frombytes(np.ascontiguousarray(rgb).data)
    return {
        "height": height,
        "width": width,
        "encoding": "rgb8",
        "is_bigendian": 0,
        "step": 3 * width,
        "data": data,
    }


def decision_json(decision: Decision, t0_s: float | None) -> str:
    """The JSON published on the decision topic: ``Decision.to_dict()`` plus ``stamp_s``,
    the decision time on the ROS clock (header stamps), so a consumer need not know t0."""
    payload = decision.to_dict()
    payload["stamp_s"] = None if t0_s is None else t0_s + decision.t_s
    return json.dumps(payload, sort_keys=True)
