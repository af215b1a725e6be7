"""A content-addressed SQLite store of VLM requests and replies.

The key hashes everything that decides a reply: backend, model, purpose, prompt text,
the clip's ``frames_sha256`` (what it shows, not its file's bytes: x264 can turn the same
pictures into other bytes), temperature, sample index and the backend's output-relevant
options, never an API key or a path. Caches written before clips had ``frames_sha256``
(keyed by the file's hash) miss their video replies once; text-only replies still hit. Each write is one transaction (SQLite commits atomically; WAL keeps readers
going), so a crash leaves either the whole row or none of it.

Only answers are stored in ``replies``: a reply that is empty or that its purpose's
parser cannot read (:func:`~readtheroom.stage2.parsing.readable`) goes to ``failures``
instead, for the record, and is never served back, so a rerun asks again. With
``reuse=False`` (``--refresh-cache``) nothing is served, every answer is asked afresh and
overwrites its row.
"""

from __future__ import annotations

import hashlib
import json
import os
import sqlite3
import threading
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Protocol

from readtheroom.errors import StageTwoError

_SCHEMA = """
CREATE TABLE IF NOT EXISTS replies (
    key TEXT PRIMARY KEY,
    content_key TEXT NOT NULL,
    backend TEXT NOT NULL,
    model TEXT NOT NULL,
    purpose TEXT NOT NULL,
    sample_index INTEGER NOT NULL,
    temperature REAL NOT NULL,
    media_sha256 TEXT NOT NULL,
    prompt TEXT NOT NULL,
    text TEXT NOT NULL,
    latency_s REAL NOT NULL,
    tokens_in INTEGER,
    tokens_out INTEGER,
    cost_usd REAL,
    created_unix_s REAL NOT NULL,
    structured INTEGER NOT NULL DEFAULT 0
);
CREATE INDEX IF NOT EXISTS replies_content ON replies (content_key);
CREATE TABLE IF NOT EXISTS failures (
    key TEXT NOT NULL,
    content_key TEXT NOT NULL,
    backend TEXT NOT NULL,
    model TEXT NOT NULL,
    purpose TEXT NOT NULL,
    sample_index INTEGER NOT NULL,
    text TEXT NOT NULL,
    created_unix_s REAL NOT NULL
);
"""


def content_key(
    *, purpose: str, prompt: str, frames_sha256: str, temperature: float, sample_index: int
) -> str:
    """The hash of a request's content alone (what ``replay`` matches on):
    ``frames_sha256`` is the clip's (``Clip.frames_sha256``), "" for a text-only prompt."""
    blob = json.dumps(
        [purpose, prompt, frames_sha256, round(float(temperature), 6), int(sample_index)]
    )
    return hashlib.sha256(blob.encode()).hexdigest()


def request_key(backend: str, model: str, options: str, content: str) -> str:
    """The full key: which backend and model, with which options, answered this content."""
    return hashlib.sha256(json.dumps([backend, model, options, content]).encode()).hexdigest()


def sample_key(backend: str, model: str, options_key: str, seed: int, content: str) -> str:
    """The key of one sample: :func:`request_key` with the seed among the options (the
    heuristic samples locally from it). No strategy in it: strategies share samples."""
    return request_key(backend, model, f"{options_key};seed={seed}", content)


@dataclass(frozen=True, slots=True)
class SampleOrigin:
    """Which sample a stored row answers: the first columns of both ``replies`` and
    ``failures`` (:func:`origin_row`)."""

    key: str
    content: str
    backend: str
    model: str
    purpose: str
    sample_index: int


@dataclass(frozen=True, slots=True)
class Answer:
    """A fresh answer to store: the columns of ``replies`` between the origin's and the
    write time, in their order (the last, ``structured``, was added later)."""

    temperature: float
    media_sha256: str
    prompt: str
    text: str
    latency_s: float
    tokens_in: int | None
    tokens_out: int | None
    cost_usd: float | None
    structured: bool = False


def origin_row(origin: SampleOrigin) -> dict[str, object]:
    """A stored row's first fields, named as the columns of ``replies`` and ``failures``."""
    return {
        "key": origin.key,
        "content_key": origin.content,
        "backend": origin.backend,
        "model": origin.model,
        "purpose": origin.purpose,
        "sample_index": origin.sample_index,
    }


def answer_row(origin: SampleOrigin, answer: Answer, created_unix_s: float) -> dict[str, object]:
    """The one row layout of a stored answer, both stores': every column of ``replies``
    by name, in the table's order (the SQLite cache inserts the values, the file cache
    writes the row as JSON)."""
    row = {**origin_row(origin), **asdict(answer), "created_unix_s": created_unix_s}
    row["structured"] = row.pop("structured")  # the column added last stays last
    return row


def failure_row(origin: SampleOrigin, text: str, created_unix_s: float) -> dict[str, object]:
    """The row of a reply that is no answer: the columns of ``failures``, in their order."""
    return {**origin_row(origin), "text": text, "created_unix_s": created_unix_s}


@dataclass(frozen=True, slots=True)
class CachedReply:
    text: str
    latency_s: float
    tokens_in: int | None
    tokens_out: int | None
    cost_usd: float | None
    backend: str
    model: str
    structured: bool = False


