"""What Stage II knows about a clip besides its pixels: the event, the focal person's
keypoint track (bbox, keypoints, distance per frame) and the flagged frames. The
``heuristic`` backend reasons from this alone."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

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


#: A plain clip (no preamble): the last ``PLAIN_CLIP_S`` of a person's track.
PLAIN_CLIP_S = 2.0


def plain_clip_event(
    recording: str, track_id: int, t_end_s: float, distance_m: float = float("nan")
) -> PreambleEvent:
    """The record of a plain clip ``[t_end_s - 2, t_end_s)`` that a value-of-information
    gate asks for without a preamble. The engine and ``eval policies`` both name it so
    (``<recording>-p<track>-tick-<ms>ms``): the heuristic's samples are seeded by the id,
    so the two see the same answer for the same clip. ``kind`` is only a placeholder."""
    return PreambleEvent(
        event_id=f"{recording or 'live'}-p{track_id}-tick-{round(t_end_s * 1000):07d}ms",
        track_id=track_id,
        kind=TriggerKind.GAZE,
        t_start_s=t_end_s - PLAIN_CLIP_S,
        t_end_s=t_end_s,
        t_trigger_s=t_end_s,
        score=0.0,
        distance_m=distance_m,
        recording=recording,
    )


def in_clip(t_s: Any, start_s: float, end_s: float, fps: float) -> Any:
    """Whether ``t_s`` (a float, an array or a Series) lies in the clip ``[start_s, end_s)``.

    Frame times read from a bag and keypoint times read from a Parquet file of the same
    recording differ in the last bits; a quarter-frame tolerance makes every path (the
    streaming engine, the batch path, the CLI) pick the same frames."""
    tol = 0.25 / fps
    return (t_s >= start_s - tol) & (t_s < end_s - tol)


@dataclass(frozen=True, eq=False)
class ClipContext:
    """The event and the focal track over the clip window.

    ``focal_track`` rows follow the keypoints Parquet schema (readtheroom.formats.keypoints)
    and carry ``distance_m``; ``green_t_s`` are the frames the gaze detector flagged.
    ``t_start_s`` / ``t_end_s`` default to the event's :func:`clip_window`; clip-relative
    times (the ``[mm:ss]`` of the analyses) count from ``t_start_s``.
    """

    event: PreambleEvent
    focal_track: pd.DataFrame = field(default_factory=empty_table)
    fps: float = 15.0
    green_t_s: tuple[float, ...] = ()
    t_start_s: float = float("nan")
    t_end_s: float = float("nan")

    def __post_init__(self) -> None:
        if math.isnan(self.t_start_s) or math.isnan(self.t_end_s):
            start, end = clip_window(self.event)
            if math.isnan(self.t_start_s):
                object.__setattr__(self, "t_start_s", start)
            if math.isnan(self.t_end_s):
                object.__setattr__(self, "t_end_s", end)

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
        window: tuple[float, float] | None = None,
    ) -> ClipContext:
        """The context of ``event`` cut from a whole recording's keypoints table, over
        ``window`` (start, end) or else the event's :func:`clip_window`."""
        start, end = window or clip_window(event, pad_s=pad_s, proxemic_s=proxemic_s)
        rows = keypoints[
            (keypoints["track_id"] == event.track_id) & in_clip(keypoints["t_s"], start, end, fps)
        ]
        return cls(event, rows.reset_index(drop=True), fps, green_t_s, start, end)

    @property
    def duration_s(self) -> float:
        return max(0.0, self.t_end_s - self.t_start_s)
