"""``CachedBackend(inner, cache)``: a backend that answers from the response cache and
asks ``inner`` only for the samples it has not stored, the way an httpx transport wraps
another. It is not in the registry: it wraps whichever backend was chosen.

Replies are keyed per sample (:func:`~readtheroom.stage2.cache.sample_key`), and the key
holds no strategy: the K analyses of a clip are one sample set, so ``consistency``,
``critique`` and ``single`` over the same clip and cache share them.

Only answers are stored: a reply that is empty (no ``choices``, null content) or that
its purpose's parser cannot read is recorded as a failure and asked again next time,
so a broken server cannot poison the cache for a healthy one.
"""

from __future__ import annotations

import dataclasses

from readtheroom.stage2.backends.base import VLMBackend, VLMReply, VLMRequest
from readtheroom.stage2.cache import Answer, CachedReply, ReplyStore, SampleOrigin, sample_key
from readtheroom.stage2.parsing import readable


class CachedBackend:
    """Same ``name``, ``model`` and ``options_key`` as ``inner`` (so keys do not depend on
    the wrapper); ``cache.hits`` / ``cache.misses`` count what it saved."""

    def __init__(self, inner: VLMBackend, cache: ReplyStore) -> None:
        self.inner = inner
        self.cache = cache
        self.name = inner.name
        self.model = inner.model

    def __repr__(self) -> str:
        return f"CachedBackend({self.inner!r}, {self.cache.path})"

    @property
    def options_key(self) -> str:
        return self.inner.options_key

    def key(self, request: VLMRequest, content_key: str) -> str:
        return sample_key(self.name, self.model, self.options_key, request.seed, content_key)

    async def preflight(self) -> None:
        check = getattr(self.inner, "preflight", None)
        if check is not None:
            await check()

    async def aclose(self) -> None:
        await self.inner.aclose()

    async def generate(self, request: VLMRequest) -> list[VLMReply]:
        if len(request.content_keys) != len(request.sample_indices):
            return await self.inner.generate(request)  # nothing to key on: pass through
        keys = [self.key(request, c) for c in request.content_keys]
        replies = [served(self.cache.get(key)) for key in keys]
        missing = [j for j, r in enumerate(replies) if r is None]
        if missing:
            ask = dataclasses.replace(
                request,
                sample_indices=tuple(request.sample_indices[j] for j in missing),
                content_keys=tuple(request.content_keys[j] for j in missing),
            )
            fresh = await self.inner.generate(ask)
            for j, reply in zip(missing, fresh, strict=True):
                replies[j] = reply
                if not reply.cached:
                    self._store(request, keys[j], j, reply)
        return [r for r in replies if r is not None]

    def _store(self, request: VLMRequest, key: str, j: int, reply: VLMReply) -> None:
        """Keep sample ``j``'s fresh reply: as an answer if its parser reads it, else as a
        failure that is asked again next time."""
        origin = SampleOrigin(
            key,
            content=request.content_keys[j],
            backend=self.name,
            model=self.model,
            purpose=request.purpose,
            sample_index=request.sample_indices[j],
        )
        if not readable(request.purpose, reply.text):
            self.cache.put_failure(origin, text=reply.text)
            return
        answer = Answer(
            temperature=request.temperature,
            # the file's hash, for the record: the key holds the frames' (stage2.cache)
            media_sha256=request.clip.media_sha256 if request.clip else "",
            prompt=request.prompt,
            text=reply.text,
            latency_s=reply.latency_s,
            tokens_in=reply.tokens_in,
            tokens_out=reply.tokens_out,
            cost_usd=reply.cost_usd,
            structured=reply.structured,
        )
        self.cache.put(origin, answer)


def served(hit: CachedReply | None) -> VLMReply | None:
    """A stored answer as the reply a backend gives, marked ``cached`` (None for a miss);
    the one lookup result both this wrapper and ``replay`` serve."""
    if hit is None:
        return None
    return VLMReply(
        hit.text,
        hit.latency_s,
        hit.tokens_in,
        hit.tokens_out,
        hit.cost_usd,
        cached=True,
        structured=hit.structured,
    )
