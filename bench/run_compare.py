"""Comparing two run directories file by file (the determinism test, the kill -9 trials).

Byte for byte: everything (clips, the report, events) except JSON/JSONL records and the
response cache, which are compared field by field with only the fields in ``CLOCK_FIELDS``
left out, because they measure the wall clock and cannot repeat:

- durations: ``latency_s`` (per call, per decision, and a cache column), ``timings_s``,
  ``wall_s``, ``stage2_latency_s``, ``frame_loop_ms``, ``speed_x_realtime``;
- a time of day: ``created_unix_s`` (the cache's, run.json's).

A resumed run also records how it got its answers: ``PROVENANCE_FIELDS`` (a call
answered from the response cache says ``cached: true`` and costs nothing, the summary's
``vlm_requests`` counts only the calls sent, the batch summary lists the recordings
``resumed``). The kill -9 trials leave those out too, and count apart how often they
differed; the answers, decisions and every other field must be identical.
"""

from __future__ import annotations

import json
import sqlite3
from collections.abc import Iterable
from pathlib import Path
from typing import Any

CLOCK_FIELDS = frozenset(
    {
        "latency_s",
        "timings_s",
        "wall_s",
        "stage2_latency_s",
        "frame_loop_ms",
        "speed_x_realtime",
        "created_unix_s",
    }
)
PROVENANCE_FIELDS = frozenset({"cached", "cost_usd", "vlm_requests", "resumed"})


def without(obj: Any, fields: Iterable[str]) -> Any:
    """``obj`` (parsed JSON) with every key in ``fields`` removed, at any depth."""
    drop = frozenset(fields)
    if isinstance(obj, dict):
        return {k: without(v, drop) for k, v in obj.items() if k not in drop}
    if isinstance(obj, list):
        return [without(v, drop) for v in obj]
    return obj


def content(path: Path, ignore: Iterable[str] = CLOCK_FIELDS) -> Any:
    """What of ``path`` must repeat: its bytes, or its records without ``ignore``."""
    drop = frozenset(ignore)
    if path.suffix == ".json":
        return without(json.loads(path.read_text()), drop)
    if path.suffix == ".jsonl":
        return [without(json.loads(line), drop) for line in path.read_text().splitlines()]
    if path.suffix == ".sqlite":
        db = sqlite3.connect(path)
        try:
            out = {}
            for (table,) in db.execute("SELECT name FROM sqlite_master WHERE type = 'table'"):
                cur = db.execute(f"SELECT * FROM {table}")
                cols = [d[0] for d in cur.description]
                rows = [
                    {c: v for c, v in zip(cols, row, strict=True) if c not in drop}
                    for row in cur.fetchall()
                ]
                out[table] = sorted(rows, key=lambda r: json.dumps(r, sort_keys=True))
            return out
        finally:
            db.close()
    return path.read_bytes()


def snapshot(folder: Path, ignore: Iterable[str] = CLOCK_FIELDS) -> dict[str, Any]:
    """Every file under ``folder`` (by relative path) as :func:`content`."""
    drop = frozenset(ignore)
    return {
        p.relative_to(folder).as_posix(): content(p, drop)
        for p in sorted(folder.rglob("*"))
        if p.is_file()
    }


def differing(first: dict[str, Any], second: dict[str, Any]) -> list[str]:
    """The files of two snapshots that are not alike (one side only, or other content)."""
    names = sorted(set(first) | set(second))
    return [n for n in names if first.get(n) != second.get(n)]
