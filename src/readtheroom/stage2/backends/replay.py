"""``replay``: answers from the response cache alone, to re-run an evaluation at no cost.

It matches a request's content (purpose, prompt, media hash, temperature, sample index)
against replies any backend stored, newest first (``model`` narrows it to one model).
"""

from __future__ import annotations

import os

from readtheroom.errors import ConfigError, StageTwoError
from readtheroom.stage2.backends.base import VLM_BACKENDS, VLMReply, VLMRequest
from readtheroom.stage2.cache import ResponseCache


@VLM_BACKENDS.register("replay")
class ReplayBackend:
    name = "replay"

    def __init__(
        self, cache: ResponseCache | str | os.PathLike[str] | None = None, model: str | None = None
    ) -> None:
        if cache is None:
            raise ConfigError("replay backend needs a response cache; pass --cache PATH")
        self.cache = cache if isinstance(cache, ResponseCache) else ResponseCache(cache)
        self.source_model = model
        self.model = model or "any"

    @property
    def options_key(self) -> str:
        return ""

    async def aclose(self) -> None:
        return None

    async def generate(self, request: VLMRequest) -> list[VLMReply]:
        out = []
        for index, key in zip(request.sample_indices, request.content_keys, strict=True):
            hit = self.cache.find(key, self.source_model)
            if hit is None:
                raise StageTwoError(
                    f"replay: no cached reply for event {request.event_id} "
                    f"({request.purpose}, sample {index}) in {self.cache.path}; "
                    "run once with a real backend (--vlm gemini|openai|heuristic) first"
                )
            out.append(
                VLMReply(
                    hit.text,
                    hit.latency_s,
                    hit.tokens_in,
                    hit.tokens_out,
                    hit.cost_usd,
                    cached=True,
                    structured=hit.structured,
                )
            )
        return out
