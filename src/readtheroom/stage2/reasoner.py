"""The Stage II reasoner: a strategy's prompts through a backend (wrapped by the response
cache when there is one), then the action prompt. Probe is the default and the fallback.
Each result carries an explicit status: ``answered`` (the action prompt chose),
``deferred`` (the paper's uncertainty rules: u_SC > eta, unresolved contradictions or
inconclusive claims) or ``failed`` (``failure`` = ``backend`` after its retries, or
``parse`` for a reply still unreadable after its retry); both of the last end in Probe
with the reason in ``justification``. A configuration error (bad key, unknown model) is
not a failure of one event: it propagates."""

from __future__ import annotations

import asyncio
import logging
from dataclasses import asdict
from typing import Any

from readtheroom.errors import BackendError, ConfigError, ParseError
from readtheroom.records import Action, Clip, Intent, ReasoningResult, ReasoningStatus, VLMCall
from readtheroom.stage2.backends.base import VLMBackend, VLMRequest, create_backend
from readtheroom.stage2.backends.cached import CachedBackend
from readtheroom.stage2.cache import ReplyStore, content_key, sample_key
from readtheroom.stage2.context import ClipContext
from readtheroom.stage2.parsing import parse_action
from readtheroom.stage2.prompts import PromptSet, load_prompt_set
from readtheroom.stage2.strategies import DEFAULT_ETA, STRATEGIES, Outcome, Session, Strategy

log = logging.getLogger(__name__)


class Reasoner:
    """``await Reasoner(backend, strategy="consistency").reason(clip, ctx)``.

    ``k`` samples at ``temperature``; ``eta`` is the u_SC deferral threshold (default
    0.3: the paper's 4+/5 rule, see ``strategies.DEFAULT_ETA``). With a ``cache`` the
    backend is wrapped in :class:`CachedBackend` (the same run twice makes no second
    call; strategies share the K analyses of a clip). ``seed`` seeds the backends that
    sample locally (heuristic); a VLM's own sampling is not seedable here.
    """

    def __init__(
        self,
        backend: VLMBackend,
        strategy: str | Strategy = "consistency",
        prompts: str | PromptSet = "paper",
        cache: ReplyStore | None = None,
        *,
        k: int = 5,
        temperature: float = 0.7,
        eta: float = DEFAULT_ETA,
        seed: int = 0,
    ) -> None:
        if k < 1:
            raise ConfigError(f"k = {k}; the number of samples must be at least 1")
        if not 0.0 <= eta <= 1.0:
            raise ConfigError(f"eta = {eta}; the deferral threshold is a fraction in [0, 1]")
        if cache is not None and not isinstance(backend, CachedBackend):
            backend = CachedBackend(backend, cache)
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

    async def preflight(self) -> None:
        """The backend's pre-flight check (server, key, model, media; remote backends
        only): a one-line ConfigError before any clip is cut or perception runs."""
        check = getattr(self.backend, "preflight", None)
        if check is not None:
            await check()

    def _asker(self, clip: Clip, ctx: ClipContext | None, calls: list[VLMCall]) -> Any:
        backend = self.backend

        async def ask(
            purpose: str, prompt: str, indices: tuple[int, ...], video: bool, **fields: Any
        ) -> list[VLMCall]:
            # what the clip shows, not its file's bytes (see stage2.cache)
            media = clip.frames_sha256 if video else ""
            contents = tuple(
                content_key(
                    purpose=purpose,
                    prompt=prompt,
                    frames_sha256=media,
                    temperature=self.temperature,
                    sample_index=i,
                )
                for i in indices
            )
            request = VLMRequest(
                purpose=purpose,
                prompt=prompt,
                event_id=clip.event_id,
                clip=clip if video else None,
                temperature=self.temperature,
                sample_indices=indices,
                context=ctx,
                content_keys=contents,
                seed=self.seed,
                **fields,
            )
            replies = await backend.generate(request)
            out = []
            for i, content, r in zip(indices, contents, replies, strict=True):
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
                    request_key=sample_key(
                        backend.name, backend.model, backend.options_key, self.seed, content
                    ),
                    structured=r.structured,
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
                clip, None, Action.PROBE, f"backend failed: {err}", calls, timings, "backend"
            )
        failure = outcome.failure
        if outcome.status is ReasoningStatus.DEFERRED:
            action, why = Action.PROBE, f"deferred: {outcome.reason}"
        elif outcome.status is ReasoningStatus.FAILED:
            action, why = Action.PROBE, f"unreadable reply: {outcome.reason}"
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
                action, why, failure = Action.PROBE, f"unreadable reply: {err}", "parse"
            except BackendError as err:
                action, why, failure = Action.PROBE, f"backend failed: {err}", "backend"
            timings["action"] = loop.time() - t1
        timings["total"] = loop.time() - t0
        return self._result(clip, outcome, action, why, calls, timings, failure)

    def _result(
        self,
        clip: Clip,
        outcome: Outcome | None,
        action: Action,
        why: str,
        calls: list[VLMCall],
        timings: dict[str, float],
        failure: str = "",
    ) -> ReasoningResult:
        if failure:
            status = ReasoningStatus.FAILED
        elif outcome is not None and outcome.status is ReasoningStatus.DEFERRED:
            status = ReasoningStatus.DEFERRED
        else:
            status = ReasoningStatus.ANSWERED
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
            deferred=status is ReasoningStatus.DEFERRED,
            calls=tuple(calls),
            timings_s=dict(timings),
            p_interact=outcome.p_interact if outcome else None,
            status=status,
            failure=failure,
        )