class ReplyStore(Protocol):
    """What a response cache offers (:class:`ResponseCache`, one SQLite file for one
    machine; :class:`~readtheroom.stage2.filecache.FileResponseCache`, a folder of files
    for storage several machines share)."""

    path: Path
    reuse: bool
    hits: int
    misses: int

    def get(self, key: str) -> CachedReply | None: ...

    def find(self, content: str, model: str | None = None) -> CachedReply | None: ...

    def put(self, origin: SampleOrigin, answer: Answer) -> None: ...

    def put_failure(self, origin: SampleOrigin, *, text: str) -> None: ...

    def failures(self) -> int: ...

    def __len__(self) -> int: ...

    def close(self) -> None: ...


#: Suffixes of a new cache path that ask for the SQLite file (any other new path is a folder).
SQLITE_SUFFIXES = (".sqlite", ".sqlite3", ".db")


def is_folder_cache(path: str | os.PathLike[str]) -> bool:
    """An existing folder, or a new path without a SQLite suffix: the file-per-reply store."""
    p = Path(path)
    return p.is_dir() or (not p.exists() and p.suffix.lower() not in SQLITE_SUFFIXES)


def open_cache(path: str | os.PathLike[str], *, reuse: bool = True) -> ReplyStore:
    """The cache at ``path``: a folder of files (safe on storage several machines share)
    or a SQLite file (one machine), by :func:`is_folder_cache`."""
    if is_folder_cache(path):
        from readtheroom.stage2.filecache import FileResponseCache

        return FileResponseCache(path, reuse=reuse)
    return ResponseCache(path, reuse=reuse)


class ResponseCache:
    """``ResponseCache(path)``: get / put replies by key; safe across threads. With
    ``reuse=False`` :meth:`get` finds nothing (answers are still written)."""

    def __init__(self, path: str | os.PathLike[str], *, reuse: bool = True) -> None:
        self.path = Path(path)
        self.reuse = reuse
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._lock = threading.Lock()
        try:
            self._db = sqlite3.connect(self.path, check_same_thread=False, isolation_level=None)
            self._db.execute("PRAGMA journal_mode=WAL")
            self._db.executescript(_SCHEMA)
            columns = {row[1] for row in self._db.execute("PRAGMA table_info(replies)")}
            if "structured" not in columns:  # a cache written before structured answers
                self._db.execute(
                    "ALTER TABLE replies ADD COLUMN structured INTEGER NOT NULL DEFAULT 0"
                )
        except sqlite3.DatabaseError as err:
            raise StageTwoError(
                f"{self.path}: not a readable response cache ({err}); delete it or pass another --cache"
            ) from err
        self.hits = 0
        self.misses = 0

    def _row(self, sql: str, args: tuple[object, ...]) -> CachedReply | None:
        with self._lock:
            row = self._db.execute(sql, args).fetchone()
        if row is None:
            self.misses += 1
            return None
        self.hits += 1
        text, latency_s, tokens_in, tokens_out, cost_usd, backend, model, structured = row
        return CachedReply(
            text, latency_s, tokens_in, tokens_out, cost_usd, backend, model, bool(structured)
        )

    def get(self, key: str) -> CachedReply | None:
        if not self.reuse:
            self.misses += 1
            return None
        return self._row(
            "SELECT text, latency_s, tokens_in, tokens_out, cost_usd, backend, model, structured "
            "FROM replies WHERE key = ?",
            (key,),
        )

    def find(self, content: str, model: str | None = None) -> CachedReply | None:
        """The newest reply to this content from any backend (or only from ``model``)."""
        where = "content_key = ?" + ("" if model is None else " AND model = ?")
        args: tuple[object, ...] = (content,) if model is None else (content, model)
        return self._row(
            "SELECT text, latency_s, tokens_in, tokens_out, cost_usd, backend, model, structured "
            f"FROM replies WHERE {where} ORDER BY created_unix_s DESC LIMIT 1",
            args,
        )

    def put(self, origin: SampleOrigin, answer: Answer) -> None:
        self._insert("INSERT OR REPLACE INTO replies", answer_row(origin, answer, time.time()))

    def put_failure(self, origin: SampleOrigin, *, text: str) -> None:
        """Record a reply that is no answer (empty, unreadable); :meth:`get` never serves it."""
        self._insert("INSERT INTO failures", failure_row(origin, text, time.time()))

    def _insert(self, into: str, row: dict[str, object]) -> None:
        """One row, by column name, in one transaction."""
        columns = ", ".join(row)
        marks = ", ".join("?" * len(row))
        with self._lock:
            self._db.execute("BEGIN IMMEDIATE")
            try:
                self._db.execute(f"{into} ({columns}) VALUES ({marks})", tuple(row.values()))
                self._db.execute("COMMIT")
            except BaseException:
                self._db.execute("ROLLBACK")
                raise

    def failures(self) -> int:
        """How many replies were recorded as failures (not answers)."""
        with self._lock:
            (n,) = self._db.execute("SELECT COUNT(*) FROM failures").fetchone()
        return int(n)

    def __len__(self) -> int:
        with self._lock:
            (n,) = self._db.execute("SELECT COUNT(*) FROM replies").fetchone()
        return int(n)

    def close(self) -> None:
        with self._lock:
            self._db.close()

    def __enter__(self) -> ResponseCache:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
