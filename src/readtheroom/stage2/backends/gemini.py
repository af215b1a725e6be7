"""``gemini``: Google's Gemini API through the official google-genai SDK.

The clip goes inline (``inline_data`` with its MIME type) with ``VideoMetadata(fps)``.
K samples are K concurrent requests by default; ``sample_mode="candidates"`` asks for
``candidate_count=K`` in one request instead (not every model accepts it). The SDK's own
retries are off: ours (exponential backoff on 429, 5xx, timeouts) log and count them.
The key comes from ``api_key_file`` or GOOGLE_API_KEY / GEMINI_API_KEY (the SDK's
order); the base URL from ``base_url`` or GOOGLE_GEMINI_BASE_URL, which the SDK reads.
"""

from __future__ import annotations

import asyncio
import logging
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from readtheroom.errors import BackendError, ConfigError
from readtheroom.options import option
from readtheroom.stage2.backends.base import (
    VLM_BACKENDS,
    MalformedReplyError,
    RemoteOptions,
    RetryPolicy,
    TransientError,
    VLMReply,
    VLMRequest,
    gather_samples,
    read_api_key,
    split_usage,
    with_retries,
)

log = logging.getLogger(__name__)
_RETRY_STATUS = {408, 429, 500, 502, 503, 504, 529}
SAMPLE_MODES = ("concurrent", "candidates")


@dataclass(frozen=True)
class GeminiOptions(RemoteOptions):
    model: str = option("gemini-2.5-flash", "Gemini model name")
    sample_mode: str = option(
        "concurrent", "K samples as K requests or one candidate_count=K", choices=SAMPLE_MODES
    )
    thinking_budget: int | None = option(None, "thinking budget", unit="tokens", min=0)


@VLM_BACKENDS.register("gemini", options=GeminiOptions)
class GeminiBackend:
    name = "gemini"

    def __init__(self, options: GeminiOptions | None = None) -> None:
        from google import genai
        from google.genai import types

        o = options or GeminiOptions()
        key = read_api_key(("GOOGLE_API_KEY", "GEMINI_API_KEY"), o.api_key_file)
        if key is None:
            raise ConfigError(
                "gemini: no API key; set GEMINI_API_KEY (or GOOGLE_API_KEY) or pass --api-key-file"
            )
        self._secret = key
        self.model = o.model
        self.sample_mode = o.sample_mode
        self.thinking_budget = o.thinking_budget
        self.prices = o.prices_per_mtok
        self.policy = RetryPolicy(attempts=o.retries + 1, initial_delay_s=o.retry_initial_delay_s)
        self._types = types
        self._limit = asyncio.Semaphore(o.max_concurrency)
        http = types.HttpOptions(timeout=int(o.timeout_s * 1000))
        if o.base_url:
            http.base_url = o.base_url
        self._client = genai.Client(api_key=key, http_options=http)
        self._media: dict[str, bytes] = {}

    def __repr__(self) -> str:  # never show the key
        return f"GeminiBackend(model={self.model!r}, sample_mode={self.sample_mode!r})"

    @property
    def options_key(self) -> str:
        return f"thinking_budget={self.thinking_budget}"

    async def aclose(self) -> None:
        await self._client.aio.aclose()

    def _contents(self, request: VLMRequest) -> list[Any]:
        types = self._types
        parts = []
        if request.clip is not None:
            path = request.clip.path
            if path not in self._media:
                self._media = {path: Path(path).read_bytes()}  # keep one clip, not all
            parts.append(
                types.Part(
                    inline_data=types.Blob(
                        data=self._media[path], mime_type=request.clip.mime_type
                    ),
                    video_metadata=types.VideoMetadata(fps=request.clip.fps),
                )
            )
        parts.append(types.Part(text=request.prompt))
        return [types.Content(role="user", parts=parts)]

    def _config(self, request: VLMRequest, n: int) -> Any:
        types = self._types
        config = types.GenerateContentConfig(temperature=request.temperature)
        if n > 1:
            config.candidate_count = n
        if self.thinking_budget is not None:
            config.thinking_config = types.ThinkingConfig(thinking_budget=self.thinking_budget)
        return config

    def _scrub(self, err: BaseException) -> str:
        return str(err).replace(self._secret, "***")[:300]

    async def _once(self, request: VLMRequest, n: int) -> list[VLMReply]:
        from google.genai import errors

        what = f"gemini {self.model} ({request.purpose}, event {request.event_id})"

        async def call() -> Any:
            async with self._limit:
                try:
                    return await self._client.aio.models.generate_content(
                        model=self.model,
                        contents=self._contents(request),
                        config=self._config(request, n),
                    )
                except errors.APIError as err:
                    if err.code in _RETRY_STATUS:
                        raise TransientError(f"HTTP {err.code}") from err
                    raise BackendError(f"{what}: HTTP {err.code}: {self._scrub(err)}") from err
                except Exception as err:
                    # httpx / httpx2 transport errors: a timeout, a refused or dropped connection
                    if any(
                        n in type(err).__name__
                        for n in ("Timeout", "Connect", "RemoteProtocol", "ReadError")
                    ):
                        raise TransientError(type(err).__name__) from err
                    raise MalformedReplyError(f"{type(err).__name__}: {self._scrub(err)}") from err

        t0 = time.perf_counter()
        response = await with_retries(call, self.policy, what)
        latency = time.perf_counter() - t0
        usage = response.usage_metadata
        tin = getattr(usage, "prompt_token_count", None)
        tout = getattr(usage, "candidates_token_count", None)
        if tout is not None and getattr(usage, "thoughts_token_count", None):
            tout += usage.thoughts_token_count  # thinking tokens are billed as output
        texts = []
        for cand in (response.candidates or [])[:n]:
            parts = cand.content.parts if cand.content and cand.content.parts else []
            texts.append("".join(p.text for p in parts if p.text and not p.thought))
        return split_usage(texts, n, latency, tin, tout, self.model, self.prices)

    async def generate(self, request: VLMRequest) -> list[VLMReply]:
        return await gather_samples(
            lambda n: self._once(request, n),
            len(request.sample_indices),
            self.sample_mode == "candidates",
            f"gemini {self.model}",
        )
