"""Prompting strategies, as registered classes: ``consistency`` (K analyses, majority-vote
synthesis, u_SC deferral), ``critique`` (K analyses, contradiction extraction,
verification against the video) and ``single`` (one analysis, the paper's baseline).

A strategy gets a :class:`Session` (the clip, its context, the prompts and an ``ask``
that goes through the cache) and returns an :class:`Outcome`; the reasoner then asks for
the action unless the outcome deferred.
"""

from __future__ import annotations

import asyncio
import re
from collections import Counter
from collections.abc import Awaitable, Callable, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Protocol, TypeVar

from readtheroom.errors import ParseError
from readtheroom.records import Clip, Intent, ReasoningStatus, VLMCall
from readtheroom.registry import Registry
from readtheroom.stage2.parsing import (
    analysis_intent,
    parse_contradictions,
    parse_intent,
    parse_verification,
)

if TYPE_CHECKING:
    from readtheroom.stage2.context import ClipContext
    from readtheroom.stage2.prompts import PromptSet

P = TypeVar("P")

# The paper's synthesis rule keeps a claim at 4+/5 and calls 3 vs 2 inconclusive, and
# defers when u_SC = 1 - max_s n_s / K > eta. With K = 5, u_SC is 0.2 for 4/5 and 0.4 for
# 3/5, so any eta in [0.2, 0.4) defers exactly the splits the rule calls inconclusive;
# 0.3 is the middle of that interval (no rounding edge). For another K it keeps "at
# least 70% agree" (7/10, 3/4 but not 2/3).
DEFAULT_ETA = 0.3
# The self-critique verifier's final log marks claims it could not settle.
_INCONCLUSIVE_CLAIM = re.compile(r"\binconclusive\b|\bunresolved\b|\bcannot\s+be\s+verified", re.I)

# ask(purpose, prompt, sample_indices, attach_clip, **structured) -> one VLMCall per index
AskFn = Callable[..., Awaitable[list[VLMCall]]]


@dataclass(frozen=True, slots=True)
class Outcome:
    analyses: tuple[str, ...]
    analysis_intents: tuple[Intent, ...]
    synthesis: str
    contradictions: str
    intent: Intent
    uncertainty: float
    status: ReasoningStatus  # ANSWERED: ask for the action; else Probe for ``reason``
    reason: str  # why deferred or failed (empty when answered)
    p_interact: float | None
    log_text: str  # what the action prompt is given
    failure: str = ""  # "parse" when an unreadable reply ended the strategy


@dataclass
class Session:
    clip: Clip
    context: ClipContext | None
    prompts: PromptSet
    ask: AskFn
    k: int
    eta: float
    timings_s: dict[str, float]

    async def ask_parsed(
        self, purpose: str, prompt: str, parse: Callable[[str], P], *, video: bool, **fields: Any
    ) -> tuple[str, P]:
        """Ask once; an unparseable reply gets one retry (a new sample), then ParseError."""
        last: ParseError | None = None
        for attempt in range(2):
            (call,) = await self.ask(purpose, prompt, (100 * attempt,), video, **fields)
            try:
                return call.text, parse(call.text)
            except ParseError as err:
                last = err
        assert last is not None
        raise ParseError(f"{purpose} reply unparseable after 1 retry: {last}")

    async def analyses(self, k: int) -> tuple[tuple[str, ...], tuple[Intent | None, ...]]:
        """K independent analyses (one concurrent batch); any that states no intent is
        asked again once, all retries together."""
        prompt = self.prompts.analysis(self.clip.kind)
        calls = await self.ask("analysis", prompt, tuple(range(k)), True)
        texts = [c.text for c in calls]
        intents = [analysis_intent(t) for t in texts]
        redo = [i for i, it in enumerate(intents) if it is None]
        if redo:
            again = await self.ask("analysis", prompt, tuple(100 + i for i in redo), True)
            for i, call in zip(redo, again, strict=True):
                texts[i], intents[i] = call.text, analysis_intent(call.text)
        return tuple(texts), tuple(intents)


def vote(intents: Sequence[Intent | None], k: int | None = None) -> tuple[Intent, float, float]:
    """Majority over the states S = {Interact, No Intent}: ``(winner, u_SC, p_interact)``
    with ``u_SC = 1 - max_s n_s / K`` (paper, Uncertainty Quantification). Inconclusive
    and unparsed samples count in K but for no state; a tie or no votes is Inconclusive."""
    k = k or len(intents)
    counts = Counter(i for i in intents if i in (Intent.INTERACT, Intent.NO_INTENT))
    n_interact, n_no = counts[Intent.INTERACT], counts[Intent.NO_INTENT]
    top = max(n_interact, n_no)
    u_sc = 1.0 - top / k if k else 1.0
    if top == 0 or n_interact == n_no:
        winner = Intent.INCONCLUSIVE
    else:
        winner = Intent.INTERACT if n_interact > n_no else Intent.NO_INTENT
    return winner, u_sc, (n_interact / k if k else 0.0)


def _settled(intents: Sequence[Intent | None]) -> tuple[Intent, ...]:
    return tuple(i if i is not None else Intent.INCONCLUSIVE for i in intents)


class Strategy(Protocol):
    name: str

    async def run(self, session: Session) -> Outcome: ...


STRATEGIES: Registry[Strategy] = Registry("prompting strategy")


async def _timed(session: Session, stage: str, aw: Awaitable[P]) -> P:
    loop = asyncio.get_running_loop()
    t0 = loop.time()
    try:
        return await aw
    finally:
        session.timings_s[stage] = loop.time() - t0


