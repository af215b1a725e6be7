"""The base of the backends that call a server through an SDK (``gemini``, ``openai``):
what they do alike around the SDK call. The key is kept out of every message, requests
go through the concurrency limit and the retry policy, an HTTP status becomes the error
the run acts on, analyses try the response schema first, and K samples are one batched
request or K single ones. A subclass builds its SDK request and reads its reply."""

from __future__ import annotations

import asyncio
import time
from abc import ABC, abstractmethod
from collections.abc import Awaitable, Callable
from typing import TypeVar

from readtheroom.errors import BackendError
from readtheroom.stage2 import structured as schema
from readtheroom.stage2.backends.base import (
    RemoteOptions,
    RetryPolicy,
    SchemaRefusedError,
    TransientError,
    VLMReply,
    VLMRequest,
    configuration_error,
    gather_samples,
    header_retry_after_s,
    with_retries,
)
from readtheroom.stage2.backends.preflight import SchemaSwitch

T = TypeVar("T")


class RemoteBackend(ABC):
    name: str
    #: the HTTP statuses worth retrying (each server has its own list of temporary ones)
    retry_statuses: frozenset[int]

    def __init__(self, model: str, key: str, options: RemoteOptions) -> None:
        self._secret = key
        self.model = model
        self.schema = SchemaSwitch(schema.check_mode(options.structured))
        self.prices = options.prices_per_mtok
        self.policy = RetryPolicy(
            attempts=options.retries + 1,
            initial_delay_s=options.retry_initial_delay_s,
            max_retry_after_s=options.retry_after_max_s,
        )
        self._limit = asyncio.Semaphore(options.max_concurrency)

    @property
    @abstractmethod
    def batched_samples(self) -> bool:
        """Whether K samples are asked for in one request (``n`` / ``candidate_count``)."""

    @abstractmethod
    async def _send(self, request: VLMRequest, n: int, structured: bool) -> list[VLMReply]:
        """One request for ``n`` samples, with the response schema or in text."""

    def _scrub(self, err: BaseException, limit: int | None = 300) -> str:
        """The error's text without the key; ``limit=None`` in full (the quota id of a
        429 sits deep in its details)."""
        return str(err).replace(self._secret, "***")[:limit]

    def _what(self, request: VLMRequest) -> str:
        return f"{self.name} {self.model} ({request.purpose}, event {request.event_id})"

    def _status_error(
        self,
        status: int,
        err: BaseException,
        detail: str,
        response: object,
        what: str,
        structured: bool,
    ) -> Exception:
        """What a refused request stands for: a ConfigError that stops the run (``detail``
        is the scrubbed error in full), a retry (honouring ``Retry-After``), a schema
        refused (the text fallback), else this event's failure."""
        fatal = configuration_error(status, f"{self.name} {self.model}", detail)
        if fatal is not None:
            return fatal
        if status in self.retry_statuses:
            return TransientError(f"HTTP {status}", header_retry_after_s(response))
        if structured and status in (400, 422):
            return SchemaRefusedError(self._scrub(err))
        return BackendError(f"{what}: HTTP {status}: {self._scrub(err)}")

    async def _timed(self, call: Callable[[], Awaitable[T]], what: str) -> tuple[T, float]:
        """``call``'s result under the concurrency limit and the retry policy, and the
        seconds it took, retries included."""

        async def limited() -> T:
            async with self._limit:
                return await call()

        t0 = time.perf_counter()
        result = await with_retries(limited, self.policy, what)
        return result, time.perf_counter() - t0

    async def _once(self, request: VLMRequest, n: int) -> list[VLMReply]:
        return await self.schema.run(
            request.purpose in schema.STRUCTURED_PURPOSES,
            lambda use: self._send(request, n, use),
            self._what(request),
        )

    async def generate(self, request: VLMRequest) -> list[VLMReply]:
        return await gather_samples(
            lambda n: self._once(request, n),
            len(request.sample_indices),
            self.batched_samples,
            f"{self.name} {self.model}",
        )
