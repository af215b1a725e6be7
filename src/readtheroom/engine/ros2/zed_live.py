"""ZED skeletons from a live zed_msgs/ObjectsStamped topic, as a pose backend.

The offline ``zed`` backend (:mod:`readtheroom.perception.zed_backend`) reads the
skeletons from the bag; live, the node hands each received message to
:meth:`LiveZedPose.add` and the engine asks :meth:`LiveZedPose.process` for a frame's
people: the message whose stamp is nearest the frame's, within half a frame period, of
those received so far, converted by the offline backend's ``frame_people_from_zed``. A frame whose message
comes later than the frame itself (the ZED wrapper publishes skeletons after the image)
gets it only if it arrived before the frame was processed: the depth pairing usually
holds the frame long enough. No rclpy here.
"""

from __future__ import annotations

from collections import deque
from typing import Any

from readtheroom.perception.zed_backend import frame_people_from_zed, nearest_index
from readtheroom.records import Frame, FramePeople


class LiveZedPose:
    """Pose backend over received ObjectsStamped messages. ``t0_s`` is the node's frame
    clock origin (the first frame's stamp): frames' ``t_s`` count from it."""

    name = "zed"

    def __init__(
        self,
        *,
        max_dt_s: float,
        keep: int = 64,
        body_format: str | None = None,
        depth_radius_px: float = 8.0,
    ) -> None:
        self.max_dt_s = max_dt_s
        self.body_format = body_format
        self.depth_radius_px = depth_radius_px
        self.t0_s: float | None = None
        self._msgs: deque[tuple[float, Any]] = deque(maxlen=keep)  # (stamp_s, message)
        self.received = 0

    def add(self, stamp_s: float, msg: Any) -> None:
        self.received += 1
        if self._msgs and stamp_s < self._msgs[-1][0]:
            return  # out of order: the ZED publishes in stamp order, a replay may not
        self._msgs.append((stamp_s, msg))

    def process(self, frame: Frame) -> FramePeople:
        if self.t0_s is None or not self._msgs:
            return FramePeople(frame_index=frame.index, t_s=frame.t_s)
        stamps = [t for t, _ in self._msgs]
        # a little slack: stamps and t_s pass through float seconds on both sides
        i = nearest_index(stamps, self.t0_s + frame.t_s, self.max_dt_s + 1e-6)
        msg = None if i is None else self._msgs[i][1]
        return frame_people_from_zed(msg, frame, self.body_format, self.depth_radius_px)

    def reset(self) -> None:
        """The SDK fixed the ids; nothing to forget."""

    def close(self) -> None:
        self._msgs.clear()
