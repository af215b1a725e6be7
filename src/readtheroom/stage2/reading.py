"""Reading the intent out of one free-prose analysis.

The paper's analysis prompt asks for ``Answer: [The person's body language..., showing
...]`` and timestamped evidence, and no intent label; yet the vote needs one intent per
analysis. Real models answer in prose, with negations ("showing no desire to engage"),
contrasts ("glances toward the robot but returns to the phone"), hedges, markdown and
sometimes JSON in a code fence. This module reads, in order:

1. a JSON object (in a code fence or bare) with an ``intent`` field, else its ``answer``;
2. a stated ``Overall intention:`` line (the ``explicit`` prompt set asks for one);
3. the ``Answer:`` text, first the clause after its last ``showing`` (the paper's format
   puts the verdict there), then its sentences from the last one back;
4. without an ``Answer:`` label (LLaVA-style chat), the reply's sentences, last first.

Within a piece of text: any doubt ("unclear", "cannot be determined", "mixed signals",
"may or may not", "whether") makes it Inconclusive; otherwise the later side of a
contrast ("but", "however", "although X, Y") is read, positive words inside a negation's
scope ("no desire to engage", "doesn't acknowledge") count against interaction, and a
piece with words for both sides is Inconclusive. Nothing is guessed: a reply whose
verdict cannot be read is Inconclusive, and only a reply with nothing to read at all
(no answer, no cue words) is ``None`` (the strategies ask again once).
"""

from __future__ import annotations

import json
import re

from readtheroom.records import Intent

_FENCE = re.compile(r"```[a-zA-Z]*\s*\n?(.*?)```", re.S)
_MARKDOWN = re.compile(r"[*`#>]+|(?<!\w)_+|_+(?!\w)")
_EVIDENCE_LINE = re.compile(
    r"^\s*(?:[-*•]\s*)?(?:evidence\s*:)?\s*\[\s*\d{1,2}:\d{2}.*$", re.I | re.M
)

# Doubt: any of these in the verdict makes it Inconclusive.
_UNSURE = re.compile(
    r"inconclusive|unclear|ambiguous|ambiguity|uncertain|undetermined|undecided|indetermina"
    r"|not\s+(?:\w+\s+)?clear(?!\s+(?:interest|desire|intent|sign))|n't\s+clear"
    r"|cannot\s+(?:\w+\s+){0,3}(?:determin|tell|say|conclude|attribute|decide|judge|know|be\s+sure)"
    r"|can(?:'|no)t\s+(?:\w+\s+){0,2}(?:determin|tell|say|decide|know)"
    r"|not\s+(?:\w+\s+){0,2}(?:possible|able)\s+to\s+(?:determin|tell|say|know|conclude)"
    r"|(?:hard|difficult|impossible|tough)\s+to\s+(?:say|tell|read|interpret|know|judge|determin)"
    r"|not\s+(?:\w+\s+)?sure|unsure|with\s+confidence|mixed|conflicting|contradictory"
    r"|(?:insufficient|not\s+enough|limited|weak|no\s+reliable)\s+(?:\w+\s+)?(?:evidence|information|cue|signal|context)"
    r"|more\s+(?:context|information|footage|video)|see\s+more"
    r"|neither\b|either\s+way|no\s+clear\b|not\s+clearly|without\s+(?:a\s+)?clear"
    r"|may\s+or\s+may\s+not|might\s+or\s+might\s+not|or\s+not\b|whether|\bif\s+they\s+want"
    r"|(?:could|might|may)\s+(?:[\w,']+\s+){0,8}?or\s+(?:[\w,']+\s+){0,3}?(?:could|might|may|just|simply)"
    r"|also\s+possible|could\s+equally|possibly\s+(?:\w+\s+){0,3}or\b|can't\s+decide|cannot\s+decide",
    re.I,
)

