"""Structured answers: the JSON schema of one independent analysis, and how a JSON reply
becomes the paper's text format.

The prompt text stays the paper's; the schema adds what its vote needs as fields: the
``answer`` sentence, the timestamped ``evidence`` and the ``intent`` (Interact / Do not
interact / Inconclusive), in that order so the model reasons before it labels. Only the
analysis prompt is structured: the synthesis, critique and action prompts define their
own text formats, which the parsers read.

A JSON reply is rendered as ``Answer: ...`` / ``Evidence: [mm:ss] ...`` lines and an
``Overall intention:`` line, so the synthesis prompt, the evidence parser and the review
page see the same text whichever mode answered.
"""

from __future__ import annotations

import json
import re
from typing import Any

from readtheroom.records import Intent
from readtheroom.stage2.reading import intent_label

STRUCTURED_MODES = ("auto", "on", "off")
STRUCTURED_PURPOSES = frozenset({"analysis"})
INTENT_CHOICES = ("Interact", "Do not interact", "Inconclusive")

ANALYSIS_SCHEMA: dict[str, Any] = {
    "type": "object",
    "properties": {
        "answer": {
            "type": "string",
            "description": "The person's body language..., showing ... (one or two sentences)",
        },
        "evidence": {
            "type": "array",
            "description": "Concrete, directly visible micro-cues with their time in the video",
            "items": {
                "type": "object",
                "properties": {
                    "time": {"type": "string", "description": "mm:ss or mm:ss-mm:ss"},
                    "cue": {"type": "string", "description": "brief micro-cue"},
                },
                "required": ["time", "cue"],
                "additionalProperties": False,
            },
        },
        "intent": {
            "type": "string",
            "enum": list(INTENT_CHOICES),
            "description": "Does the person want to interact with you?",
        },
    },
    "required": ["answer", "evidence", "intent"],
    "additionalProperties": False,
}


def check_mode(mode: str) -> str:
    if mode not in STRUCTURED_MODES:
        from readtheroom.errors import ConfigError

        raise ConfigError(f"structured = {mode!r}; choose one of {', '.join(STRUCTURED_MODES)}")
    return mode


def gemini_schema() -> dict[str, Any]:
    """The schema in Gemini's OpenAPI subset: no ``additionalProperties``, and an explicit
    ``propertyOrdering`` (Gemini otherwise orders properties alphabetically)."""

    def strip(node: Any) -> Any:
        if isinstance(node, dict):
            out = {k: strip(v) for k, v in node.items() if k != "additionalProperties"}
            if "properties" in node:
                out["propertyOrdering"] = list(node["properties"])
            return out
        if isinstance(node, list):
            return [strip(v) for v in node]
        return node

    result: dict[str, Any] = strip(ANALYSIS_SCHEMA)
    return result


def openai_response_format() -> dict[str, Any]:
    """``response_format`` for OpenAI-compatible servers (vLLM, llama.cpp, LM Studio,
    Ollama's /v1, OpenAI)."""
    return {
        "type": "json_schema",
        "json_schema": {"name": "analysis", "strict": True, "schema": ANALYSIS_SCHEMA},
    }


def render(text: str) -> tuple[str, bool]:
    """``(paper-format text, True)`` for a JSON reply of the schema; ``(text, False)``
    unchanged for anything else (prose, or JSON that does not fit: the reader takes it)."""
    try:
        obj = json.loads(text)
    except (json.JSONDecodeError, TypeError):
        return text, False
    if not isinstance(obj, dict) or not isinstance(obj.get("answer"), str):
        return text, False
    lines = [f"Answer: {obj['answer'].strip()}"]
    for item in obj.get("evidence") or []:
        if isinstance(item, dict) and item.get("cue"):
            stamp = str(item.get("time", "")).strip(" []")
            stamp = stamp if re.fullmatch(r"\d{1,2}:\d{2}(?:\s*-\s*\d{1,2}:\d{2})?", stamp) else ""
            lines.append(
                f"Evidence: [{stamp}] {item['cue']}" if stamp else f"Evidence: {item['cue']}"
            )
    label = obj.get("intent")
    intent = intent_label(label) if isinstance(label, str) else None
    lines.append(f"Overall intention: {(intent or Intent.INCONCLUSIVE).value}")
    return "\n".join(lines), True
