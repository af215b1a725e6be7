"""What Stage II knows about a clip besides its pixels: the event, the focal person's
keypoint track (bbox, keypoints, distance per frame) and the flagged frames. The
``heuristic`` backend reasons from this alone."""

from __future__ import annotations

from dataclasses import dataclass, field

import pandas as pd

from readtheroom.formats.keypoints import empty_table
from readtheroom.records import PreambleEvent, TriggerKind


def clip_window(
    event: PreambleEvent, pad_s: float = 2.0, proxemic_s: float = 2.0
) -> tuple[float, float]:
    """The clip's ``(start_s, end_s)``: a gaze event padded ``pad_s`` either side of its
    preamble window; a proxemic event the ``proxemic_s`` after the entry (paper, Stage II
    implementation). The start never goes before the recording's 0 s."""
    if event.kind is TriggerKind.GAZE:
        start, end = event.t_start_s - pad_s, event.t_end_s + pad_s
    else:
        start, end = event.t_trigger_s, event.t_trigger_s + proxemic_s
    return max(0.0, start), end


@dataclass(frozen=True)
class ClipContext:
    """The event and the focal track over the clip window.

    ``focal_track`` rows follow the keypoints Parquet schema (readtheroom.formats.keypoints)
    and carry ``distance_m``; ``green_t_s`` are the frames the gaze detector flagged.
    """

    event: PreambleEvent
    focal_track: pd.DataFrame = field(default_factory=empty_table)
    fps: float = 15.0
    green_t_s: tuple[float, ...] = ()
    t_start_s: float = 0.0
    t_end_s: float = 0.0

    @classmethod
    def for_event(
        cls,
        event: PreambleEvent,
        keypoints: pd.DataFrame,
        fps: float,
        green_t_s: tuple[float, ...] = (),
        *,
        pad_s: float = 2.0,
        proxemic_s: float = 2.0,
    ) -> ClipContext:
        """The context of ``event`` cut from a whole recording's keypoints table."""
        start, end = clip_window(event, pad_s=pad_s, proxemic_s=proxemic_s)
        rows = keypoints[
            (keypoints["track_id"] == event.track_id)
            & (keypoints["t_s"] >= start - 1e-6)
            & (keypoints["t_s"] < end)
        ]
        return cls(event, rows.reset_index(drop=True), fps, green_t_s, start, end)

    @property
    def duration_s(self) -> float:
        return max(0.0, self.t_end_s - self.t_start_s)
