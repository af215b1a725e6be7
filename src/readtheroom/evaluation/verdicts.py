"""The expert's verdicts and interval labels, in one SQLite file inside the run directory.

Each change is committed at once (``synchronous=FULL``), so a verdict survives the review
server being killed. Two tables:

- ``verdicts``: one row per event key (``<episode>/<event_id>``): ``log_correct`` (1, 0 or
  NULL = not judged), ``invented`` (count of invented behaviours, NULL = not judged),
  ``action`` (right | wrong | ambiguous | NULL), ``excluded`` (a low-quality clip left out
  of the metrics, as the paper excludes four), ``note``.
- ``labels``: interval annotations made in the page (the 2 s grid or free length), in the schema of the
  annotations CSV (docs/formats.md), keyed by (recording, person, annotator, t_start_s).
"""

from __future__ import annotations

import contextlib
import math
import os
import sqlite3
import threading
import time
from collections.abc import Iterator
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import pandas as pd

from readtheroom.errors import EvaluationError
from readtheroom.formats.annotations import ANNOTATION_COLUMNS, CUES, DECISIONS, PREAMBLES, SIGNALS

VERDICTS_DB = "verdicts.sqlite"
ACTION_VERDICTS = ("right", "wrong", "ambiguous")
_TOUCH_S = 1e-6  # two intervals may touch (one's end is the next one's start)

_SCHEMA = """
CREATE TABLE IF NOT EXISTS verdicts (
    key TEXT PRIMARY KEY,
    log_correct INTEGER,
    invented INTEGER,
    action TEXT,
    excluded INTEGER NOT NULL DEFAULT 0,
    note TEXT NOT NULL DEFAULT '',
    updated_at REAL NOT NULL
);
CREATE TABLE IF NOT EXISTS labels (
    recording TEXT NOT NULL,
    person_id INTEGER NOT NULL,
    annotator TEXT NOT NULL,
    t_start_s REAL NOT NULL,
    t_end_s REAL NOT NULL,
    preamble TEXT NOT NULL,
    cue TEXT NOT NULL,
    signal TEXT NOT NULL,
    decision TEXT NOT NULL,
    updated_at REAL NOT NULL,
    PRIMARY KEY (recording, person_id, annotator, t_start_s)
);
"""


@dataclass(frozen=True, slots=True)
class Verdict:
    key: str
    log_correct: bool | None = None
    invented: int | None = None
    action: str | None = None  # right | wrong | ambiguous
    excluded: bool = False
    note: str = ""
    updated_at: float = 0.0

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    @property
    def judged(self) -> bool:
        return self.log_correct is not None or self.action is not None or self.invented is not None


_LABEL_VOCAB = {"preamble": PREAMBLES, "cue": CUES, "signal": SIGNALS, "decision": DECISIONS}


def _check_verdict(v: Verdict) -> None:
    if not v.key or len(v.key) > 500:
        raise EvaluationError("verdict: 'key' must be a non-empty event key")
    if v.action is not None and v.action not in ACTION_VERDICTS:
        raise EvaluationError(
            f"verdict {v.key}: action must be one of {', '.join(ACTION_VERDICTS)}, got {v.action!r}"
        )
    if v.invented is not None and not 0 <= v.invented <= 1000:
        raise EvaluationError(f"verdict {v.key}: invented must be a count in 0..1000")
    if len(v.note) > 10_000:
        raise EvaluationError(f"verdict {v.key}: note longer than 10000 characters")


