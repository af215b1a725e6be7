"""The VLM request budget: how many requests per minute every task together may make,
and the pause a provider asks for with 429 Retry-After, applied to all of them.

:class:`TokenBudget` is the arithmetic (requests spaced ``60 / rate`` seconds apart; a
Retry-After moves the next free slot past the pause). A :class:`RequestGate` is how a
process reaches it: the local executor installs a gate over a budget in the process,
the Ray executor one over a named actor holding the budget for the whole cluster. The
VLM backends' retry loop (``stage2.backends.base.with_retries``) asks the installed gate
before every attempt and tells it about every Retry-After; with no gate installed
nothing waits.
"""

from __future__ import annotations

import asyncio
import contextlib
import threading
import time
from collections.abc import Callable, Iterator
from typing import Protocol

from readtheroom.errors import ConfigError


class TokenBudget:
    """``reserve(n)`` -> seconds to wait before making ``n`` requests; ``pause(s)``: no
    request before ``s`` seconds from now. Requests are spaced evenly, so no window of a
    minute ever holds more than ``requests_per_min`` of them. Safe across threads."""

    def __init__(
        self, requests_per_min: float, *, clock: Callable[[], float] = time.monotonic
    ) -> None:
        if not requests_per_min > 0:
            raise ConfigError(
                f"requests per minute = {requests_per_min}: must be > 0 (leave it unset for no limit)"
            )
        self.requests_per_min = requests_per_min
        self.interval_s = 60.0 / requests_per_min
        self._clock = clock
        self._next_free = -float("inf")
        self._lock = threading.Lock()
        self.granted = 0
        self.paused_s = 0.0

    def reserve(self, n: int = 1) -> float:
        with self._lock:
            now = self._clock()
            start = max(now, self._next_free)
            self._next_free = start + n * self.interval_s
            self.granted += n
            return start - now

    def pause(self, seconds: float) -> None:
        with self._lock:
            until = self._clock() + max(0.0, seconds)
            if until > self._next_free:
                self.paused_s += until - max(self._next_free, self._clock())
                self._next_free = until


class RequestGate(Protocol):
    """What the VLM backends see: ``await acquire()`` before a request, ``retry_after(s)``
    when the server asked for a pause."""

    async def acquire(self) -> None: ...

    def retry_after(self, seconds: float) -> None: ...


class LocalGate:
    """A gate over a :class:`TokenBudget` in this process."""

    def __init__(self, budget: TokenBudget) -> None:
        self.budget = budget

    async def acquire(self) -> None:
        wait = self.budget.reserve(1)
        if wait > 0:
            await asyncio.sleep(wait)

    def retry_after(self, seconds: float) -> None:
        self.budget.pause(seconds)


_gate: RequestGate | None = None


def install_gate(gate: RequestGate | None) -> RequestGate | None:
    """Make ``gate`` the process's request gate (``None``: no limit); returns the one it
    replaces. Process-wide on purpose: the VLM calls run on the engine's background
    loop thread, which a context variable set here would not reach."""
    global _gate
    previous, _gate = _gate, gate
    return previous


def current_gate() -> RequestGate | None:
    return _gate


@contextlib.contextmanager
def local_budget(requests_per_min: float | None) -> Iterator[None]:
    """This process's VLM requests held to ``requests_per_min`` while the block runs
    (``None``: no limit, nothing installed)."""
    if not requests_per_min:
        yield
        return
    previous = install_gate(LocalGate(TokenBudget(requests_per_min)))
    try:
        yield
    finally:
        install_gate(previous)
