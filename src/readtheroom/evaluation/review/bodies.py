"""Typed reading of the review server's POST bodies: strict JSON, then every field checked
for its type and range before anything reaches the verdict store.

JSON booleans are the only booleans (the string ``"false"`` is refused, not stored as
true); counts are JSON integers; times are finite numbers inside the recording. Any
violation is a :class:`~readtheroom.errors.EvaluationError` whose message the server
returns with a 400.
"""

from __future__ import annotations

import json
import math
from typing import Any

from readtheroom.errors import EvaluationError
from readtheroom.evaluation.verdicts import Verdict

INTERVAL_S = 2.0  # the page labels 2 s intervals; the last may run past the recording's end
_MAX_INT_DIGITS = 15
# What the page sends back with a verdict besides its fields (ignored: the store stamps it).
_VERDICT_ECHO = frozenset({"updated_at"})
_VERDICT_FIELDS = frozenset({"key", "log_correct", "invented", "action", "excluded", "note"})
_LABEL_KEY_FIELDS = frozenset({"recording", "person_id", "annotator", "t_start_s"})
_LABEL_FIELDS = frozenset(
    {"recording", "person_id", "annotator", "t_start_s", "t_end_s"}
    | {"preamble", "cue", "signal", "decision"}
)


def _no_constant(name: str) -> Any:
    raise ValueError(f"{name} is not a JSON number")


def _finite_float(text: str) -> float:
    value = float(text)
    if not math.isfinite(value):
        raise ValueError(f"number {text[:20]}... is out of range")
    return value


def _bounded_int(text: str) -> int:
    if len(text.lstrip("-")) > _MAX_INT_DIGITS:
        raise ValueError(f"integer {text[:20]}... has more than {_MAX_INT_DIGITS} digits")
    return int(text)


def parse_body(raw: bytes) -> dict[str, Any]:
    """A JSON object with finite numbers only (no NaN, Infinity, or numbers too large)."""
    try:
        body = json.loads(
            raw,
            parse_constant=_no_constant,
            parse_float=_finite_float,
            parse_int=_bounded_int,
        )
    except RecursionError:
        raise EvaluationError("body is nested too deeply") from None
    except UnicodeDecodeError:
        raise EvaluationError("body is not UTF-8 JSON") from None
    except ValueError as err:  # JSONDecodeError is a ValueError, so are the checks above
        raise EvaluationError(f"body is not valid JSON ({err})") from None
    if not isinstance(body, dict):
        raise EvaluationError("body must be a JSON object")
    return body


def _refuse_unknown(body: dict[str, Any], known: frozenset[str], what: str) -> None:
    unknown = sorted(set(body) - known)
    if unknown:
        raise EvaluationError(
            f"{what}: unknown field(s) {', '.join(unknown[:5])}; known: {', '.join(sorted(known))}"
        )


def _optional(body: dict[str, Any], name: str, kind: type, what: str) -> Any:
    value = body.get(name)
    if value is None:
        return None
    # bool is an int in Python: a count or id must not be true/false, nor a flag 0/1
    if not isinstance(value, kind) or (kind is not bool and isinstance(value, bool)):
        raise EvaluationError(
            f"{what}: {name!r} must be a JSON {_JSON_NAMES[kind]} or null, got {value!r}"
        )
    return value


_JSON_NAMES = {bool: "boolean", int: "integer", str: "string", float: "number"}


def verdict_from_body(body: dict[str, Any]) -> Verdict:
    """The verdict a POST /api/verdict body describes (fields typed, not coerced)."""
    _refuse_unknown(body, _VERDICT_FIELDS | _VERDICT_ECHO, "verdict")
    key = _optional(body, "key", str, "verdict")
    if not key:
        raise EvaluationError("verdict: 'key' must be a non-empty event key")
    excluded = _optional(body, "excluded", bool, f"verdict {key}")
    return Verdict(
        key=key,
        log_correct=_optional(body, "log_correct", bool, f"verdict {key}"),
        invented=_optional(body, "invented", int, f"verdict {key}"),
        action=_optional(body, "action", str, f"verdict {key}") or None,
        excluded=bool(excluded),
        note=_optional(body, "note", str, f"verdict {key}") or "",
    )


def _seconds(body: dict[str, Any], name: str, what: str) -> float:
    value = body.get(name)
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise EvaluationError(f"{what}: {name!r} must be a number of seconds, got {value!r}")
    if not math.isfinite(value) or value < 0:
        raise EvaluationError(f"{what}: {name!r} must be finite and >= 0, got {value!r}")
    return float(value)


def label_from_body(body: dict[str, Any], duration_s: float | None) -> dict[str, Any]:
    """The interval label a POST /api/label body describes, its times checked against the
    recording (``duration_s``; None when it cannot be read: then only finite and >= 0).
    Vocabulary columns are checked by the store."""
    _refuse_unknown(body, _LABEL_FIELDS, "label")
    rec = _optional(body, "recording", str, "label")
    what = f"label {rec}"
    person = _optional(body, "person_id", int, what)
    if person is None:
        raise EvaluationError(f"{what}: 'person_id' must be a JSON integer")
    t0, t1 = _seconds(body, "t_start_s", what), _seconds(body, "t_end_s", what)
    if t1 <= t0:
        raise EvaluationError(f"{what}: t_end_s must be after t_start_s")
    if duration_s is not None and (t0 >= duration_s or t1 > duration_s + INTERVAL_S):
        raise EvaluationError(
            f"{what}: interval {t0:g}-{t1:g} s is outside the recording (0-{duration_s:g} s)"
        )
    for col in ("annotator", "preamble", "cue", "signal", "decision"):
        _optional(body, col, str, what)
    return {**body, "t_start_s": t0, "t_end_s": t1}


def label_key_from_body(body: dict[str, Any]) -> tuple[str, int, str, float]:
    """(recording, person_id, annotator, t_start_s) of a POST /api/label/delete body."""
    _refuse_unknown(body, _LABEL_KEY_FIELDS, "label")
    rec = _optional(body, "recording", str, "label") or ""
    what = f"label {rec}"
    person = _optional(body, "person_id", int, what)
    if person is None:
        raise EvaluationError(f"{what}: 'person_id' must be a JSON integer")
    annotator = (_optional(body, "annotator", str, what) or "a").strip() or "a"
    return rec, person, annotator, _seconds(body, "t_start_s", what)