def _unreadable(
    analyses: tuple[str, ...], intents: tuple[Intent, ...], reason: str, **kw: Any
) -> Outcome:
    """A reply stayed unreadable after its retry: a parse failure, not an uncertain clip."""
    _, u_sc, p = vote(intents) if intents else (Intent.INCONCLUSIVE, 1.0, None)
    return Outcome(
        analyses=analyses,
        analysis_intents=intents,
        synthesis=kw.get("synthesis", ""),
        contradictions=kw.get("contradictions", ""),
        intent=Intent.INCONCLUSIVE,
        uncertainty=kw.get("uncertainty", u_sc),
        status=ReasoningStatus.FAILED,
        reason=reason,
        p_interact=p,
        log_text="",
        failure="parse",
    )


@STRATEGIES.register("consistency")
class SelfConsistency:
    """K analyses at temperature tau; the majority-vote synthesis gives the log and the
    intent; the programmatic vote gives u_SC, deferring (Probe) when u_SC > eta (by
    default a 3-vs-2 split defers: see ``DEFAULT_ETA``)."""

    name = "consistency"

    async def run(self, session: Session) -> Outcome:
        analyses, raw = await _timed(session, "analyses", session.analyses(session.k))
        intents = _settled(raw)
        if all(i is None for i in raw):
            return _unreadable(
                analyses, intents, "no analysis stated an intent, even after 1 retry"
            )
        _, u_sc, p = vote(raw, session.k)
        prompt = session.prompts.consistency(analyses)
        try:
            synthesis, verdict = await _timed(
                session,
                "synthesis",
                session.ask_parsed(
                    "synthesis", prompt, parse_intent, video=False, analyses=analyses
                ),
            )
        except ParseError as err:
            return _unreadable(analyses, intents, str(err))
        deferred = u_sc > session.eta
        reason = (
            f"u_SC = {u_sc:.2f} > eta = {session.eta:.2f}: the analyses disagree"
            if deferred
            else ""
        )
        return Outcome(
            analyses=analyses,
            analysis_intents=intents,
            synthesis=synthesis,
            contradictions="",
            intent=verdict.intent,
            uncertainty=u_sc,
            status=ReasoningStatus.DEFERRED if deferred else ReasoningStatus.ANSWERED,
            reason=reason,
            p_interact=p,
            log_text=synthesis,
        )


@STRATEGIES.register("critique")
class SelfCritique:
    """K analyses; the VLM lists their contradictions, then verifies each against the
    video. Defers when a contradiction stays unresolved, the final log keeps inconclusive
    key claims, or the intention is Inconclusive (paper: "if contradictions remain
    unresolved or key claims are inconclusive"). ``uncertainty`` is the unresolved
    fraction of the contradictions (1 when Inconclusive)."""

    name = "critique"

    async def run(self, session: Session) -> Outcome:
        analyses, raw = await _timed(session, "analyses", session.analyses(session.k))
        intents = _settled(raw)
        _, _, p = vote(raw, session.k)
        kind = session.clip.kind
        try:
            contradictions, _ = await _timed(
                session,
                "contradictions",
                session.ask_parsed(
                    "contradictions",
                    session.prompts.contradictions(kind, analyses),
                    parse_contradictions,
                    video=False,
                    analyses=analyses,
                ),
            )
            prompt = session.prompts.critique(
                kind,
                analyses,
                contradictions,
                duration_s=session.clip.duration_s,
                fps=session.clip.fps,
            )
            synthesis, verification = await _timed(
                session,
                "verification",
                session.ask_parsed(
                    "critique",
                    prompt,
                    parse_verification,
                    video=True,
                    analyses=analyses,
                    contradictions=contradictions,
                ),
            )
        except ParseError as err:
            return _unreadable(analyses, intents, str(err))
        n = len(verification.contradictions)
        unresolved = verification.unresolved
        inconclusive = verification.verdict.intent is Intent.INCONCLUSIVE
        uncertainty = 1.0 if inconclusive else (unresolved / n if n else 0.0)
        reasons = []
        if unresolved:
            reasons.append(f"{unresolved} of {n} contradiction(s) unresolved after verification")
        open_claims = [e for e in verification.final_log if _INCONCLUSIVE_CLAIM.search(e.text)]
        if open_claims:
            reasons.append(f"the final log keeps {len(open_claims)} inconclusive claim(s)")
        if inconclusive:
            reasons.append("the verified overall intention is Inconclusive")
        return Outcome(
            analyses=analyses,
            analysis_intents=intents,
            synthesis=synthesis,
            contradictions=contradictions,
            intent=verification.verdict.intent,
            uncertainty=uncertainty,
            status=ReasoningStatus.DEFERRED if reasons else ReasoningStatus.ANSWERED,
            reason="; ".join(reasons),
            p_interact=p,
            log_text=synthesis,
        )


@STRATEGIES.register("single")
class SinglePrompt:
    """One analysis, its own verdict: the paper's single-prompt baseline."""

    name = "single"

    async def run(self, session: Session) -> Outcome:
        analyses, raw = await _timed(session, "analyses", session.analyses(1))
        intent = raw[0]
        if intent is None:
            return _unreadable(
                analyses, _settled(raw), "the analysis states no intent, even after 1 retry"
            )
        p = {Intent.INTERACT: 1.0, Intent.NO_INTENT: 0.0}.get(intent, 0.5)
        return Outcome(
            analyses=analyses,
            analysis_intents=(intent,),
            synthesis=analyses[0],
            contradictions="",
            intent=intent,
            uncertainty=0.0,
            status=ReasoningStatus.ANSWERED,
            reason="",
            p_interact=p,
            log_text=analyses[0],
        )
