"""A bounded ring of recent frames: long enough to cut any clip the gate can ask for,
never growing with the recording's length."""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Iterator

from readtheroom.records import Frame


class FrameRing:
    """Keeps the last ``horizon_s`` seconds of frames (at ``fps``), oldest first."""

    def __init__(self, horizon_s: float, fps: float) -> None:
        if horizon_s <= 0 or fps <= 0:
            raise ValueError("FrameRing needs a positive horizon and fps")
        self.horizon_s = horizon_s
        self.fps = fps
        self._frames: deque[Frame] = deque(maxlen=max(2, math.ceil(horizon_s * fps) + 2))

    def push(self, frame: Frame) -> None:
        self._frames.append(frame)

    def window(self, start_s: float, end_s: float) -> list[Frame]:
        """Frames of the clip ``[start_s, end_s)`` still in the ring (see ``in_clip``)."""
        from readtheroom.stage2.context import in_clip

        return [f for f in self._frames if in_clip(f.t_s, start_s, end_s, self.fps)]

    @property
    def maxlen(self) -> int:
        return self._frames.maxlen or 0

    def __iter__(self) -> Iterator[Frame]:
        return iter(self._frames)

    def __len__(self) -> int:
        return len(self._frames)

    def clear(self) -> None:
        self._frames.clear()
