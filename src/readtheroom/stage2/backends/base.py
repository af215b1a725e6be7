"""The VLM backend Protocol, its registry, and what every backend shares: the request
and reply records, retries with exponential backoff, API keys, cost estimates."""

from __future__ import annotations

import asyncio
import logging
import math
import os
import random
import time
from collections.abc import Awaitable, Callable
from dataclasses import dataclass, field
from email.utils import parsedate_to_datetime
from pathlib import Path
from typing import TYPE_CHECKING, Protocol, TypeVar, runtime_checkable

from readtheroom.errors import BackendError, ConfigError
from readtheroom.executors.budget import current_gate
from readtheroom.options import PluginOptions, option
from readtheroom.registry import Registry
from readtheroom.stage2.structured import STRUCTURED_MODES, render

if TYPE_CHECKING:
    from readtheroom.records import Clip
    from readtheroom.stage2.context import ClipContext

log = logging.getLogger(__name__)
T = TypeVar("T")


@dataclass(frozen=True, slots=True)
class VLMRequest:
    """One prompt (with or without the clip) to be answered once per sample index.

    ``prompt`` and ``clip`` are what a model sees. The structured fields (``context``,
    ``analyses``, ``contradictions``, ``log_text``) repeat what the prompt was filled
    with, for backends that reason without a model (``heuristic``).
    """

    purpose: str  # "analysis" | "contradictions" | "critique" | "synthesis" | "action"
    prompt: str
    event_id: str
    clip: Clip | None = None
    temperature: float = 0.7
    sample_indices: tuple[int, ...] = (0,)
    context: ClipContext | None = None
    analyses: tuple[str, ...] = ()
    contradictions: str = ""
    log_text: str = ""
    content_keys: tuple[str, ...] = ()  # per sample, for the replay backend
    seed: int = 0  # for backends that sample locally; VLMs get K distinct samples instead


@dataclass(frozen=True, slots=True)
class VLMReply:
    text: str
    latency_s: float = 0.0
    tokens_in: int | None = None
    tokens_out: int | None = None
    cost_usd: float | None = None
    cached: bool = False
    structured: bool = False  # JSON under a response schema (rendered as text)


@runtime_checkable
class VLMBackend(Protocol):
    """``await backend.generate(request)`` returns one reply per ``request.sample_indices``."""

    name: str
    model: str

    @property
    def options_key(self) -> str:
        """The options that change replies (thinking budget, frame sampling), for the cache."""
        ...

    async def generate(self, request: VLMRequest) -> list[VLMReply]: ...

    async def aclose(self) -> None: ...


# Every module of this package registers its backend as it is imported; third-party
# backends join through the entry-point group (docs/extending.md).
VLM_BACKENDS: Registry[VLMBackend] = Registry(
    "VLM backend", discover="readtheroom.stage2.backends", entry_points="readtheroom.vlm_backends"
)

DEFAULT_BACKEND = "heuristic"


@dataclass(frozen=True)
class RemoteOptions(PluginOptions):
    """What every backend that calls a server shares (the CLI gives them one flag each)."""

    api_key_file: str | os.PathLike[str] | None = option(
        None, "file holding the API key (else the environment)"
    )
    base_url: str | None = option(None, "server URL (else the backend's environment variable)")
    timeout_s: float = option(120.0, "per-request timeout", unit="s", min=0.0)
    retries: int = option(4, "retries after 429 / 5xx / timeout", min=0)
    retry_initial_delay_s: float = option(1.0, "first retry delay, doubling", unit="s", min=0.0)
    retry_after_max_s: float = option(
        60.0, "longest wait a 429 / 503 Retry-After header may ask for", unit="s", min=0.0
    )
    prices_per_mtok: tuple[float, float] | None = option(
        None, "USD per million tokens (in, out), for cost estimates", cli=False
    )
    max_concurrency: int = option(8, "requests in flight at once", min=1)
    structured: str = option(
        "auto",
        "JSON-schema answers for analyses (auto: probe the server once, else text)",
        choices=STRUCTURED_MODES,
    )


def create_backend(name: str, **options: object) -> VLMBackend:
    """A backend by name, built from its validated options (a bad one: ConfigError)."""
    return VLM_BACKENDS.create(name, **options)


