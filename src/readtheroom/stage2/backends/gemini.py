"""``gemini``: Google's Gemini API through the official google-genai SDK.

The clip goes inline (``inline_data`` with its MIME type) with ``VideoMetadata(fps)``.
K samples are K concurrent requests by default; ``sample_mode="candidates"`` asks for
``candidate_count=K`` in one request instead (not every model accepts it). The SDK's own
retries are off: ours (exponential backoff on 429, 5xx, timeouts) log and count them; a
refused key (401, 403) or an unknown model (404) is a ConfigError that stops the run.
``structured`` (``auto``, ``on``, ``off``): analyses ask for ``response_mime_type=
application/json`` with ``response_schema`` (stage2/structured.py); ``auto`` falls back
to text for the rest of the run when the server refuses the schema.
The key comes from ``api_key_file`` or GOOGLE_API_KEY / GEMINI_API_KEY (the SDK's
order); the base URL from ``base_url`` or GOOGLE_GEMINI_BASE_URL, which the SDK reads.
"""

from __future__ import annotations

import logging
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from readtheroom.errors import ConfigError
from readtheroom.options import option
from readtheroom.stage2 import structured as schema
from readtheroom.stage2.backends.base import (
    VLM_BACKENDS,
    MalformedReplyError,
    RemoteOptions,
    TransientError,
    VLMReply,
    VLMRequest,
    configuration_error,
    read_api_key,
    split_usage,
)
from readtheroom.stage2.backends.preflight import tiny_mp4, unreachable
from readtheroom.stage2.backends.remote import RemoteBackend

log = logging.getLogger(__name__)
SAMPLE_MODES = ("concurrent", "candidates")


@dataclass(frozen=True)
class GeminiOptions(RemoteOptions):
    model: str = option("gemini-2.5-flash", "Gemini model name")
    sample_mode: str = option(
        "concurrent", "K samples as K requests or one candidate_count=K", choices=SAMPLE_MODES
    )
    thinking_budget: int | None = option(None, "thinking budget", unit="tokens", min=0)


@VLM_BACKENDS.register("gemini", options=GeminiOptions)
class GeminiBackend(RemoteBackend):
    name = "gemini"
    retry_statuses = frozenset({408, 429, 500, 502, 503, 504, 529})

    def __init__(self, options: GeminiOptions | None = None) -> None:
        from google import genai
        from google.genai import types

        o = options or GeminiOptions()
        key = read_api_key(("GOOGLE_API_KEY", "GEMINI_API_KEY"), o.api_key_file)
        if key is None:
            raise ConfigError(
                "gemini: no API key; set GEMINI_API_KEY (or GOOGLE_API_KEY) or pass --api-key-file"
            )
        super().__init__(o.model, key, o)
        self.sample_mode = o.sample_mode
        self.thinking_budget = o.thinking_budget
        self.base_url = o.base_url or os.environ.get("GOOGLE_GEMINI_BASE_URL") or "the Gemini API"
        self._types = types
        http = types.HttpOptions(timeout=int(o.timeout_s * 1000))
        if o.base_url:
            http.base_url = o.base_url
        self._client = genai.Client(api_key=key, http_options=http)
        self._media: dict[str, bytes] = {}

    def __repr__(self) -> str:  # never show the key
        return f"GeminiBackend(model={self.model!r}, sample_mode={self.sample_mode!r})"

    @property
    def batched_samples(self) -> bool:
        return self.sample_mode == "candidates"

    @property
    def options_key(self) -> str:
        return f"thinking_budget={self.thinking_budget};structured={self.schema.mode}"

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

    def _config(self, request: VLMRequest, n: int, structured: bool = False) -> Any:
        types = self._types
        config = types.GenerateContentConfig(temperature=request.temperature)
        if structured:
            config.response_mime_type = "application/json"
            config.response_schema = schema.gemini_schema()
        if n > 1:
            config.candidate_count = n
        if self.thinking_budget is not None:
            config.thinking_config = types.ThinkingConfig(thinking_budget=self.thinking_budget)
        return config

    async def _send(self, request: VLMRequest, n: int, structured: bool) -> list[VLMReply]:
        from google.genai import errors

        what = self._what(request)

        async def call() -> Any:
            try:
                return await self._client.aio.models.generate_content(
                    model=self.model,
                    contents=self._contents(request),
                    config=self._config(request, n, structured),
                )
            except errors.APIError as err:
                detail = self._scrub(err, None)
                raise self._status_error(
                    err.code, err, detail, err.response, what, structured
                ) from err
            except Exception as err:
                # httpx / httpx2 transport errors: a timeout, a refused or dropped connection
                if any(
                    n in type(err).__name__
                    for n in ("Timeout", "Connect", "RemoteProtocol", "ReadError")
                ):
                    raise TransientError(type(err).__name__) from err
                raise MalformedReplyError(f"{type(err).__name__}: {self._scrub(err)}") from err

        response, latency = await self._timed(call, what)
        usage = response.usage_metadata
        tin = getattr(usage, "prompt_token_count", None)
        tout = getattr(usage, "candidates_token_count", None)
        if tout is not None and getattr(usage, "thoughts_token_count", None):
            tout += usage.thoughts_token_count  # thinking tokens are billed as output
        texts = []
        for cand in (response.candidates or [])[:n]:
            parts = cand.content.parts if cand.content and cand.content.parts else []
            texts.append("".join(p.text for p in parts if p.text and not p.thought))
        return split_usage(texts, n, latency, tin, tout, self.model, self.prices, structured)

    async def preflight(self) -> None:
        """Before perception: the server answers, the key is accepted, the model exists
        and takes a video; with ``structured="auto"`` the schema is probed once. Any
        failure is a one-line ConfigError (no retries, a short timeout)."""
        from google.genai import errors

        types = self._types
        who = f"gemini {self.model} at {self.base_url}"
        quick = types.HttpOptions(timeout=4000)
        try:
            await self._client.aio.models.get(
                model=self.model, config=types.GetModelConfig(http_options=quick)
            )
            video = types.Part(
                inline_data=types.Blob(data=tiny_mp4(), mime_type="video/mp4"),
                video_metadata=types.VideoMetadata(fps=2.0),
            )
            probe = [types.Content(role="user", parts=[video, types.Part(text="Reply OK.")])]
            base = types.GenerateContentConfig(max_output_tokens=8)
            await self._client.aio.models.generate_content(
                model=self.model, contents=probe, config=base
            )
            if self.schema.mode == "auto":
                structured = self._config(
                    VLMRequest("analysis", "", "preflight", temperature=0.0), 1, True
                )
                structured.max_output_tokens = 64
                try:
                    await self._client.aio.models.generate_content(
                        model=self.model,
                        contents="Reply with an empty analysis.",
                        config=structured,
                    )
                    self.schema.decide(True)
                except errors.APIError as err:
                    if err.code not in (400, 422):
                        raise
                    self.schema.decide(False, self._scrub(err))
        except errors.APIError as err:
            fatal = configuration_error(err.code, who, self._scrub(err, None))
            if fatal is not None:
                raise fatal from err
            if err.code == 400:
                raise ConfigError(
                    f"{who}: the model refused a video request (HTTP 400: {self._scrub(err)[:120]}); "
                    "choose a model that takes video (e.g. gemini-2.5-flash)"
                ) from err
            raise ConfigError(
                f"{who}: pre-flight request failed (HTTP {err.code}); check the server"
            ) from err
        except Exception as err:
            raise unreachable(who, err, self._scrub(err)) from err
