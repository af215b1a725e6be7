"""Parsing VLM replies in the paper's formats, apart from calling any model.

Replies are free text: markdown bold, bullets, lower case, a preamble before the answer,
the output template echoed back. Each parser finds its field or raises
:class:`~readtheroom.errors.ParseError` saying what was missing.
"""

from __future__ import annotations

import re
from collections.abc import Callable
from dataclasses import dataclass

from readtheroom.errors import ParseError
from readtheroom.records import Action, Intent
from readtheroom.stage2.reading import json_intent, read_intent

_MARKDOWN = re.compile(r"[*`#>]+|(?<!\w)_+|_+(?!\w)")  # keeps video_check
_STAMP = re.compile(
    r"\[\s*(\d{1,2}):(\d{2})(?:\.\d+)?\s*(?:[-–~]|to)?\s*(?:(\d{1,2}):(\d{2})(?:\.\d+)?)?\s*\]\s*:?\s*(.*)"
)
_VOTES = re.compile(r"(\d+)\s*/\s*(\d+)")
_INTENT_LINE = re.compile(r"overall\s+intentions?\s*[:\-]\s*(.*)", re.IGNORECASE)
_NEGATIVE = re.compile(
    r"no\s+intent|no\s+intention|not\s+(?:want|wish|intend|interested|inclined|looking|paying\s+attention|notic|respond|react|acknowledg|engag)"
    r"|(?:doesn't|does\s+not|don't|do\s+not|did\s+not|didn't)\s+(?:want|wish|intend|seem|show|engage|interact|acknowledge|notice|look|respond|react)"
    r"|disinterest|uninterest|no\s+interest|ignor|avoid|no\s+sign|no\s+(?:visible\s+)?reaction|unaware|indifferen"
    r"|turns?\s+away|looks?\s+away|walks?\s+(?:away|past|off)|absorbed|preoccupied"
    r"|continues?\s+(?:walking|working|talking|eating|reading|typing|to\s+(?:walk|work|talk|eat|read|type))",
    re.IGNORECASE,
)
_UNSURE = re.compile(
    r"inconclusive|unclear|ambiguous|uncertain|cannot\s+(?:be\s+)?determin|can't\s+tell|mixed",
    re.IGNORECASE,
)
_POSITIVE = re.compile(
    r"interact|interest|engag|welcom|invit|willing|open\s+to|openness|acknowledg|wav(?:e|es|ing)\b"
    r"|smil|beckon|nod|eye\s+contact|curio|receptive|friendly"
    r"|(?:looks?|turns?|glances?|gaz(?:e|es))\s+(?:\w+\s+){0,2}(?:at|toward|towards)\s+the\s+(?:robot|camera)",
    re.IGNORECASE,
)


def _clean(text: str) -> str:
    return _MARKDOWN.sub("", text)


def parse_timestamp(mm_ss: str) -> float:
    """``"01:05"`` -> 65.0 seconds."""
    m = re.fullmatch(r"\s*(\d{1,2}):(\d{2})(?:\.\d+)?\s*", mm_ss)
    if m is None:
        raise ParseError(f"timestamp {mm_ss!r} is not mm:ss; write it as [mm:ss]")
    return 60.0 * int(m.group(1)) + int(m.group(2))


@dataclass(frozen=True, slots=True)
class Evidence:
    """One ``[mm:ss] <cue>`` line of a behaviour log; times are clip-relative seconds."""

    t_s: float
    text: str
    t_end_s: float | None = None


def parse_evidence(text: str) -> tuple[Evidence, ...]:
    """Every ``[mm:ss]`` (or ``[mm:ss-mm:ss]``) cue in a reply, in order."""
    out: list[Evidence] = []
    for line in _clean(text).splitlines():
        for m in _STAMP.finditer(line):
            if m.group(1) == "mm":
                continue
            start = 60.0 * int(m.group(1)) + int(m.group(2))
            end = None if m.group(3) is None else 60.0 * int(m.group(3)) + int(m.group(4))
            out.append(Evidence(t_s=start, text=m.group(5).strip(), t_end_s=end))
    return tuple(out)


@dataclass(frozen=True, slots=True)
class IntentVerdict:
    """An ``Overall intention:`` line: the intent and, where given, ``votes/total``."""

    intent: Intent
    votes: int | None = None
    total: int | None = None
    rationale: str = ""


