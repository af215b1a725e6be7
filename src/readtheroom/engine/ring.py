"""A bounded ring of recent frames: long enough to cut any clip the gate can ask for,
never growing with the recording's length.

The ring holds the recording's last 8.5 s (``EngineConfig.horizon_s``) at the run's
processing rate (15 fps by default, ``EngineConfig.pose_fps``): at 30 fps (``--pose-fps
0``) and the clips' 960x540, 255 RGB frames are 396 MB, the largest block of a run's memory. So
frames are kept as YUV 4:2:0 (:class:`PackedFrame`, half the bytes): the clips are H.264
in 4:2:0, so the colour resolution dropped here is the one their encoder drops anyway.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Iterator
from dataclasses import dataclass

import cv2
import numpy as np

from readtheroom.records import FloatArray, Frame, ImageArray


@dataclass(frozen=True)
class PackedFrame:
    """A frame's picture as I420 (``1.5 H x W`` uint8: Y, then U and V at half size)."""

    index: int
    t_s: float
    i420: ImageArray

    depth_m: FloatArray | None = None  # the ring keeps no depth (no clip shows it)

    @property
    def width_px(self) -> int:
        return int(self.i420.shape[1])

    @property
    def height_px(self) -> int:
        return int(self.i420.shape[0]) * 2 // 3

    def unpack(self) -> Frame:
        rgb = np.asarray(cv2.cvtColor(self.i420, cv2.COLOR_YUV2RGB_I420), np.uint8)
        return Frame(index=self.index, t_s=self.t_s, rgb=rgb)


#: What the ring holds: a packed frame, or a frame whose odd size I420 cannot hold.
RingFrame = Frame | PackedFrame


def pack(frame: Frame) -> RingFrame:
    """``frame`` as the ring keeps it (its depth, twist and audio are dropped)."""
    h, w = frame.rgb.shape[:2]
    if h % 2 or w % 2 or frame.rgb.ndim != 3:
        return Frame(index=frame.index, t_s=frame.t_s, rgb=frame.rgb)
    i420 = np.asarray(cv2.cvtColor(frame.rgb, cv2.COLOR_RGB2YUV_I420), np.uint8)
    return PackedFrame(index=frame.index, t_s=frame.t_s, i420=i420)


def unpack(frame: RingFrame) -> Frame:
    return frame.unpack() if isinstance(frame, PackedFrame) else frame


class FrameRing:
    """Keeps the last ``horizon_s`` seconds of frames (at ``fps``), oldest first."""

    def __init__(self, horizon_s: float, fps: float) -> None:
        if horizon_s <= 0 or fps <= 0:
            raise ValueError("FrameRing needs a positive horizon and fps")
        self.horizon_s = horizon_s
        self.fps = fps
        self._frames: deque[RingFrame] = deque(maxlen=max(2, math.ceil(horizon_s * fps) + 2))

    def push(self, frame: RingFrame) -> None:
        self._frames.append(frame)

    def window(self, start_s: float, end_s: float) -> list[RingFrame]:
        """Frames of the clip ``[start_s, end_s)`` still in the ring (see ``in_clip``)."""
        from readtheroom.stage2.context import in_clip

        return [f for f in self._frames if in_clip(f.t_s, start_s, end_s, self.fps)]

    @property
    def maxlen(self) -> int:
        return self._frames.maxlen or 0

    def __iter__(self) -> Iterator[RingFrame]:
        return iter(self._frames)

    def __len__(self) -> int:
        return len(self._frames)

    def clear(self) -> None:
        self._frames.clear()
