"""The response cache as a folder of files, one per reply: safe on storage that several
machines share (NFS, a cluster's shared disk), where the SQLite cache is not.

SQLite relies on POSIX byte-range locks, which network file systems implement unreliably,
and its WAL mode on shared memory that two hosts never share: two nodes writing one
``cache.sqlite`` can corrupt it. Here every reply is its own file, named by its key
(content-addressed: the key hashes everything that decides the reply), written to a temp
beside it and renamed into place (:mod:`readtheroom.atomic`). A rename is atomic on a
local disk and on NFS alike, so a reader sees a whole reply or none, with no lock at all.
Two nodes answering the same key both write a whole answer to it; the last rename wins.

Layout under the folder::

    replies/ab/abcdef....json          one reply (its key's hash, its content's hash, the text)
    by_content/12/1234..../abcdef...   an empty marker: this content was answered by that key
    failures/abcdef....<uuid>.json     a reply that was no answer (never served)

Same interface and semantics as :class:`~readtheroom.stage2.cache.ResponseCache`.
"""

from __future__ import annotations

import json
import os
import threading
import time
import uuid
from pathlib import Path
from typing import Any

from readtheroom.atomic import write_json, write_text
from readtheroom.errors import StageTwoError
from readtheroom.stage2.cache import (
    Answer,
    CachedReply,
    SampleOrigin,
    answer_row,
    failure_row,
)


class FileResponseCache:
    """``FileResponseCache(folder)``: get / put replies by key, one file each."""

    def __init__(self, path: str | os.PathLike[str], *, reuse: bool = True) -> None:
        self.path = Path(path)
        self.reuse = reuse
        if self.path.exists() and not self.path.is_dir():
            raise StageTwoError(
                f"{self.path}: not a folder; a file-per-reply cache is a folder "
                "(a .sqlite file is the single-machine cache)"
            )
        for part in ("replies", "by_content", "failures"):
            (self.path / part).mkdir(parents=True, exist_ok=True)
        self._lock = threading.Lock()  # the counters only: files need no lock
        self.hits = 0
        self.misses = 0

    def _reply_file(self, key: str) -> Path:
        return self.path / "replies" / key[:2] / f"{key}.json"

    def _count(self, hit: bool) -> None:
        with self._lock:
            if hit:
                self.hits += 1
            else:
                self.misses += 1

    def _read(self, file: Path) -> dict[str, Any] | None:
        try:
            row = json.loads(file.read_text(encoding="utf-8"))
        except FileNotFoundError:
            return None
        except (OSError, ValueError) as err:
            raise StageTwoError(
                f"{file}: not a readable cached reply ({err}); delete it or pass another --cache"
            ) from err
        return row if isinstance(row, dict) else None

    @staticmethod
    def _reply(row: dict[str, Any]) -> CachedReply:
        return CachedReply(
            text=row["text"],
            latency_s=row["latency_s"],
            tokens_in=row["tokens_in"],
            tokens_out=row["tokens_out"],
            cost_usd=row["cost_usd"],
            backend=row["backend"],
            model=row["model"],
            structured=bool(row.get("structured", False)),
        )

    def get(self, key: str) -> CachedReply | None:
        row = self._read(self._reply_file(key)) if self.reuse else None
        self._count(row is not None)
        return None if row is None else self._reply(row)

    def find(self, content: str, model: str | None = None) -> CachedReply | None:
        """The newest reply to this content from any backend (or only from ``model``)."""
        folder = self.path / "by_content" / content[:2] / content
        rows = []
        if folder.is_dir():
            for marker in folder.iterdir():
                if marker.name.startswith("."):
                    continue  # a marker being written
                row = self._read(self._reply_file(marker.name))
                if row is not None and (model is None or row["model"] == model):
                    rows.append(row)
        self._count(bool(rows))
        if not rows:
            return None
        return self._reply(max(rows, key=lambda r: (r["created_unix_s"], r["key"])))

    def put(self, origin: SampleOrigin, answer: Answer) -> None:
        key, content = origin.key, origin.content
        row = answer_row(origin, answer, time.time())
        write_json(self._reply_file(key), row)  # the reply first: a marker never dangles
        write_text(self.path / "by_content" / content[:2] / content / key, "")

    def put_failure(self, origin: SampleOrigin, *, text: str) -> None:
        """Record a reply that is no answer (empty, unreadable); :meth:`get` never serves it."""
        row = failure_row(origin, text, time.time())
        write_json(self.path / "failures" / f"{origin.key}.{uuid.uuid4().hex}.json", row)

    def failures(self) -> int:
        return sum(1 for p in (self.path / "failures").glob("*.json"))

    def __len__(self) -> int:
        return sum(1 for p in (self.path / "replies").glob("*/*.json"))

    def close(self) -> None:
        return None

    def __enter__(self) -> FileResponseCache:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
