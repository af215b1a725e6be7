"""``heuristic``: the embedded default and a real baseline, no model.

It reads the focal person's keypoint track (``ClipContext``) and answers every Stage II
prompt in the format a VLM would: analyses with ``Answer:`` / ``Evidence: [mm:ss]`` /
``Overall intention:``, the majority-vote synthesis, the contradiction list, the
verification and the action. Samples differ the way a VLM's do at temperature > 0 (a
subtle cue missed, a timestamp off by a second, a borderline verdict flipped), and are
deterministic for a seed.
"""

from __future__ import annotations

import time
import zlib
from collections import Counter
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from readtheroom.errors import ParseError, StageTwoError
from readtheroom.options import PluginOptions, option
from readtheroom.records import Intent
from readtheroom.stage2.backends.base import VLM_BACKENDS, VLMReply, VLMRequest
from readtheroom.stage2.cues import Cue, CueSummary, read_cues
from readtheroom.stage2.parsing import (
    analysis_intent,
    parse_contradictions,
    parse_evidence,
    parse_intent,
)

if TYPE_CHECKING:
    from readtheroom.stage2.context import ClipContext


def _mmss(t_s: float) -> str:
    t = max(0, round(t_s))
    return f"{t // 60:02d}:{t % 60:02d}"


def _verdict(logit: float, margin: float) -> Intent:
    if logit > margin:
        return Intent.INTERACT
    if logit < -margin:
        return Intent.NO_INTENT
    return Intent.INCONCLUSIVE


_ANSWER = {
    Intent.INTERACT: "showing openness to an interaction with the robot",
    Intent.NO_INTENT: "showing no intent to interact with the robot",
    Intent.INCONCLUSIVE: "showing no clear signal either way; the intent is unclear",
}


@dataclass(frozen=True)
class HeuristicOptions(PluginOptions):
    """``noise``, ``margin`` and ``offset`` are tuned constants, not command-line flags."""

    model: str = option("keypoint-cues-v2", "name recorded with its answers")
    noise: float = option(0.5, "sd of the Gaussian noise on the cue logit", min=0.0, cli=False)
    margin: float = option(1.0, "logit beyond which a sample decides", min=0.0, cli=False)
    offset: float = option(1.0, "shift of the cue logit", cli=False)