class VerdictStore:
    """Thread-safe access to ``RUN_DIR/verdicts.sqlite`` (one short connection per call)."""

    def __init__(self, path: str | os.PathLike[str]) -> None:
        p = Path(path)
        self.path = p / VERDICTS_DB if p.is_dir() else p
        self._lock = threading.Lock()
        with self._connect() as db:
            db.executescript(_SCHEMA)

    @contextlib.contextmanager
    def _connect(self) -> Iterator[sqlite3.Connection]:
        try:
            db = sqlite3.connect(self.path, timeout=10.0)
        except sqlite3.Error as err:
            raise EvaluationError(f"{self.path}: cannot open the verdict store ({err})") from err
        try:
            db.execute("PRAGMA synchronous=FULL")
            with db:  # commits on success
                yield db
        except sqlite3.DatabaseError as err:
            raise EvaluationError(
                f"{self.path}: verdict store failed ({err}); move the file aside to start afresh"
            ) from err
        finally:
            db.close()

    # -- verdicts ---------------------------------------------------------------------
    def put(self, verdict: Verdict) -> Verdict:
        _check_verdict(verdict)
        stamped = Verdict(**{**verdict.to_dict(), "updated_at": time.time()})
        with self._lock, self._connect() as db:
            db.execute(
                "INSERT OR REPLACE INTO verdicts VALUES (?, ?, ?, ?, ?, ?, ?)",
                (
                    stamped.key,
                    None if stamped.log_correct is None else int(stamped.log_correct),
                    stamped.invented,
                    stamped.action,
                    int(stamped.excluded),
                    stamped.note,
                    stamped.updated_at,
                ),
            )
        return stamped

    def all(self) -> dict[str, Verdict]:
        with self._lock, self._connect() as db:
            rows = db.execute(
                "SELECT key, log_correct, invented, action, excluded, note, updated_at "
                "FROM verdicts"
            ).fetchall()
        return {
            r[0]: Verdict(
                key=r[0],
                log_correct=None if r[1] is None else bool(r[1]),
                invented=r[2],
                action=r[3],
                excluded=bool(r[4]),
                note=r[5],
                updated_at=r[6],
            )
            for r in rows
        }

    def get(self, key: str) -> Verdict | None:
        return self.all().get(key)

    # -- interval labels --------------------------------------------------------------
    def put_label(self, row: dict[str, Any]) -> None:
        try:
            rec = str(row["recording"])
            pid = int(row["person_id"])
            annotator = str(row.get("annotator") or "a").strip() or "a"
            t0, t1 = float(row["t_start_s"]), float(row["t_end_s"])
        except (KeyError, TypeError, ValueError) as err:
            raise EvaluationError(
                f"label: needs recording, person_id, t_start_s, t_end_s ({err!r})"
            ) from err
        if not (math.isfinite(t0) and math.isfinite(t1)) or t0 < 0:
            raise EvaluationError(f"label {rec}: times must be finite and >= 0 s")
        if t1 <= t0:
            raise EvaluationError(f"label {rec}: t_end_s must be after t_start_s")
        values = {}
        for col, vocab in _LABEL_VOCAB.items():
            v = str(row.get(col) or ("probe" if col == "decision" else "none"))
            if v not in vocab:
                raise EvaluationError(f"label {rec}: {col} must be one of {', '.join(vocab)}")
            values[col] = v
        with self._lock, self._connect() as db:
            # the annotations CSV refuses overlapping intervals, so the store does too
            clash = db.execute(
                "SELECT t_start_s, t_end_s FROM labels WHERE recording = ? AND person_id = ? "
                "AND annotator = ? AND t_start_s != ? AND t_start_s < ? AND t_end_s > ? "
                "ORDER BY t_start_s LIMIT 1",
                (rec, pid, annotator, t0, t1 - _TOUCH_S, t0 + _TOUCH_S),
            ).fetchone()
            if clash is not None:
                raise EvaluationError(
                    f"label {rec}: interval {t0:g}-{t1:g} s of person {pid} overlaps the "
                    f"labelled {clash[0]:g}-{clash[1]:g} s; delete that one first"
                )
            db.execute(
                "INSERT OR REPLACE INTO labels VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
                (rec, pid, annotator, t0, t1, *values.values(), time.time()),
            )

    def delete_label(
        self, recording: str, person_id: int, annotator: str, t_start_s: float
    ) -> bool:
        """Forget one interval label; False when there was none."""
        with self._lock, self._connect() as db:
            cur = db.execute(
                "DELETE FROM labels WHERE recording = ? AND person_id = ? AND annotator = ? "
                "AND abs(t_start_s - ?) < ?",
                (recording, person_id, annotator, t_start_s, _TOUCH_S),
            )
            return cur.rowcount > 0

    def clear_labels(self) -> None:
        with self._lock, self._connect() as db:
            db.execute("DELETE FROM labels")

    def labels(self, recording: str | None = None) -> pd.DataFrame:
        """Interval labels as an annotations frame (``episode_id`` = the recording)."""
        q = (
            "SELECT recording, person_id, annotator, t_start_s, t_end_s, preamble, cue, "
            "signal, decision FROM labels"
        )
        args: tuple[Any, ...] = ()
        if recording is not None:
            q += " WHERE recording = ?"
            args = (recording,)
        with self._lock, self._connect() as db:
            rows = db.execute(q + " ORDER BY recording, person_id, annotator, t_start_s", args)
            data = rows.fetchall()
        return pd.DataFrame(data, columns=list(ANNOTATION_COLUMNS))
