"""The Stage II reasoner: a strategy's prompts through a backend and the cache, then the
action prompt. Probe is the default and the fallback: deferral, an unparseable reply
after its retry, or a backend that fails after its retries all end in Probe with the
reason in ``justification``."""

from __future__ import annotations

import asyncio
import logging
from dataclasses import asdict
from typing import Any

from readtheroom.errors import BackendError, ConfigError, ParseError
from readtheroom.records import Action, Clip, Intent, ReasoningResult, VLMCall
from readtheroom.stage2.backends.base import VLMBackend, VLMReply, VLMRequest, create_backend
from readtheroom.stage2.cache import ResponseCache, content_key, request_key
from readtheroom.stage2.context import ClipContext
from readtheroom.stage2.parsing import parse_action
from readtheroom.stage2.prompts import PromptSet, load_prompt_set
from readtheroom.stage2.strategies import STRATEGIES, Outcome, Session, Strategy

log = logging.getLogger(__name__)


class Reasoner:
    """``await Reasoner(backend, strategy="consistency").reason(clip, ctx)``.

    ``k`` samples at ``temperature``; ``eta`` is the u_SC deferral threshold. Replies go
    through ``cache`` (the same run twice makes no second call). ``seed`` seeds the
    backends that sample locally (heuristic); a VLM's own sampling is not seedable here.
    """

    def __init__(
        self,
        backend: VLMBackend,
        strategy: str | Strategy = "consistency",
        prompts: str | PromptSet = "paper",
        cache: ResponseCache | None = None,
        *,
        k: int = 5,
        temperature: float = 0.7,
        eta: float = 0.4,
        seed: int = 0,
    ) -> None:
        if k < 1:
            raise ConfigError(f"k = {k}; the number of samples must be at least 1")
        if not 0.0 <= eta <= 1.0:
            raise ConfigError(f"eta = {eta}; the deferral threshold is a fraction in [0, 1]")
        self.backend = backend
        self.strategy: Strategy = (
            STRATEGIES.create(strategy) if isinstance(strategy, str) else strategy
        )
        self.prompts = load_prompt_set(prompts) if not isinstance(prompts, PromptSet) else prompts
        self.cache = cache
        self.k = k
        self.temperature = temperature
        self.eta = eta
        self.seed = seed

    def _asker(self, clip: Clip, ctx: ClipContext | None, calls: list[VLMCall]) -> Any:
        backend = self.backend

        async def ask(
            purpose: str, prompt: str, indices: tuple[int, ...], video: bool, **fields: Any
        ) -> list[VLMCall]:
            media = clip.media_sha256 if video else ""
            contents = [
                content_key(
                    purpose=purpose,
                    prompt=prompt,
                    media_sha256=media,
                    temperature=self.temperature,
                    sample_index=i,
                )
                for i in indices
            ]
            options = f"{backend.options_key};seed={self.seed}"
            keys = [request_key(backend.name, backend.model, options, c) for c in contents]
            replies: dict[int, VLMReply] = {}
            if self.cache is not None:
                for i, key in zip(indices, keys, strict=True):
                    hit = self.cache.get(key)
                    if hit is not None:
                        replies[i] = VLMReply(
                            hit.text,
                            hit.latency_s,
                            hit.tokens_in,
                            hit.tokens_out,
                            hit.cost_usd,
                            cached=True,
                        )
            missing = [j for j, i in enumerate(indices) if i not in replies]
            if missing:
                request = VLMRequest(
                    purpose=purpose,
                    prompt=prompt,
                    event_id=clip.event_id,
                    clip=clip if video else None,
                    temperature=self.temperature,
                    sample_indices=tuple(indices[j] for j in missing),
                    context=ctx,
                    content_keys=tuple(contents[j] for j in missing),
                    seed=self.seed,
                    **fields,
                )
                fresh = await backend.generate(request)
                for j, reply in zip(missing, fresh, strict=True):
                    replies[indices[j]] = reply
                    if self.cache is not None and not reply.cached:
                        self.cache.put(
                            keys[j],
                            content=contents[j],
                            backend=backend.name,
                            model=backend.model,
                            purpose=purpose,
                            sample_index=indices[j],
                            temperature=self.temperature,
                            media_sha256=media,
                            prompt=prompt,
                            text=reply.text,
                            latency_s=reply.latency_s,
                            tokens_in=reply.tokens_in,
                            tokens_out=reply.tokens_out,
                            cost_usd=reply.cost_usd,
                        )
            out = []
            for i, key in zip(indices, keys, strict=True):
                r = replies[i]
                call = VLMCall(
                    backend=backend.name,
                    model=backend.model,
                    purpose=purpose,
                    text=r.text,
                    sample_index=i,
                    latency_s=0.0 if r.cached else r.latency_s,
                    tokens_in=r.tokens_in,
                    tokens_out=r.tokens_out,
                    cost_usd=0.0 if r.cached else r.cost_usd,
                    cached=r.cached,
                    request_key=key,
                )
                calls.append(call)
                out.append(call)
            return out

        return ask

    async def reason(self, clip: Clip, ctx: ClipContext | None = None) -> ReasoningResult:
        """Analyses, synthesis, uncertainty and action for one clip."""
        loop = asyncio.get_running_loop()
        t0 = loop.time()
        calls: list[VLMCall] = []
        timings: dict[str, float] = {}
        session = Session(
            clip, ctx, self.prompts, self._asker(clip, ctx, calls), self.k, self.eta, timings
        )
        try:
            outcome = await self.strategy.run(session)
        except BackendError as err:
            log.warning("event %s: %s; Probe", clip.event_id, err)
            timings["total"] = loop.time() - t0
            return self._result(
                clip, None, Action.PROBE, f"backend failed: {err}", True, calls, timings
            )
        if outcome.deferred:
            action, why = Action.PROBE, f"deferred: {outcome.reason}"
        else:
            t1 = loop.time()
            try:
                _, (action, why) = await session.ask_parsed(
                    "action",
                    self.prompts.action(outcome.log_text),
                    parse_action,
                    video=False,
                    log_text=outcome.log_text,
                )
            except ParseError as err:
                action, why = Action.PROBE, f"fallback: {err}"
            except BackendError as err:
                action, why = Action.PROBE, f"backend failed: {err}"
            timings["action"] = loop.time() - t1
        timings["total"] = loop.time() - t0
        deferred = outcome.deferred or why.startswith(("fallback", "backend"))
        return self._result(clip, outcome, action, why, deferred, calls, timings)

    def _result(
        self,
        clip: Clip,
        outcome: Outcome | None,
        action: Action,
        why: str,
        deferred: bool,
        calls: list[VLMCall],
        timings: dict[str, float],
    ) -> ReasoningResult:
        return ReasoningResult(
            event_id=clip.event_id,
            strategy=self.strategy.name,
            analyses=outcome.analyses if outcome else (),
            analysis_intents=outcome.analysis_intents if outcome else (),
            synthesis=outcome.synthesis if outcome else "",
            contradictions=outcome.contradictions if outcome else "",
            intent=outcome.intent if outcome else Intent.INCONCLUSIVE,
            uncertainty=outcome.uncertainty if outcome else 1.0,
            action=action,
            justification=why,
            deferred=deferred,
            calls=tuple(calls),
            timings_s=dict(timings),
            p_interact=outcome.p_interact if outcome else None,
        )


