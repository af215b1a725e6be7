"""Decoding ahead of the frame loop (engine.prefetch)."""

from __future__ import annotations

import threading
from collections.abc import Iterator

import pytest

from readtheroom.engine.prefetch import prefetched


def test_items_come_in_order_from_another_thread() -> None:
    threads: list[str] = []

    def source() -> Iterator[int]:
        for i in range(50):
            threads.append(threading.current_thread().name)
            yield i

    assert list(prefetched(source(), depth=2)) == list(range(50))
    assert set(threads) == {"readtheroom-decode"}


def test_an_error_while_reading_is_raised_at_the_item_it_stopped_at() -> None:
    def source() -> Iterator[int]:
        yield 1
        yield 2
        raise OSError("decoder broke at frame 2")

    got = []
    with pytest.raises(OSError, match="frame 2"):
        for x in prefetched(source()):
            got.append(x)
    assert got == [1, 2]


def test_leaving_early_stops_the_reader_and_closes_the_source() -> None:
    closed = threading.Event()
    produced: list[int] = []

    def source() -> Iterator[int]:
        try:
            for i in range(10_000):
                produced.append(i)
                yield i
        finally:
            closed.set()

    gen = prefetched(source(), depth=3)
    assert next(gen) == 0
    gen.close()  # returns once the reader has stopped
    assert closed.is_set()
    assert len(produced) <= 6  # a few ahead, never the whole source


def test_a_depth_below_one_is_refused() -> None:
    with pytest.raises(ValueError, match="depth 0"):
        next(prefetched([1], depth=0))
