"""Perception one frame ahead of the frame loop, on a thread of its own.

Per frame the loop did everything in turn: pose and the face mesh, then the ring's resize
and I420 packing, Stage I, the live clips' hand-over. While the loop did its own part,
the models had nothing to do, and while the models ran, the loop waited for them.
:func:`perceived_ahead` runs the pose backend on a perceiving thread, a frame or two
ahead of the loop (the models and OpenCV release the GIL), so the loop's own work on
frame N overlaps pose on frame N+1.

The perceiving thread also makes the frame as the ring keeps it (``keep``: the resize to
the clips' size and the I420 packing, ~6 ms of a 1280x720 frame), the same cv2 calls on
the same frame, so the loop only pushes it.

Pose is stateful (trackers, followers, the carried body) and sequential: the perceiving
thread is the only one that calls it, on every frame in the decoder's order, so what it
finds is what the loop would have found calling it itself. Only the offline loop reads
ahead: a paced (``--realtime``) run perceives a frame when its time has come, as a
camera would deliver it.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Generator, Iterable, Iterator
from dataclasses import dataclass
from typing import TYPE_CHECKING

from readtheroom.engine.prefetch import prefetched
from readtheroom.engine.ring import RingFrame
from readtheroom.records import Frame, FramePeople

if TYPE_CHECKING:  # the protocol only: perception's package pulls in its backends
    from readtheroom.perception.base import PoseBackend


@dataclass(frozen=True)
class Perceived:
    """A frame and the people pose found on it, with the wall seconds pose (and ``keep``)
    took on the perceiving thread (the loop adds them to its per-frame time); ``kept``,
    the frame as the ring keeps it, when asked for."""

    frame: Frame
    people: FramePeople
    perception_s: float
    kept: RingFrame | None = None


def perceived_ahead(
    pose: PoseBackend,
    frames: Iterable[Frame],
    depth: int = 2,
    *,
    keep: Callable[[Frame], RingFrame] | None = None,
) -> Generator[Perceived, None, None]:
    """``frames`` with their people, ``pose`` run on a perceiving thread up to ``depth``
    frames ahead (and ``keep``, stateless, after it). An error raised by pose (or by
    ``frames``) is raised here, at the frame it stopped at; closing this generator stops
    the thread before it returns, so ``frames`` can be closed after it."""

    def perceive() -> Iterator[Perceived]:
        for frame in frames:
            t0 = time.perf_counter()
            people = pose.process(frame)
            kept = None if keep is None else keep(frame)
            yield Perceived(frame, people, time.perf_counter() - t0, kept)

    return prefetched(perceive(), depth, name="readtheroom-perceive")


__all__ = ["Perceived", "perceived_ahead"]
