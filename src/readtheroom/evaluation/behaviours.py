"""Which behaviours a behaviour log claims, and which ones the annotations show.

Deliberately simple (a keyword matcher, not a parser): it is the automatic stand-in for
the expert's count of invented behaviours when a run has simulator ground truth.

Claimed behaviours are found in the log text by the patterns below; a match preceded,
within the same clause, by a negation ("does not wave", "never looks at the robot",
"without waving") is not a claim. Shown behaviours come from the annotated intervals
that overlap the clip: cue ``wave`` -> wave, ``look-away`` -> look away,
``posture-change`` -> posture change, ``continue-activity`` -> continue activity, and a
``gaze-shift`` preamble -> look toward.
"""

from __future__ import annotations

import re
from collections.abc import Iterable

WAVE = "wave"
LOOK_TOWARD = "look toward"
LOOK_AWAY = "look away"
POSTURE = "posture change"
CONTINUE = "continue activity"
BEHAVIOURS = (WAVE, LOOK_TOWARD, LOOK_AWAY, POSTURE, CONTINUE)

_PATTERNS: dict[str, re.Pattern[str]] = {
    WAVE: re.compile(r"\bwav(?:e|es|ed|ing)\b"),
    LOOK_TOWARD: re.compile(
        r"\b(?:look(?:s|ed|ing)?|glanc(?:e|es|ed|ing)|gaz(?:e|es|ed|ing)|star(?:e|es|ed|ing)"
        r"|turn(?:s|ed|ing)? (?:(?:the|his|her|their) )?head)\s+(?:up\s+)?(?:at|toward|towards)\b"
        r"|\beye contact\b"
    ),
    LOOK_AWAY: re.compile(
        r"\b(?:look(?:s|ed|ing)?|glanc(?:e|es|ed|ing)|turn(?:s|ed|ing)?)\s+away\b"
        r"|\bavert(?:s|ed|ing)?\b"
    ),
    POSTURE: re.compile(
        r"\b(?:turn(?:s|ed|ing)? (?:(?:the|his|her|their) )?(?:body|torso)"
        r"|lean(?:s|ed|ing)?\b|stand(?:s|ing)? up|st(?:ood) up|ris(?:e|es|ing)\b"
        r"|shift(?:s|ed|ing)? (?:(?:his|her|their) )?(?:posture|position))"
    ),
    CONTINUE: re.compile(
        r"\bcontinu(?:e|es|ed|ing)\b|\bkeeps? (?:on )?(?:eating|reading|talking|working|typing)"
        r"|\bremain(?:s|ed)? (?:focused|engaged|absorbed)\b"
    ),
}
_NEGATION = re.compile(r"\b(?:not|no|never|without|neither|nor|doesn't|didn't|isn't)\b")
_CLAUSE_END = re.compile(r"[.;:!?,]|\bbut\b|\bthen\b")

CUE_BEHAVIOUR = {
    "wave": WAVE,
    "look-away": LOOK_AWAY,
    "posture-change": POSTURE,
    "continue-activity": CONTINUE,
}


def claimed_behaviours(text: str) -> set[str]:
    """The behaviours a log asserts (negated mentions excluded)."""
    low = text.lower()
    found: set[str] = set()
    for name, pattern in _PATTERNS.items():
        for m in pattern.finditer(low):
            before = low[: m.start()]
            ends = list(_CLAUSE_END.finditer(before))
            clause = before[ends[-1].end() :] if ends else before
            if not _NEGATION.search(clause):
                found.add(name)
                break
    return found


def shown_behaviours(cues: Iterable[str], preambles: Iterable[str]) -> set[str]:
    """The behaviours annotated cues and preambles show."""
    shown = {CUE_BEHAVIOUR[c] for c in cues if c in CUE_BEHAVIOUR}
    if "gaze-shift" in set(preambles):
        shown.add(LOOK_TOWARD)
    return shown


def behaviour_spans(
    cues: Iterable[str],
    preambles: Iterable[str],
    starts_s: Iterable[float],
    ends_s: Iterable[float],
) -> tuple[tuple[str, float, float], ...]:
    """``(behaviour, t_start_s, t_end_s)`` of each annotated interval that shows one."""
    out = []
    for cue, preamble, t0, t1 in zip(cues, preambles, starts_s, ends_s, strict=True):
        for name in shown_behaviours([str(cue)], [str(preamble)]):
            out.append((name, float(t0), float(t1)))
    return tuple(out)


def grounding(
    text: str,
    clip_t0_s: float,
    spans: Iterable[tuple[str, float, float]],
    tolerance_s: float = 1.0,
) -> tuple[int, int]:
    """``(grounded, described)`` for a log's timestamped behaviours: each ``[mm:ss]``
    evidence line that claims a behaviour (by the patterns above) is described once per
    behaviour, and grounded when an annotated interval of that behaviour overlaps its
    time (clip-relative, so shifted by ``clip_t0_s``) within ``tolerance_s`` (the
    annotations are 2 s intervals; a log cites whole seconds)."""
    from readtheroom.stage2.parsing import parse_evidence

    spans = tuple(spans)
    grounded = described = 0
    for ev in parse_evidence(text):
        t0 = clip_t0_s + ev.t_s - tolerance_s
        t1 = clip_t0_s + (ev.t_end_s if ev.t_end_s is not None else ev.t_s) + tolerance_s
        for name in claimed_behaviours(ev.text):
            described += 1
            grounded += any(k == name and a < t1 and b > t0 for k, a, b in spans)
    return grounded, described
