"""A clip encoded while its padding is still being recorded.

When the gate admits an event, the frames of its clip already seen are handed to an
encoder thread at once, and every later frame as it arrives; when the padding ends, only
the encoder's flush is left. That keeps the action close behind the clip's last frame
(the paper's pipeline cuts the clip first and only then asks the VLM).
"""

from __future__ import annotations

import concurrent.futures
import queue
import threading
from pathlib import Path

from readtheroom.engine.ring import PackedFrame, RingFrame
from readtheroom.formats.keypoints import row_of
from readtheroom.records import Clip, FramePeople, PersonObservation, PreambleEvent
from readtheroom.stage2.clips import ClipEncoder
from readtheroom.stage2.context import in_clip

_DONE = None


class LiveClip:
    """Feeds one event's frames to a :class:`ClipEncoder` on its own thread."""

    def __init__(
        self,
        out_path: Path,
        event: PreambleEvent,
        start_s: float,
        end_s: float,
        fps: float,
        *,
        threshold: float,
        blur_bystanders: bool = False,
        preset: str = "ultrafast",
        rows_scale: float = 1.0,
    ) -> None:
        self.event, self.start_s, self.end_s, self.fps = event, start_s, end_s, fps
        # the frames come scaled down by this against the people's pixels (Engine's ring)
        self.rows_scale = rows_scale
        self.threshold = threshold
        self.blur_bystanders = blur_bystanders
        self.future: concurrent.futures.Future[Clip] = concurrent.futures.Future()
        self._queue: queue.SimpleQueue[tuple[RingFrame, FramePeople, bool] | None] = (
            queue.SimpleQueue()
        )
        self._encoder = ClipEncoder(
            out_path, event, fps=fps, blur_bystanders=blur_bystanders, preset=preset
        )
        self._thread = threading.Thread(
            target=self._run, name=f"clip-{event.event_id}", daemon=True
        )
        self._thread.start()

    def feed(self, frame: RingFrame, people: FramePeople, p_gaze: float) -> None:
        """Hand over one frame if it lies in the clip (cheap: the work is on the thread)."""
        if in_clip(frame.t_s, self.start_s, self.end_s, self.fps):
            self._queue.put((frame, people, p_gaze >= self.threshold))

    def finish(self) -> concurrent.futures.Future[Clip]:
        self._queue.put(_DONE)
        return self.future

    def _run(self) -> None:
        try:
            while (item := self._queue.get()) is not _DONE:
                frame, people, flagged = item
                focal = next((p for p in people.people if p.track_id == self.event.track_id), None)
                others = (
                    [self._row(p) for p in people.people if p.track_id != self.event.track_id]
                    if self.blur_bystanders
                    else []
                )
                row = None if focal is None else self._row(focal)
                if isinstance(frame, PackedFrame):  # annotated in I420 as the ring keeps it
                    self._encoder.add_i420(frame.index, frame.t_s, frame.i420, row, others, flagged)
                else:
                    self._encoder.add(frame, row, others, flagged)
            self.future.set_result(self._encoder.close())
        except BaseException as err:  # handed to whoever awaits the clip
            self._encoder.abort()
            self.future.set_exception(err)

    def _row(self, person: PersonObservation) -> dict[str, float]:
        row = row_of(person)
        if self.rows_scale == 1.0:
            return row
        return {k: v * self.rows_scale if _is_pixel(k) else v for k, v in row.items()}


def _is_pixel(column: str) -> bool:
    return column.startswith("bbox_") or column.endswith(("_x", "_y"))
