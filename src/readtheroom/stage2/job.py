"""One clip job: an event's window -> its frames and keypoint rows -> the focal person and
the others -> the flagged frames -> :class:`ClipContext` -> the clip -> Stage II.

``readtheroom reason`` (``stage2.event_file``), the streaming engine and the tests' batch
reference all go through :class:`ClipJob`, so they agree on which frames and rows belong
to a clip (:func:`~readtheroom.stage2.context.in_clip`, a quarter-frame tolerance) and
which frames are flagged (the focal person's per-frame gaze-shift probability at or above
the detector's threshold). The streaming engine encodes its clip while the padding is
still being recorded (``engine.live_clip``) but asks :class:`ClipJob` which frames go in.
"""

from __future__ import annotations

import os
import time
from collections.abc import Awaitable, Iterable, Sequence
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import pandas as pd

from readtheroom.errors import ConfigError, ReadTheRoomError
from readtheroom.records import Clip, Frame, PreambleEvent, ReasoningResult, TriggerKind
from readtheroom.stage2.clips import cut_clip
from readtheroom.stage2.context import ClipContext, clip_window, in_clip


@runtime_checkable
class ClipReasoner(Protocol):
    """What Stage II is to a clip job (``stage2.Reasoner``, or a test's stand-in)."""

    async def reason(self, clip: Clip, ctx: ClipContext) -> ReasoningResult: ...


@dataclass(frozen=True)
class JobResult:
    """One finished clip job: the clip (``None`` if it could not be cut), Stage II's
    answer or the error that stopped it, and the seconds it took."""

    clip: Clip | None
    result: ReasoningResult | None
    error: str | None
    latency_s: float


@dataclass(frozen=True)
class ClipJob:
    """The clip ``[start_s, end_s)`` of ``event`` at ``fps``."""

    event: PreambleEvent
    start_s: float
    end_s: float
    fps: float

    @classmethod
    def for_event(
        cls,
        event: PreambleEvent,
        fps: float,
        *,
        pad_s: float = 2.0,
        proxemic_s: float = 2.0,
        plain: bool = False,
    ) -> ClipJob:
        """The event's :func:`clip_window`; ``plain``: a plain clip asked for without a
        preamble (``context.plain_clip_event``), exactly ``[t_start_s, t_end_s)``."""
        if plain:
            return cls(event, max(0.0, event.t_start_s), event.t_end_s, fps)
        return cls(event, *clip_window(event, pad_s=pad_s, proxemic_s=proxemic_s), fps)

    def holds(self, t_s: float) -> bool:
        return bool(in_clip(t_s, self.start_s, self.end_s, self.fps))

    def frames(self, frames: Iterable[Frame]) -> list[Frame]:
        return [f for f in frames if self.holds(f.t_s)]

    def rows(self, table: pd.DataFrame) -> pd.DataFrame:
        """The rows of a keypoints table (any tracks) that fall in the clip."""
        rows: pd.DataFrame = table[in_clip(table["t_s"], self.start_s, self.end_s, self.fps)]
        return rows

    def flagged(
        self, t_s: Iterable[float], p_gaze: Iterable[float], threshold: float
    ) -> tuple[float, ...]:
        """The clip's frames the gaze detector flagged: of the focal person's per-frame
        probabilities (``t_s`` with ``p_gaze``), those at or above ``threshold``."""
        return tuple(
            float(t)
            for t, p in zip(t_s, p_gaze, strict=True)
            if self.holds(float(t)) and float(p) >= threshold
        )

    def flagged_from_table(self, scores: pd.DataFrame, threshold: float) -> tuple[float, ...]:
        """:meth:`flagged` from a per-frame score table (``stage1.score_frames``)."""
        mine = scores[scores["track_id"] == self.event.track_id]
        return self.flagged(mine["t_s"].tolist(), mine["p_gaze"].fillna(0.0).tolist(), threshold)

    def context(self, table: pd.DataFrame, flagged: tuple[float, ...] = ()) -> ClipContext:
        return ClipContext.for_event(
            self.event, table, self.fps, flagged, window=(self.start_s, self.end_s)
        )

    def cut(
        self,
        frames: Sequence[Frame],
        table: pd.DataFrame,
        out_path: str | os.PathLike[str],
        flagged: tuple[float, ...] = (),
        *,
        blur_bystanders: bool = False,
        preset: str = "veryfast",
    ) -> Clip:
        """Encode the clip from ``frames`` (the job keeps those it holds), the focal
        person boxed and the others' faces blurred if asked."""
        rows = self.rows(table)
        focal = rows[rows["track_id"] == self.event.track_id].reset_index(drop=True)
        others = rows[rows["track_id"] != self.event.track_id].reset_index(drop=True)
        return cut_clip(
            self.frames(frames),
            self.event,
            focal,
            out_path,
            fps=self.fps,
            green_t_s=flagged,
            others=others,
            blur_bystanders=blur_bystanders,
            preset=preset,
        )


def window_scores(event: PreambleEvent, t_s: Iterable[float]) -> list[float]:
    """Per-frame scores for an event read from a file, which carries no per-frame scores:
    1 on the frames of the preamble window that fired, else 0 (a proxemic event flags
    none). With :meth:`ClipJob.flagged` (any threshold in (0, 1]) this flags the preamble
    window, the best an events file can tell."""
    if event.kind is not TriggerKind.GAZE:
        return [0.0 for _ in t_s]
    lo, hi = event.t_start_s - 1e-6, event.t_end_s + 1e-6
    return [1.0 if lo <= t <= hi else 0.0 for t in t_s]


async def reason_job(
    reasoner: ClipReasoner, clip: Clip | Awaitable[Clip], ctx: ClipContext
) -> JobResult:
    """Stage II on one clip (or on the clip once it is encoded); a ``ReadTheRoomError``
    from either is the job's error, not an exception, except a ``ConfigError`` (a key
    refused, a model unknown): that fails every job alike, so it stops the run."""
    t0 = time.perf_counter()
    got: Clip | None = clip if isinstance(clip, Clip) else None
    try:
        if got is None:
            got = await clip  # type: ignore[misc]
        result = await reasoner.reason(got, ctx)
    except ConfigError:
        raise
    except ReadTheRoomError as err:
        return JobResult(got, None, str(err), time.perf_counter() - t0)
    return JobResult(got, result, None, time.perf_counter() - t0)