# Prices in USD per million tokens (input, output), for cost estimates only.
PRICES_PER_MTOK: dict[str, tuple[float, float]] = {
    "gemini-2.5-flash": (0.30, 2.50),
    "gemini-2.5-flash-lite": (0.10, 0.40),
    "gemini-2.5-pro": (1.25, 10.00),
    "gemini-2.0-flash": (0.10, 0.40),
    "gpt-4o": (2.50, 10.00),
    "gpt-4o-mini": (0.15, 0.60),
}


def estimate_cost_usd(
    model: str,
    tokens_in: int | None,
    tokens_out: int | None,
    prices: tuple[float, float] | None = None,
) -> float | None:
    """Tokens times the model's list price; ``None`` when the model or tokens are unknown."""
    price = prices or PRICES_PER_MTOK.get(model.removeprefix("models/"))
    if price is None or tokens_in is None or tokens_out is None:
        return None
    return (tokens_in * price[0] + tokens_out * price[1]) / 1e6


def split_usage(
    texts: list[str],
    n: int,
    latency_s: float,
    tokens_in: int | None,
    tokens_out: int | None,
    model: str,
    prices: tuple[float, float] | None,
    structured: bool = False,
) -> list[VLMReply]:
    """One reply per sample text; a request that returned several samples (``n`` or
    ``candidate_count``) shares its token counts and cost evenly among them. Under a
    response schema each JSON reply is rendered in the paper's text format (its
    ``structured`` flag says whether it was JSON of the schema)."""
    if not texts and n == 1:
        texts = [""]  # a blocked or empty reply: the parser will say so
    share_in = None if tokens_in is None else tokens_in // max(1, len(texts))
    share_out = None if tokens_out is None else tokens_out // max(1, len(texts))
    cost = estimate_cost_usd(model, share_in, share_out, prices)
    rendered = [render(t) if structured else (t, False) for t in texts]
    return [VLMReply(t, latency_s, share_in, share_out, cost, structured=ok) for t, ok in rendered]


def read_api_key(env_vars: tuple[str, ...], key_file: str | os.PathLike[str] | None) -> str | None:
    """The API key from ``key_file`` if given, else the first set variable of ``env_vars``."""
    if key_file is not None:
        path = Path(key_file)
        try:
            key = path.read_text(encoding="utf-8").strip()
        except OSError as err:
            raise ConfigError(f"{path}: cannot read the API key file ({err.strerror})") from err
        if not key:
            raise ConfigError(f"{path}: the API key file is empty")
        return key
    for var in env_vars:
        if os.environ.get(var):
            return os.environ[var]
    return None


class TransientError(Exception):
    """A failure worth retrying (429, 5xx, timeout, dropped connection); ``retry_after_s``
    is the wait the server asked for in a ``Retry-After`` header, if any."""

    def __init__(self, message: str, retry_after_s: float | None = None) -> None:
        super().__init__(message)
        self.retry_after_s = retry_after_s


def retry_after_s(value: str | None, now_unix_s: float | None = None) -> float | None:
    """A ``Retry-After`` header in seconds from now: delta-seconds (``"3"``) or an HTTP-date
    (``"Wed, 21 Oct 2026 07:28:00 GMT"``, a date past is 0). ``None`` when absent or
    unreadable (the caller falls back to its own backoff)."""
    if value is None or not value.strip():
        return None
    text = value.strip()
    try:
        seconds = float(text)
    except ValueError:
        try:
            when = parsedate_to_datetime(text)
        except (TypeError, ValueError, IndexError):
            return None
        if when.tzinfo is None:  # an HTTP-date is GMT by definition
            return None
        now = time.time() if now_unix_s is None else now_unix_s
        return max(0.0, when.timestamp() - now)
    return seconds if math.isfinite(seconds) and seconds >= 0.0 else None


def header_retry_after_s(response: object) -> float | None:
    """:func:`retry_after_s` of an SDK error's HTTP response (httpx-like ``headers``)."""
    headers = getattr(response, "headers", None)
    get = getattr(headers, "get", None)
    if get is None:
        return None
    value = get("retry-after")
    return retry_after_s(value if isinstance(value, str) else None)


class SchemaRefusedError(Exception):
    """The server refused a response schema (HTTP 400 / 422 with one attached)."""


#: What a 429 says when the quota is used up rather than a rate exceeded: OpenAI's
#: ``insufficient_quota`` code, Gemini's per-day quota ids (``...PerDay...``). Waiting
#: seconds does not bring those back, so they stop the run like a refused key.
QUOTA_EXHAUSTED = ("insufficient_quota", "PerDay")


