"""``replay``: answers from the response cache alone, to re-run an evaluation at no cost.

It matches a request's content (purpose, prompt, the clip's frames hash, temperature,
sample index)
against replies any backend stored, newest first (``model`` narrows it to one model).
"""

from __future__ import annotations

import os
from dataclasses import dataclass

from readtheroom.errors import ConfigError, StageTwoError
from readtheroom.options import PluginOptions, option
from readtheroom.stage2.backends.base import VLM_BACKENDS, VLMReply, VLMRequest
from readtheroom.stage2.backends.cached import served
from readtheroom.stage2.cache import ReplyStore, open_cache


@dataclass(frozen=True)
class ReplayOptions(PluginOptions):
    """``cache`` is the reasoner's own cache, handed over by ``build_reasoner``."""

    cache: ReplyStore | str | os.PathLike[str] | None = option(
        None, "the response cache to answer from", cli=False
    )
    model: str | None = option(None, "answer only with replies of this model (default: any)")


@VLM_BACKENDS.register("replay", options=ReplayOptions)
class ReplayBackend:
    name = "replay"

    def __init__(self, options: ReplayOptions | None = None) -> None:
        o = options or ReplayOptions()
        if o.cache is None:
            raise ConfigError("replay backend needs a response cache; pass --cache PATH")
        self.cache = open_cache(o.cache) if isinstance(o.cache, str | os.PathLike) else o.cache
        self.source_model = o.model
        self.model = o.model or "any"

    @property
    def options_key(self) -> str:
        return ""

    async def aclose(self) -> None:
        return None

    async def generate(self, request: VLMRequest) -> list[VLMReply]:
        out = []
        for index, key in zip(request.sample_indices, request.content_keys, strict=True):
            reply = served(self.cache.find(key, self.source_model))
            if reply is None:
                raise StageTwoError(
                    f"replay: no cached reply for event {request.event_id} "
                    f"({request.purpose}, sample {index}) in {self.cache.path}; "
                    "run once with a real backend (--vlm gemini|openai|heuristic) first"
                )
            out.append(reply)
        return out