# Phrases whose words would be misread one by one; each counts once for its side.
_NEG_PHRASES = re.compile(
    r"(?:wish|want|desire|need|prefer|like|tend|choos|decid)\w*\s+(?:\w+\s+){0,2}?to\s+(?:avoid|ignor|be\s+left|leave|stay\s+away|keep\s+away|go\s+away|be\s+alone|get\s+away|escape)\w*"
    r"|(?:not|n't)\s+(?:\w+\s+){0,2}to\s+be\s+(?:disturbed|interrupted|bothered|approached)"
    r"|prefers?\s+not|rather\s+not|(?:go|stay|keep)\s+away|(?:be\s+)?left\s+alone|leave\s+(?:them|him|her)\s+alone"
    r"|wav\w*\s+(?:it|them|the\s+robot)\s+(?:off|away)|(?:head|no)\s+shake|shak\w*\s+(?:\w+\s+)?head"
    r"|(?:turn|look|walk|step|lean|mov|fac|angl|pull|rotat|point)\w*\s+(?:\w+\s+){0,2}?away"
    r"|(?:walk|pass|mov|go)\w*\s+(?:right\s+)?(?:past|around|off|out)\b|(?:step|mov)\w*\s+aside"
    r"|(?:keep|continu)\w*\s+(?:on\s+)?(?:walk|talk|typ|read|eat|work|scroll)\w*"
    r"|(?:return|back|go\w*\s+back)\w*\s+to\s+(?:their|the|his|her|a)\s+(?!robot|camera)\w+"
    r"|turn\w*\s+(?:their\s+|the\s+|his\s+|her\s+)?back|lean\w*\s+back|stop\s+gesture|palm\s+(?:out|up)",
    re.I,
)
_POS_PHRASES = re.compile(
    r"(?:without|no)\s+(?:any\s+)?hesita\w*|(?:does|do|did)\s*(?:not|n't)\s+(?:seem\s+to\s+)?mind"
    r"|not\s+only|thumbs?\s+up",
    re.I,
)
_NEGATIVE = re.compile(
    r"disinterest|uninterest|ignor|avoid|reluctan|refus|reject|dismissiv|annoy|irritat|discomfort"
    r"|disengag|unengag|unresponsive|uninvolved|unfriendly|unwelcom|uninvit"
    r"|frown|unaware|oblivious|indifferen|preoccupied|absorbed|engross|guarded|closed\b|unwilling"
    r"|unreceptive|busy|distracted|in\s+a\s+hurry",
    re.I,
)
_POSITIVE = re.compile(
    r"\b(?:interact|engag|interest|curio|welcom|invit|receptiv|willing|open(?:ness)?\s+to|open\b"
    r"|ready|readiness|desire|wants?\b|wanting|wish|need|would\s+like|like\s+to|happy\s+to|enjoy"
    r"|aware|acknowledg|notic|attenti|respon(?:d|se|sive)|react|greet|wav(?:e|es|ed|ing)\b|smil|beckon"
    r"|nod|eye\s+contact|cooperat|friendly|inclined|keen|eager"
    r"|(?:look|turn|gaz|glanc|orient|fac|lean|step|walk|reach|point|gestur|mov)\w*\s+(?:\w+\s+){0,3}?(?:at|to|toward|towards)\s+(?:the\s+)?(?:robot|camera|it\b)"
    r"|throw\w*\s+(?:\w+\s+){0,2}(?:away|in|out)|dispos|(?:put|drop|place|toss)\w*\s+(?:\w+\s+){0,3}?(?:in|into|inside|on)\b"
    r"|hand\w*\s+over|hold\w*\s+(?:\w+\s+){0,2}out|extend|reach\w*\s+(?:for|into)|us(?:e|es|ing)\s+the\s+robot)",
    re.I,
)
_NEGATOR = re.compile(
    r"\b(?:no|not|never|without|nor|none|nobody|nothing|lack\w*(?:\s+of)?|absence\s+of|fail\w*\s+to|refrain\w*\s+from"
    r"|little|minimal|scant|barely|hardly|scarcely|rather\s+than|instead\s+of|limited"
    r"|reluctan\w*|refus\w*|reject\w*|avoid\w*|unwilling\w*|disinterest\w*|uninterest\w*|ignor\w*"
    r"|indifferen\w*|unreceptive|unaware|averse|aversion)\b|n't\b",
    re.I,
)
_SCOPE_END = re.compile(
    r"[,;:.!?()]|\b(?:but|however|yet|instead|then|although|though|while)\b", re.I
)
_SCOPE_WORDS = 12
# Conclusions in chat replies: a sentence naming the person's will rather than a cue.
_VERDICT_WORD = re.compile(
    r"interact|engag|interest|intent|want|wish|desire|willing|curio|inclin|aware|acknowledg|ignor|avoid"
    r"|refus|reject|welcom|invit|receptiv|open\s+to|us(?:e|es|ing)\s+the\s+robot|come\s+over",
    re.I,
)
_CONTRAST = re.compile(
    r"\s*(?:;|\bbut\b|\bhowever\b|\byet\b|\binstead\b|\bthough\b(?=\s*[,.]))\s*", re.I
)
_CONCESSIVE = re.compile(
    r"^\s*(?:although|though|despite|while|even\s+though|in\s+spite\s+of)\b[^,]*,", re.I
)
_SENTENCE = re.compile(r"(?<=[.!?])\s+|\n+")
_ANSWER = re.compile(r"answer\s*:\s*(.*?)(?=\n\s*evidence\b|\n\s*\n|\Z)", re.I | re.S)
_SHOWING = re.compile(
    r"\b(?:showing|suggesting|indicating|which\s+(?:shows|suggests|indicates))\b", re.I
)


def _negated_spans(text: str) -> list[tuple[int, int]]:
    spans = []
    for m in _NEGATOR.finditer(text):
        rest = text[m.end() :]
        end = _SCOPE_END.search(rest)
        limit = len(rest) if end is None else end.start()
        words = list(re.finditer(r"\S+", rest[:limit]))
        if len(words) > _SCOPE_WORDS:
            limit = words[_SCOPE_WORDS - 1].end()
        spans.append((m.end(), m.end() + limit))
    return spans


