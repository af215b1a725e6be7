"""Read a run directory (what ``readtheroom run`` / ``readtheroom reason`` write).

A run over one recording holds ``events.jsonl``, ``calls.jsonl``, ``decisions.jsonl`` and
``clips/`` at its root. A run over a dataset holds one such folder per episode
(``RUN_DIR/<episode_id>/``) plus ``summary.json`` and ``run.json`` (naming the dataset
folder under ``dataset`` and, for a single recording, its ``episode_id``).

Every event of the run becomes one :class:`RunItem`, keyed ``<episode>/<event_id>``
(just ``<event_id>`` for a single-recording run without an episode id), the key under
which the review page stores its verdict. A malformed line is logged and skipped: one
bad row does not hide the rest of the run.
"""

from __future__ import annotations

import json
import logging
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from readtheroom.errors import EvaluationError

log = logging.getLogger(__name__)

EVENTS = "events.jsonl"
CALLS = "calls.jsonl"
DECISIONS = "decisions.jsonl"
RUN_META = "run.json"


@dataclass(frozen=True)
class RunItem:
    """One Stage I event of the run with what Stage II said about it (``call`` may be
    ``None`` when the event never reached Stage II)."""

    key: str
    episode: str
    event_id: str
    event: dict[str, Any]
    call: dict[str, Any] | None
    folder: str  # folder of the episode relative to RUN_DIR ("" for the root)

    @property
    def kind(self) -> str:
        return str(self.event.get("kind", "gaze"))

    @property
    def strategy(self) -> str:
        return str((self.call or {}).get("strategy", "none"))

    clip: str | None = None  # the clip's path relative to RUN_DIR (None: none inside it)

    def clip_window_s(self) -> tuple[float, float]:
        """The clip's interval in recording time: the call's own bounds when it states
        them, else the paper's padding (gaze: 2 s either side of the preamble window;
        proxemic: the 2 s after the entry)."""
        call = self.call or {}
        if "clip_t_start_s" in call and "clip_t_end_s" in call:
            return float(call["clip_t_start_s"]), float(call["clip_t_end_s"])
        ev = self.event
        if self.kind == "proxemic":
            t = float(ev.get("t_trigger_s", ev.get("t_start_s", 0.0)))
            return t, t + 2.0
        return float(ev.get("t_start_s", 0.0)) - 2.0, float(ev.get("t_end_s", 0.0)) + 2.0


@dataclass(frozen=True)
class RunDir:
    root: Path
    items: tuple[RunItem, ...]
    meta: dict[str, Any] = field(default_factory=dict)
    episodes: tuple[str, ...] = ()
    decisions: dict[str, list[dict[str, Any]]] = field(default_factory=dict)

    @property
    def dataset_path(self) -> Path | None:
        ds = self.meta.get("dataset")
        if not ds:
            return None
        p = Path(str(ds))
        return p if p.is_absolute() else (self.root / p)

    def item(self, key: str) -> RunItem:
        for it in self.items:
            if it.key == key:
                return it
        raise EvaluationError(f"{self.root}: no event {key!r} in this run")


def read_jsonl_tolerant(path: Path) -> list[dict[str, Any]]:
    """Rows of a JSONL file; a malformed line is logged (file and line) and skipped."""
    rows: list[dict[str, Any]] = []
    if not path.is_file():
        return rows
    with path.open(encoding="utf-8") as fh:
        for lineno, line in enumerate(fh, 1):
            if not line.strip():
                continue
            try:
                row = json.loads(line)
            except json.JSONDecodeError as err:
                log.warning("%s:%d: skipped malformed JSON line (%s)", path, lineno, err.msg)
                continue
            if not isinstance(row, dict) or ("event_id" not in row and path.name != DECISIONS):
                log.warning("%s:%d: skipped a row without event_id", path, lineno)
                continue
            rows.append(row)
    return rows


def _is_run_folder(p: Path) -> bool:
    return (p / EVENTS).is_file() or (p / CALLS).is_file()


def _read_meta(root: Path) -> dict[str, Any]:
    path = root / RUN_META
    if not path.is_file():
        return {}
    try:
        meta = json.loads(path.read_text(encoding="utf-8"))
    except (json.JSONDecodeError, UnicodeDecodeError) as err:
        raise EvaluationError(f"{path}: not valid JSON ({err}); fix or delete it") from err
    return meta if isinstance(meta, dict) else {}


def _clip_inside(root: Path, base: Path, call: dict[str, Any] | None) -> str | None:
    """calls.jsonl's clip (relative to its folder, or absolute) as a path relative to
    RUN_DIR; None when there is none or it lies outside RUN_DIR (never served)."""
    clip = (call or {}).get("clip")
    if not clip:
        return None
    p = Path(str(clip))
    full = p if p.is_absolute() else base / p
    try:
        return full.resolve().relative_to(root.resolve()).as_posix()
    except ValueError:
        log.warning("%s: clip %s lies outside the run directory; not shown", base, clip)
        return None


def _items_of(root: Path, folder: str, episode: str) -> list[RunItem]:
    base = root / folder if folder else root
    events = {str(r["event_id"]): r for r in read_jsonl_tolerant(base / EVENTS)}
    calls = {str(r["event_id"]): r for r in read_jsonl_tolerant(base / CALLS)}
    order = list(events) + [e for e in calls if e not in events]
    items = []
    for eid in order:
        event = events.get(eid) or {
            k: calls[eid][k] for k in ("event_id", "kind", "track_id") if k in calls[eid]
        }
        key = f"{episode}/{eid}" if episode else eid
        call = calls.get(eid)
        items.append(
            RunItem(key, episode, eid, event, call, folder, _clip_inside(root, base, call))
        )
    return items


def load_run(root: str | os.PathLike[str]) -> RunDir:
    """Read a run directory (single recording or one subfolder per episode)."""
    r = Path(root)
    if not r.is_dir():
        raise EvaluationError(f"{r}: run directory not found; pass the --out folder of a run")
    meta = _read_meta(r)
    items: list[RunItem] = []
    episodes: list[str] = []
    decisions: dict[str, list[dict[str, Any]]] = {}
    if _is_run_folder(r):
        episode = str(meta.get("episode_id", ""))
        items = _items_of(r, "", episode)
        episodes = [episode]
        decisions[episode] = read_jsonl_tolerant(r / DECISIONS)
    else:
        for sub in sorted(p for p in r.iterdir() if p.is_dir() and _is_run_folder(p)):
            items.extend(_items_of(r, sub.name, sub.name))
            episodes.append(sub.name)
            decisions[sub.name] = read_jsonl_tolerant(sub / DECISIONS)
    if not episodes:
        raise EvaluationError(
            f"{r}: no {EVENTS} or {CALLS} here or in its subfolders; "
            "is this the --out folder of `readtheroom run`?"
        )
    return RunDir(r, tuple(items), meta, tuple(episodes), decisions)