def _classify(phrase: str) -> Intent | None:
    """The intent a short verdict phrase names (negatives first: they contain 'interact')."""
    p = phrase.lower().strip(" []().:")
    if not p:
        return None
    if re.match(r"no\s+intent|not\s+interact|no\s+interaction|do\s*n[o']t\s+interact", p):
        return Intent.NO_INTENT
    if re.match(r"inconclusive|uncertain|unclear|ambiguous", p):
        return Intent.INCONCLUSIVE
    if re.match(r"interact|wants?\s+to\s+interact|intends?\s+to\s+interact", p):
        return Intent.INTERACT
    # A sentence rather than a label: decide by its content.
    if _NEGATIVE.search(p):
        return Intent.NO_INTENT
    if _UNSURE.search(p):
        return Intent.INCONCLUSIVE
    if _POSITIVE.search(p):
        return Intent.INTERACT
    return None


def parse_intent(text: str) -> IntentVerdict:
    """The last ``Overall intention:`` line that names one intent (echoed templates skipped)."""
    found: IntentVerdict | None = None
    for raw in _clean(text).splitlines():
        m = _INTENT_LINE.search(raw)
        if m is None:
            continue
        rest = m.group(1)
        while (again := _INTENT_LINE.match(rest.strip())) is not None:
            rest = again.group(1)  # the paper's template says "Overall intention:" twice
        if rest.count("|") >= 2:
            continue  # the output template, echoed back
        intent = _classify(re.split(r"[(\[]?\s*(?:votes?|rationale)\b", rest, maxsplit=1)[0])
        if intent is None:
            intent = _classify(rest)
        if intent is None:
            continue
        votes = _VOTES.search(rest)
        rationale = ""
        r = re.search(r"rationale\s*:\s*(.*?)\)?\s*$", rest, re.IGNORECASE)
        if r is not None:
            rationale = r.group(1).strip()
        found = IntentVerdict(
            intent=intent,
            votes=None if votes is None else int(votes.group(1)),
            total=None if votes is None else int(votes.group(2)),
            rationale=rationale,
        )
    if found is None:
        raise ParseError(
            "reply has no 'Overall intention: Interact | No Intent to Interact | Inconclusive' line"
        )
    return found


def analysis_intent(text: str) -> Intent | None:
    """The intent one independent analysis expresses.

    The paper's analysis prompt asks for ``Answer:`` and ``Evidence:`` only, yet its vote
    needs an intent per analysis: a JSON reply's ``intent`` field (structured mode) or a
    stated ``Overall intention`` wins, else :func:`~readtheroom.stage2.reading.read_intent`
    reads the prose (negation, contrast, hedges). ``None`` when the reply holds nothing
    to read.
    """
    if (intent := json_intent(text)) is not None:
        return intent
    try:
        return parse_intent(text).intent
    except ParseError:
        return read_intent(text)


@dataclass(frozen=True, slots=True)
class Candidate:
    analysis: int
    quote: str = ""
    video_check: str | None = None  # "supported" | "refuted" | "inconclusive"


@dataclass(frozen=True, slots=True)
class Contradiction:
    issue: str
    candidates: tuple[Candidate, ...] = ()
    resolution: str | None = None

    @property
    def resolved(self) -> bool:
        """Resolved: a resolution that does not call itself inconclusive."""
        if self.resolution is None:
            return False
        return re.search(r"inconclusive|unresolved|unclear", self.resolution, re.I) is None


_FIELD = re.compile(r"^\s*-?\s*([a-z_ ]+?)\s*:\s*(.*)$", re.IGNORECASE)


def parse_contradictions(text: str) -> tuple[Contradiction, ...]:
    """The ``- issue:`` blocks of a contradiction list (with their candidates and any
    ``resolution``); ``()`` for ``contradictions: []`` or an explicit 'no contradictions'."""
    issues: list[Contradiction] = []
    cands: list[Candidate] = []
    issue: str | None = None
    resolution: str | None = None

    def close() -> None:
        if issue is not None:
            issues.append(Contradiction(issue, tuple(cands), resolution))

    cleaned = _clean(text)
    for line in cleaned.splitlines():
        m = _FIELD.match(line)
        if m is None:
            continue
        key, value = m.group(1).strip().lower(), m.group(2).strip()
        if key == "issue":
            close()
            issue, cands, resolution = value, [], None
        elif issue is None:
            continue
        elif key == "analysis":
            n = re.search(r"\d+", value)
            cands.append(Candidate(analysis=int(n.group()) if n else 0))
        elif key == "quote" and cands:
            cands[-1] = Candidate(cands[-1].analysis, value.strip('"“” '), cands[-1].video_check)
        elif key in ("video_check", "video check") and cands:
            check = re.search(r"supported|refuted|inconclusive", value, re.I)
            cands[-1] = Candidate(
                cands[-1].analysis, cands[-1].quote, check.group().lower() if check else None
            )
        elif key.startswith("resolution"):
            resolution = value
    close()
    if issues:
        return tuple(issues)
    if re.search(
        r"contradictions\s*:\s*\[\s*\]|no\s+(?:clear\s+)?contradictions|all\s+(?:\w+\s+)?analyses\s+agree",
        cleaned,
        re.IGNORECASE,
    ):
        return ()
    raise ParseError("reply lists no '- issue:' blocks and does not say 'contradictions: []'")