def result_to_dict(result: ReasoningResult) -> dict[str, Any]:
    """The calls.jsonl row of one result (plain JSON types)."""
    d = asdict(result)
    d["analysis_intents"] = [i.value for i in result.analysis_intents]
    d["intent"] = result.intent.value
    d["action"] = result.action.value
    d["status"] = result.status.value
    d["analyses"] = list(result.analyses)
    d["calls"] = [asdict(c) for c in result.calls]
    return d


def _status_of(d: dict[str, Any]) -> tuple[ReasoningStatus, str]:
    """A row's status; rows written before statuses existed are read from their
    ``deferred`` flag and justification prefix."""
    if "status" in d:
        return ReasoningStatus(d["status"]), str(d.get("failure", ""))
    why = str(d.get("justification", ""))
    if why.startswith("backend"):
        return ReasoningStatus.FAILED, "backend"
    if why.startswith("fallback"):
        return ReasoningStatus.FAILED, "parse"
    if d.get("deferred"):
        return ReasoningStatus.DEFERRED, ""
    return ReasoningStatus.ANSWERED, ""


def result_from_dict(d: dict[str, Any]) -> ReasoningResult:
    status, failure = _status_of(d)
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
        deferred=status is ReasoningStatus.DEFERRED,
        calls=tuple(VLMCall(**c) for c in d.get("calls", ())),
        timings_s={str(k): float(v) for k, v in d.get("timings_s", {}).items()},
        p_interact=None if d.get("p_interact") is None else float(d["p_interact"]),
        status=status,
        failure=failure,
    )


def build_reasoner(
    vlm: str,
    backend_options: dict[str, Any] | None = None,
    cache: ReplyStore | None = None,
    **reasoner_options: Any,
) -> Reasoner:
    """A :class:`Reasoner` over the named backend, wrapped by ``cache``. The ``replay``
    backend answers from the response cache alone: it is handed the cache instead."""
    options = dict(backend_options or {})
    if vlm == "replay":
        options.setdefault("cache", cache)
        return Reasoner(create_backend(vlm, **options), **reasoner_options)
    return Reasoner(create_backend(vlm, **options), cache=cache, **reasoner_options)


def check_backend(vlm: str, backend_options: dict[str, Any] | None = None) -> None:
    """Pre-flight for callers that build their reasoner elsewhere (``readtheroom run``):
    a throwaway backend of the same options runs its check in its own event loop (a
    backend belongs to one loop). Backends without a check (heuristic, replay) pass."""
    if vlm == "replay":
        return
    backend = create_backend(vlm, **dict(backend_options or {}))
    check = getattr(backend, "preflight", None)
    if check is None:
        return

    async def go() -> None:
        try:
            await check()
        finally:
            await backend.aclose()

    asyncio.run(go())
