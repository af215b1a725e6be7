"""Stage II in the background: an asyncio loop on its own thread.

The frame loop submits coroutines and polls futures; it never waits on a VLM. Clip
encoding runs in the loop's default executor so that it does not hold the frame loop
either.
"""

from __future__ import annotations

import asyncio
import concurrent.futures
import contextlib
import threading
from collections.abc import Coroutine
from typing import Any, TypeVar

T = TypeVar("T")


class BackgroundLoop:
    """An event loop in a daemon thread; ``submit`` schedules a coroutine on it."""

    def __init__(self, name: str = "readtheroom-stage2") -> None:
        self._loop = asyncio.new_event_loop()
        self._thread = threading.Thread(target=self._run, name=name, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        asyncio.set_event_loop(self._loop)
        self._loop.run_forever()

    def submit(self, coro: Coroutine[Any, Any, T]) -> concurrent.futures.Future[T]:
        return asyncio.run_coroutine_threadsafe(coro, self._loop)

    def cancel_all(self, timeout_s: float = 5.0) -> None:
        """Cancel every task on the loop and wait (up to ``timeout_s``) until they have
        unwound, so that stopping a run leaves no request in flight and no task that
        asyncio would report as destroyed while pending."""
        if self._loop.is_closed():
            return

        async def cancel() -> None:
            me = asyncio.current_task()
            tasks = [t for t in asyncio.all_tasks() if t is not me]
            for t in tasks:
                t.cancel()
            await asyncio.gather(*tasks, return_exceptions=True)

        with contextlib.suppress(concurrent.futures.TimeoutError):
            self.submit(cancel()).result(timeout=timeout_s)

    def close(self) -> None:
        if self._loop.is_closed():
            return
        self._loop.call_soon_threadsafe(self._loop.stop)
        self._thread.join(timeout=5.0)
        self._loop.close()