@dataclass(frozen=True, slots=True)
class Verification:
    """The self-critique verifier's reply."""

    contradictions: tuple[Contradiction, ...]
    final_log: tuple[Evidence, ...]
    verdict: IntentVerdict

    @property
    def unresolved(self) -> int:
        return sum(not c.resolved for c in self.contradictions)


def parse_verification(text: str) -> Verification:
    """Contradictions with their video checks and resolutions, the final log, the intent."""
    verdict = parse_intent(text)
    try:
        contradictions = parse_contradictions(text)
    except ParseError:
        contradictions = ()  # a verifier that found nothing disputed may omit the section
    m = re.search(r"final\s+log[^\n]*\n(.*?)(?:overall\s+intention|\Z)", _clean(text), re.I | re.S)
    final_log = parse_evidence(m.group(1)) if m else parse_evidence(text)
    return Verification(contradictions, final_log, verdict)


_ACTIONS = (
    (Action.APPROACH, re.compile(r"\bapproach", re.I)),
    (Action.LEAVE, re.compile(r"\bleave\b|\bleaving\b|\bdo\s+not\s+interact\b", re.I)),
    (Action.PROBE, re.compile(r"keep\s+probing|\bprob(?:e|ing)\b|\binconclusive\b", re.I)),
)
# "Do not approach; leave", "rather than approaching": a negated option is not the decision.
_NEGATED_OPTION = re.compile(
    r"(?:\bnot|n't|\bnever|\bno|\bnor|rather\s+than|instead\s+of|\bwithout)\s+(?:\w+\s+){0,2}$",
    re.I,
)


def parse_action(text: str) -> tuple[Action, str]:
    """The action the reply chooses: the earliest option named after any ``Decision:``
    label that is not negated ("Do not approach; leave" is Leave), and its justification
    (the rest of the reply)."""
    cleaned = "\n".join(
        line for line in _clean(text).splitlines() if line.count("'") < 6
    )  # drops an echoed "either 'Approach to interact', 'Leave...', or '...'" line
    m = re.search(r"(?:decision|action)\s*:\s*", cleaned, re.I)
    region = cleaned[m.end() :] if m else cleaned
    found = [
        (h.start(), action)
        for action, pat in _ACTIONS
        for h in pat.finditer(region)
        if not _NEGATED_OPTION.search(region[max(0, h.start() - 40) : h.start()])
    ]
    if not found:
        raise ParseError(
            "reply names none of 'Approach to interact', 'Leave, do not interact', "
            "'Inconclusive, Keep probing'"
        )
    _, action = min(found, key=lambda f: f[0])
    justification = re.sub(
        r"^\W*(?:approach\s+to\s+interact|leave,?\s+do\s+not\s+interact|inconclusive,?\s+keep\s+probing)\W*",
        "",
        region.strip(),
        flags=re.I,
    )
    justification = re.sub(r"^\s*(?:justification|reason)\s*:\s*", "", justification, flags=re.I)
    return action, " ".join(justification.split())


_PARSERS: dict[str, Callable[[str], object]] = {
    "synthesis": parse_intent,
    "contradictions": parse_contradictions,
    "critique": parse_verification,
    "action": parse_action,
}


def readable(purpose: str, text: str) -> bool:
    """Whether a reply is an answer the strategies can use: its purpose's parser reads it
    (an analysis: it states an intent). An empty or unreadable reply is not one, so the
    response cache does not store it as an answer."""
    if not text.strip():
        return False
    if purpose == "analysis":
        return analysis_intent(text) is not None
    parse = _PARSERS.get(purpose)
    if parse is None:
        return True  # a purpose without a parser (a plug-in's): any text is its answer
    try:
        parse(text)
    except ParseError:
        return False
    return True
