"""Pose at a working size: the backend sees the frame scaled down, the people come back
in the frame's own pixels.

A 1280x720 or 1080p frame holds more pixels than a pose model uses (MediaPipe crops each
person to 256x256, its face detector looks at 192x192), and resizing, cropping and
converting the large frame cost time on every frame. :class:`WorkingSizePose` scales
each frame to ``width_px`` wide (aspect kept, never enlarged) before the backend runs,
and maps the boxes and keypoints back, so nothing downstream knows the difference.
Backends that do not look at the pixels (``precomputed``, ``zed``: their
``reads_pixels`` is False) are left as they are. A backend's ``depth_radius_px`` is
then in working pixels (a 1280-wide frame at 640: twice the radius in frame pixels).
"""

from __future__ import annotations

import dataclasses

import cv2
import numpy as np

from readtheroom.records import Frame, FramePeople, PersonObservation

from .base import PoseBackend

#: The working width by default: the simulator's (and the trained detector's) 640x360.
DEFAULT_POSE_WIDTH_PX = 640


def reads_pixels(backend: object) -> bool:
    """Whether a backend (or its class) estimates pose from the RGB image."""
    return bool(getattr(backend, "reads_pixels", True))


class WorkingSizePose:
    """``inner`` run on frames at most ``width_px`` wide; its people in frame pixels."""

    def __init__(self, inner: PoseBackend, width_px: int) -> None:
        if width_px < 16:
            raise ValueError(f"working width {width_px} px: use at least 16 (or no working size)")
        self.inner = inner
        self.width_px = width_px
        self.name = inner.name

    def process(self, frame: Frame) -> FramePeople:
        h, w = frame.rgb.shape[:2]
        if w <= self.width_px:
            return self.inner.process(frame)
        size = (self.width_px, max(1, round(h * self.width_px / w)))
        small = cv2.resize(frame.rgb, size, interpolation=cv2.INTER_AREA)
        seen = self.inner.process(dataclasses.replace(frame, rgb=np.asarray(small, np.uint8)))
        sx, sy = w / size[0], h / size[1]
        return dataclasses.replace(seen, people=tuple(_scaled(p, sx, sy) for p in seen.people))

    def reset(self) -> None:
        self.inner.reset()

    def close(self) -> None:
        self.inner.close()


def _scaled(person: PersonObservation, sx: float, sy: float) -> PersonObservation:
    x1, y1, x2, y2 = person.bbox_xyxy_px
    xy = person.keypoints_xy_px * np.array([sx, sy], dtype=person.keypoints_xy_px.dtype)
    return dataclasses.replace(
        person, bbox_xyxy_px=(x1 * sx, y1 * sy, x2 * sx, y2 * sy), keypoints_xy_px=xy
    )


def at_working_size(backend: PoseBackend, width_px: int | None) -> PoseBackend:
    """``backend`` at ``width_px`` (None or 0: the frame's own size)."""
    if not width_px or not reads_pixels(backend):
        return backend
    return WorkingSizePose(backend, width_px)
