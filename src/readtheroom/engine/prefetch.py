"""Decoding ahead of the frame loop, on a thread of its own.

Decoding a 1280x720 H.264 frame and converting it to RGB costs about 13 ms of CPU, and
the frame loop would wait for it on every frame while the other core idles between
pose calls. :func:`prefetched` decodes the next frames while the loop works on this one
(FFmpeg and the pixel conversion release the GIL), a few frames ahead at most, so memory
stays flat. The frames and their order are the decoder's own: nothing downstream changes.
"""

from __future__ import annotations

import queue
import threading
from collections.abc import Generator, Iterable
from typing import TypeVar, cast

T = TypeVar("T")

_DONE = object()


def prefetched(
    items: Iterable[T], depth: int = 3, *, name: str = "readtheroom-decode"
) -> Generator[T, None, None]:
    """``items`` as they are, produced on a reader thread (called ``name``) up to
    ``depth`` ahead.

    An error raised while producing is raised here, at the item it stopped at. Leaving
    the loop early (break, an exception, ``close()``) stops the reader, which then
    closes the source on its own thread (a decoder is closed where it ran).
    """
    if depth < 1:
        raise ValueError(f"prefetch depth {depth}: use 1 or more")
    slots: queue.Queue[object] = queue.Queue(maxsize=depth)
    stop = threading.Event()

    def put(item: object) -> bool:
        while not stop.is_set():
            try:
                slots.put(item, timeout=0.1)
                return True
            except queue.Full:
                continue
        return False

    def read() -> None:
        source = iter(items)
        try:
            for item in source:
                if not put(item):
                    break
            else:
                put(_DONE)
        except BaseException as err:  # handed to the consumer, raised there
            put(_Failed(err))
        finally:
            close = getattr(source, "close", None)
            if close is not None:
                close()

    reader = threading.Thread(target=read, name=name, daemon=True)
    reader.start()
    try:
        while True:
            item = slots.get()
            if item is _DONE:
                return
            if isinstance(item, _Failed):
                raise item.error
            yield cast(T, item)
    finally:
        stop.set()
        reader.join()


class _Failed:
    def __init__(self, error: BaseException) -> None:
        self.error = error


__all__ = ["prefetched"]
