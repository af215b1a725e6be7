"""Keypoints from a keypoints Parquet file (the simulator's output, or a user's export).

Serves the stored people of each frame by frame index; frames absent from the file have
nobody in view. A stored NaN distance is filled from the frame's depth when it has one.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, replace

from readtheroom.errors import ConfigError
from readtheroom.formats import observations_from_table, read_keypoints
from readtheroom.options import PluginOptions, option
from readtheroom.records import Frame, FramePeople

from .base import POSE_BACKENDS
from .distance import DEFAULT_RADIUS_PX, shoulder_distance_m


@dataclass(frozen=True)
class PrecomputedOptions(PluginOptions):
    path: str | os.PathLike[str] | None = option(None, "keypoints Parquet file (required)")
    depth_radius_px: float = option(DEFAULT_RADIUS_PX, "depth sampling radius", unit="px", min=0.0)


@POSE_BACKENDS.register("precomputed", options=PrecomputedOptions)
class PrecomputedBackend:
    """Replays ``path`` (a keypoints Parquet file, see docs/formats.md)."""

    name = "precomputed"
    reads_pixels = False  # no working size applies (perception.working_size)

    def __init__(self, options: PrecomputedOptions | None = None) -> None:
        o = options or PrecomputedOptions()
        if o.path is None:
            raise ConfigError(
                "precomputed backend: needs the keypoints file; pass --option path=KP.parquet"
            )
        df = read_keypoints(o.path)
        self.path = str(o.path)
        self.metadata = dict(df.attrs)
        self.depth_radius_px = o.depth_radius_px
        self._by_frame = {fp.frame_index: fp for fp in observations_from_table(df)}

    def process(self, frame: Frame) -> FramePeople:
        stored = self._by_frame.get(frame.index)
        if stored is None:
            return FramePeople(frame_index=frame.index, t_s=frame.t_s)
        people = stored.people
        if frame.depth_m is not None:
            size = (frame.width_px, frame.height_px)
            people = tuple(
                replace(
                    p,
                    distance_m=shoulder_distance_m(
                        frame.depth_m,
                        p.keypoints_xy_px,
                        p.keypoint_conf,
                        size,
                        self.depth_radius_px,
                    ),
                )
                if math.isnan(p.distance_m)
                else p
                for p in people
            )
        return FramePeople(frame_index=frame.index, t_s=frame.t_s, people=people)

    def frames(self) -> list[FramePeople]:
        """Every stored frame, in order (for use without a recording)."""
        return [self._by_frame[i] for i in sorted(self._by_frame)]

    def reset(self) -> None:
        """Nothing to forget: the file fixes the ids."""

    def close(self) -> None:
        self._by_frame = {}