@VLM_BACKENDS.register("heuristic", options=HeuristicOptions)
class HeuristicBackend:
    """Keypoint-cue reasoner (readtheroom.stage2.cues). Each sample reads the cue logit
    with Gaussian noise of sd ``noise`` (a VLM at temperature > 0 weighs the same clip
    differently from sample to sample), shifted by ``offset``, and says Interact above
    ``margin``, No Intent below ``-margin``, Inconclusive between: clear clips come out
    unanimous, borderline ones split, so u_SC means something. ``noise``, ``margin`` and
    ``offset`` were tuned for action accuracy on the simulator's train split
    (bench/bench_heuristic.py). The request's seed makes the samples reproducible."""

    name = "heuristic"

    def __init__(self, options: HeuristicOptions | None = None) -> None:
        o = options or HeuristicOptions()
        self.model = o.model
        self.noise = o.noise
        self.margin = o.margin
        self.offset = o.offset
        # the cues of the clip last read: its K analyses (and critique) read the same
        # track, and reading it is most of this backend's time. Held by identity (the
        # context is frozen, and holding it keeps its id from being reused).
        self._last_read: tuple[ClipContext, CueSummary] | None = None

    @property
    def options_key(self) -> str:
        return f"noise={self.noise};margin={self.margin};offset={self.offset}"

    async def aclose(self) -> None:
        return None

    def _summary(self, request: VLMRequest) -> CueSummary:
        ctx = request.context
        if ctx is None:
            raise StageTwoError(
                f"event {request.event_id}: the heuristic backend needs the ClipContext "
                "(keypoint track); pass it to Reasoner.reason"
            )
        last = self._last_read
        if last is not None and last[0] is ctx:
            return last[1]
        summary = read_cues(ctx.focal_track, ctx.t_start_s, ctx.fps)
        self._last_read = (ctx, summary)
        return summary

    async def generate(self, request: VLMRequest) -> list[VLMReply]:
        out = []
        for index in request.sample_indices:
            t0 = time.perf_counter()
            text = self.answer(request, index)
            out.append(VLMReply(text, latency_s=time.perf_counter() - t0, cost_usd=0.0))
        return out

    def answer(self, request: VLMRequest, sample_index: int) -> str:
        purpose = request.purpose
        if purpose == "analysis":
            return self._analysis(request, sample_index)
        if purpose == "synthesis":
            return self._synthesis(request.analyses)
        if purpose == "contradictions":
            return self._contradictions(request.analyses)
        if purpose == "critique":
            return self._critique(request)
        if purpose == "action":
            return self._action(request.log_text)
        raise StageTwoError(f"heuristic backend: unknown prompt purpose {purpose!r}")

    # --- independent analysis -------------------------------------------------------
    @staticmethod
    def _rng(seed: int, event_id: str, sample_index: int) -> np.random.Generator:
        return np.random.default_rng([seed, zlib.crc32(event_id.encode()), sample_index])

    def _analysis(self, request: VLMRequest, sample_index: int) -> str:
        summary = self._summary(request)
        rng = self._rng(request.seed, request.event_id, sample_index)
        kept: list[Cue] = []
        for cue in summary.cues:
            subtle = abs(cue.weight) < 0.7
            if rng.random() < (0.65 if subtle else 0.92):
                shift = float(rng.choice([-1.0, 0.0, 0.0, 0.0, 1.0]))
                kept.append(Cue(max(0.0, cue.t_s + shift), cue.t_end_s, cue.text, cue.weight))
        score = summary.score + self.offset + float(rng.normal(0.0, self.noise))
        intent = _verdict(score, self.margin) if summary.vector_seen else Intent.INCONCLUSIVE
        if kept and summary.vector_seen:
            # the cue that speaks most for the verdict reached
            sign = {Intent.INTERACT: 1.0, Intent.NO_INTENT: -1.0}.get(intent, 0.0)
            lead = max(kept, key=lambda c: sign * c.weight if sign else abs(c.weight)).text
            answer = f"The person's body language: {lead}, {_ANSWER[intent]}."
        elif not summary.vector_seen:
            answer = f"The person in the box is hardly visible, {_ANSWER[Intent.INCONCLUSIVE]}."
            intent = Intent.INCONCLUSIVE
        else:
            answer = f"The person's body language shows no visible reaction to the robot, {_ANSWER[intent]}."
        lines = [f"Answer: {answer}"]
        lines += [f"Evidence: [{_mmss(c.t_s)}] {c.text}" for c in kept]
        if not kept:
            lines.append("Evidence: [00:00] no distinct micro-cue toward the camera")
        lines.append(f"Overall intention: {intent.value}")
        return "\n".join(lines)

    # --- self-consistency -----------------------------------------------------------
    @staticmethod
    def _claims(analyses: tuple[str, ...]) -> Counter[str]:
        votes: Counter[str] = Counter()
        for a in analyses:
            # one vote per analysis and claim, counted in the order claims appear (a set
            # would order ties by PYTHONHASHSEED and make the synthesis text vary)
            votes.update(dict.fromkeys((e.text for e in parse_evidence(a)), 1))
        return votes

    def _synthesis(self, analyses: tuple[str, ...]) -> str:
        k = len(analyses)
        intents = Counter(analysis_intent(a) or Intent.INCONCLUSIVE for a in analyses)
        claims = self._claims(analyses)
        times: dict[str, Counter[str]] = {}
        for a in analyses:
            for e in parse_evidence(a):
                times.setdefault(e.text, Counter())[_mmss(e.t_s)] += 1
        lines = ["vote_summary:"]
        final = []
        for claim, n in claims.most_common():
            share = n / k
            decision = (
                "include" if share >= 0.8 else "exclude" if n <= max(1, k // 5) else "inconclusive"
            )
            when = times[claim].most_common(1)[0][0]
            lines += [
                f"  - behavior: {claim}",
                f"    votes: {n}/{k}",
                f"    time: {when}",
                f"    decision: {decision}",
            ]
            if decision == "include":
                final.append(f"  - [{when}] {claim} (votes: {n}/{k})")
            elif decision == "inconclusive":
                final.append(f"  - [{when}] {claim} (inconclusive, {n} vs {k - n})")
        top, n_top = intents.most_common(1)[0]
        lines.append("contradictions:")
        if len(intents) > 1:
            (a, na), (b, nb) = intents.most_common(2)
            winner = "position_A" if na / k >= 0.8 else "Inconclusive"
            lines += [
                "  - issue: the person's intention to interact",
                f'    position_A: "{a.value}" (votes: {na}/{k})',
                f'    position_B: "{b.value}" (votes: {nb}/{k})',
                f"    winner: {winner}",
            ]
        lines.append("Final log (Majority Vote):")
        lines += final or ["  - [00:00] no behaviour reached a majority"]
        overall = top if n_top / k >= 0.8 else Intent.INCONCLUSIVE
        lines.append(f"Overall intention: {overall.value} (votes: {n_top}/{k})")
        return "\n".join(lines)

    # --- self-critique --------------------------------------------------------------
    def _contradictions(self, analyses: tuple[str, ...]) -> str:
        k = len(analyses)
        issues: list[str] = []
        intents = [analysis_intent(a) or Intent.INCONCLUSIVE for a in analyses]
        if len(set(intents)) > 1:
            issues.append(" - issue: the person's overall intention to interact")
            issues.append("   candidates:")
            for i, intent in enumerate(intents):
                issues += [
                    f"   - analysis: {i + 1}",
                    f'     quote: "Overall intention: {intent.value}"',
                ]
        for claim, n in self._claims(analyses).items():
            if 0 < n < k:
                issues += [f" - issue: whether the person {claim}", "   candidates:"]
                for i, a in enumerate(analyses):
                    if claim in {e.text for e in parse_evidence(a)}:
                        issues += [f"   - analysis: {i + 1}", f'     quote: "{claim}"']
                        break
        return "\n".join(issues) if issues else "contradictions: []"

    def _critique(self, request: VLMRequest) -> str:
        summary = self._summary(request)
        overall = (
            _verdict(summary.score + self.offset, self.margin)
            if summary.vector_seen
            else Intent.INCONCLUSIVE
        )
        seen = {c.text for c in summary.cues}
        try:
            disputed = parse_contradictions(request.contradictions)
        except ParseError:
            disputed = ()
        lines = ["contradictions:"]
        for issue in disputed:
            lines.append(f" - issue: {issue.issue}")
            lines.append("   candidates:")
            for cand in issue.candidates:
                if "intention" in issue.issue:
                    try:
                        claimed = parse_intent(cand.quote).intent
                    except ParseError:
                        claimed = Intent.INCONCLUSIVE
                    check = (
                        "inconclusive"
                        if overall is Intent.INCONCLUSIVE
                        else ("supported" if claimed is overall else "refuted")
                    )
                else:
                    check = "supported" if cand.quote in seen else "refuted"
                lines += [
                    f"   - analysis: {cand.analysis}",
                    f'     quote: "{cand.quote}"',
                    f"     video_check: {check}",
                    "     indicators: [head orientation, wrists, distance track]",
                ]
            if "intention" in issue.issue and overall is Intent.INCONCLUSIVE:
                lines.append(
                    " - resolution to the issue: inconclusive, the cues are too weak either way."
                )
            else:
                lines.append(" - resolution to the issue: settled by the visible cues.")
        lines.append("Final log (Verification):")
        lines += [f" - [{_mmss(c.t_s)}] {c.text}" for c in summary.cues] or [
            " - [00:00] no distinct cue"
        ]
        rationale = (
            max(summary.cues, key=lambda c: abs(c.weight)).text
            if summary.cues
            else "no distinct cue"
        )
        lines.append(f"Overall intention: {overall.value} (rationale: {rationale})")
        return "\n".join(lines)

    # --- action -----------------------------------------------------------------
    def _action(self, log_text: str) -> str:
        try:
            verdict = parse_intent(log_text)
        except ParseError:
            verdict = None
        intent = verdict.intent if verdict else analysis_intent(log_text)
        basis = ""
        if verdict is not None and verdict.votes is not None:
            basis = f" ({verdict.votes}/{verdict.total} analyses agree)"
        elif verdict is not None and verdict.rationale:
            basis = f" (verified: {verdict.rationale})"
        if intent is Intent.INTERACT:
            return f"Approach to interact. The person's observed cues invite an interaction{basis}."
        if intent is Intent.NO_INTENT:
            return f"Leave, do not interact. The person shows no interest in engaging with the robot{basis}."
        return f"Inconclusive, Keep probing. The cues are too weak or mixed to commit either way{basis}."
