"""Pose at the detector's rate: on a 30 fps camera, every other frame.

The Stage I detector reads head motion on its own time grid (15 fps, ``GateConfig.fps``);
pose on the frames between its grid points costs as much as on the others and adds
nothing it reads. :class:`PoseAtRate` runs the backend on every ``every``-th frame and
hands the frames between the people last seen (restamped), so a clip's boxes do not
blink and the gate, sampling its grid at the pose frames, sees what pose saw there.
``every`` is the whole number of frames per grid step, rounded down: pose never runs
slower than the grid, to within 1% (a 25 fps video keeps pose on every frame, a 29.97
fps one gets it on every other).
"""

from __future__ import annotations

import dataclasses
import math

from readtheroom.records import Frame, FramePeople

from .base import PoseBackend
from .working_size import reads_pixels


def frames_per_pose(fps: float, pose_fps: float | None) -> int:
    """How many frames one pose result covers (1: every frame; ``pose_fps`` 0 or None)."""
    if not pose_fps or fps <= 0:
        return 1
    # within 1% counts as whole: a 29.97 fps camera is a 30 fps one (pose at 14.99 fps)
    return max(1, math.floor(fps / pose_fps + 0.01))


class PoseAtRate:
    """``inner`` on every ``every``-th frame; the frames between get its last people."""

    def __init__(self, inner: PoseBackend, every: int) -> None:
        if every < 1:
            raise ValueError(f"pose every {every} frames: use 1 or more")
        self.inner, self.every, self.name = inner, every, inner.name
        self._seen = 0
        self._last: FramePeople | None = None

    def process(self, frame: Frame) -> FramePeople:
        if self._last is None or self._seen % self.every == 0:
            self._last = self.inner.process(frame)
            self._seen = 0
        self._seen += 1
        return dataclasses.replace(self._last, frame_index=frame.index, t_s=frame.t_s)

    def reset(self) -> None:
        self._seen, self._last = 0, None
        self.inner.reset()

    def close(self) -> None:
        self.inner.close()


def at_rate(backend: PoseBackend, fps: float, pose_fps: float | None) -> PoseBackend:
    """``backend`` run at about ``pose_fps`` on a ``fps`` stream (stored keypoints: as is)."""
    every = frames_per_pose(fps, pose_fps)
    if every == 1 or not reads_pixels(backend):
        return backend
    return PoseAtRate(backend, every)