def configuration_error(status: int, what: str, detail: str) -> ConfigError | None:
    """The error that stops a run at its first request: credentials refused (401, 403,
    or Gemini's 400 ``API key not valid``), an unknown model / endpoint (404), or a 429
    whose body says the quota is used up (``QUOTA_EXHAUSTED``). ``detail`` is the
    (scrubbed) error text in full: the quota marker may sit deep in it. Other statuses
    are left to the caller (retries, or a per-event failure)."""
    if status in (401, 403) or (status == 400 and "api key" in detail.lower()):
        return ConfigError(
            f"{what}: the server refused the credentials (HTTP {status}); "
            "set the API key in the environment or pass --api-key-file"
        )
    if status == 404:
        return ConfigError(
            f"{what}: HTTP 404, no such model or endpoint ({detail[:120]}); "
            "check --model (the server's model name) and --base-url"
        )
    if status == 429 and any(marker in detail for marker in QUOTA_EXHAUSTED):
        return ConfigError(
            f"{what}: HTTP 429, the quota of this key is used up (it will not recover "
            "during the run); check the plan and billing, or pass another --api-key-file"
        )
    return None


@dataclass(frozen=True, slots=True)
class RetryPolicy:
    """``attempts`` includes the first; delays double from ``initial_delay_s`` with jitter.
    A server's ``Retry-After`` replaces the backoff, capped at ``max_retry_after_s``."""

    attempts: int = 4
    initial_delay_s: float = 1.0
    max_delay_s: float = 30.0
    max_retry_after_s: float = 60.0
    jitter: float = 0.25
    rng: random.Random = field(default_factory=random.Random, compare=False)

    def delay_s(self, retry: int) -> float:
        base = min(self.max_delay_s, self.initial_delay_s * 2.0**retry)
        return base * (1.0 + self.jitter * self.rng.random())

    def wait_s(self, retry: int, retry_after_s: float | None) -> float:
        """The wait before retry number ``retry`` (0-based): what the server asked for
        (at most ``max_retry_after_s``), else the backoff."""
        if retry_after_s is None:
            return self.delay_s(retry)
        return min(retry_after_s, self.max_retry_after_s)


class MalformedReplyError(Exception):
    """A reply the SDK could not read (bad JSON, missing fields): retried once."""


async def with_retries(call: Callable[[], Awaitable[T]], policy: RetryPolicy, what: str) -> T:
    """Run ``call``; on :class:`TransientError` wait and try again, up to
    ``policy.attempts``; a :class:`MalformedReplyError` is asked again once. Every
    attempt waits for the executor's request budget first (if one is installed), and a
    server's Retry-After pauses every task sharing that budget, not only this one."""
    attempt = 0
    malformed = 0
    while True:
        gate = current_gate()
        if gate is not None:
            await gate.acquire()
        try:
            return await call()
        except MalformedReplyError as err:
            malformed += 1
            if malformed > 1:
                raise BackendError(f"{what}: unreadable reply after 1 retry ({err})") from err
            log.warning("%s: unreadable reply (%s); asking again", what, err)
        except TransientError as err:
            attempt += 1
            if attempt >= policy.attempts:
                raise BackendError(
                    f"{what}: still failing after {policy.attempts} attempts ({err}); "
                    "check the server, or raise --retries"
                ) from err
            wait = policy.wait_s(attempt - 1, err.retry_after_s)
            if gate is not None and err.retry_after_s is not None:
                gate.retry_after(wait)
            asked = "" if err.retry_after_s is None else f" (Retry-After {err.retry_after_s:g} s)"
            log.warning("%s: %s; retry %d in %.2f s%s", what, err, attempt, wait, asked)
            await asyncio.sleep(wait)


async def gather_samples(
    once: Callable[[int], Awaitable[list[VLMReply]]], k: int, batched: bool, what: str
) -> list[VLMReply]:
    """K replies: with ``batched``, one request asking for all K (``n`` / ``candidate_count``),
    topped up with single requests when the server returns fewer (Ollama ignores ``n``);
    otherwise K concurrent single requests."""
    replies: list[VLMReply] = []
    if batched and k > 1:
        replies = (await once(k))[:k]
        if len(replies) < k:
            log.warning(
                "%s: asked for %d samples, got %d; asking for the rest one by one",
                what,
                k,
                len(replies),
            )
    rest = k - len(replies)
    if rest:
        more = await asyncio.gather(*(once(1) for _ in range(rest)))
        replies += [r[0] for r in more]
    return replies