def result_to_dict(result: ReasoningResult) -> dict[str, Any]:
    """The calls.jsonl row of one result (plain JSON types)."""
    d = asdict(result)
    d["analysis_intents"] = [i.value for i in result.analysis_intents]
    d["intent"] = result.intent.value
    d["action"] = result.action.value
    d["analyses"] = list(result.analyses)
    d["calls"] = [asdict(c) for c in result.calls]
    return d


def result_from_dict(d: dict[str, Any]) -> ReasoningResult:
    return ReasoningResult(
        event_id=str(d["event_id"]),
        strategy=str(d["strategy"]),
        analyses=tuple(d.get("analyses", ())),
        analysis_intents=tuple(Intent(i) for i in d.get("analysis_intents", ())),
        synthesis=str(d.get("synthesis", "")),
        contradictions=str(d.get("contradictions", "")),
        intent=Intent(d["intent"]),
        uncertainty=float(d["uncertainty"]),
        action=Action(d["action"]),
        justification=str(d.get("justification", "")),
        deferred=bool(d["deferred"]),
        calls=tuple(VLMCall(**c) for c in d.get("calls", ())),
        timings_s={str(k): float(v) for k, v in d.get("timings_s", {}).items()},
        p_interact=None if d.get("p_interact") is None else float(d["p_interact"]),
    )


def build_reasoner(
    vlm: str,
    backend_options: dict[str, Any] | None = None,
    cache: ResponseCache | None = None,
    **reasoner_options: Any,
) -> Reasoner:
    """A :class:`Reasoner` over the named backend. The ``replay`` backend answers from the
    response cache alone, so it is handed the same ``cache`` as the reasoner."""
    options = dict(backend_options or {})
    if vlm == "replay":
        options.setdefault("cache", cache)
    return Reasoner(create_backend(vlm, **options), cache=cache, **reasoner_options)