def _polarity(text: str) -> Intent | None:
    """One clause's lean, or None when it says nothing either way."""
    if _UNSURE.search(text):
        return Intent.INCONCLUSIVE
    negatives = len(_NEG_PHRASES.findall(text))
    positives = len(_POS_PHRASES.findall(text))
    # A negative phrase negates its object too ("a desire to avoid interaction").
    rest = _POS_PHRASES.sub(" ", _NEG_PHRASES.sub(" no ", text))
    spans = _negated_spans(rest)

    def negated(pos: int) -> bool:
        return any(a <= pos < b for a, b in spans)

    for m in _POSITIVE.finditer(rest):
        if negated(m.start()):
            negatives += 1
        else:
            positives += 1
    # A negated negative word ("does not ignore") is not read as interest: counted for neither.
    negatives += sum(not negated(m.start()) for m in _NEGATIVE.finditer(rest))
    if negatives and positives:
        return Intent.INCONCLUSIVE
    if negatives:
        return Intent.NO_INTENT
    if positives:
        return Intent.INTERACT
    return None


def _read_clause(text: str) -> Intent | None:
    """A sentence's lean: the later side of a contrast wins when it says anything."""
    if _UNSURE.search(text):
        return Intent.INCONCLUSIVE
    text = _CONCESSIVE.sub(" ", text)
    parts = [p for p in _CONTRAST.split(text) if p.strip()]
    for part in reversed(parts):
        lean = _polarity(part)
        if lean is not None:
            return lean
    return None


def _read_sentences(text: str, verdicts_only: bool) -> Intent | None:
    """The last sentence that leans (with ``verdicts_only``, that names a will)."""
    for sentence in reversed([s for s in _SENTENCE.split(text) if s.strip()]):
        if verdicts_only and not (_VERDICT_WORD.search(sentence) or _UNSURE.search(sentence)):
            continue
        lean = _read_clause(sentence)
        if lean is not None:
            return lean
    return None


def _read_prose(text: str) -> Intent | None:
    m = _ANSWER.search(text)
    if m is not None:
        body = " ".join(m.group(1).split())
        showing = list(_SHOWING.finditer(body))
        if showing and (lean := _read_clause(body[showing[-1].end() :])) is not None:
            return lean
        lean = _read_sentences(body, verdicts_only=True) or _read_cues(body)
        return lean if lean is not None else Intent.INCONCLUSIVE
    # No Answer label: the conclusion of a chat reply, evidence lines left out.
    body = _EVIDENCE_LINE.sub(" ", text)
    lean = _read_sentences(body, verdicts_only=True)
    return lean if lean is not None else _read_cues(body)


def _read_cues(body: str) -> Intent | None:
    """Cues without a stated verdict: read only when two or more sentences lean one way
    and none the other way (else Inconclusive: it would be a guess); ``None`` when no
    sentence leans at all."""
    leans = [_read_clause(s) for s in _SENTENCE.split(body) if s.strip()]
    found = {x for x in leans if x is not None}
    if not found:
        return None
    if len(found) == 1 and sum(x is not None for x in leans) >= 2:
        return found.pop()
    return Intent.INCONCLUSIVE


def _json_object(text: str) -> dict[str, object] | None:
    candidates = [m.group(1) for m in _FENCE.finditer(text)]
    brace = re.search(r"\{.*\}", text, re.S)
    if brace is not None:
        candidates.append(brace.group(0))
    for blob in candidates:
        try:
            obj = json.loads(blob)
        except json.JSONDecodeError:
            continue
        if isinstance(obj, dict):
            return {str(k).lower(): v for k, v in obj.items()}
    return None


def intent_label(label: str) -> Intent | None:
    """An intent named as a label: "Interact", "Do not interact", "No Intent to Interact",
    "Inconclusive" (case, brackets and trailing words tolerated)."""
    p = label.lower().strip(" []().:\"'")
    if re.match(
        r"(?:no\s+intent|not\s+interact|no\s+interaction|do\s*n[o']t\s+interact|do\s+not)", p
    ):
        return Intent.NO_INTENT
    if re.match(r"(?:inconclusive|uncertain|unclear|ambiguous|undecided)", p):
        return Intent.INCONCLUSIVE
    if re.match(r"(?:interact|wants?\s+to\s+interact|intends?\s+to\s+interact)", p):
        return Intent.INTERACT
    return None


def json_intent(text: str) -> Intent | None:
    """The intent of a JSON reply (fenced or bare): its ``intent`` label, else its
    ``answer`` read as prose; ``None`` when the reply holds no JSON object."""
    obj = _json_object(text)
    if obj is None:
        return None
    label = obj.get("intent") or obj.get("overall_intention") or obj.get("intention")
    if isinstance(label, str) and (intent := intent_label(label)) is not None:
        return intent
    answer = obj.get("answer")
    if isinstance(answer, str):
        return _read_prose("Answer: " + answer)
    return None


def read_intent(text: str) -> Intent | None:
    """The intent a free-prose analysis expresses (see the module docstring); ``None``
    only when the reply holds nothing to read."""
    if (intent := json_intent(text)) is not None:
        return intent
    return _read_prose(_MARKDOWN.sub("", _FENCE.sub(lambda m: m.group(1), text)))
