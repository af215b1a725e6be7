"""A batch of independent tasks with small JSON results, resumable: each result is kept
as ``DIR/<key>.json`` beside the stamp of what made it (a hash of its inputs), so a rerun
skips the keys already done so and runs the rest. What ``eval stage1``, ``eval
policies`` and ``reason`` run one task per recording with.

    batch = run_resumable(fn, [(key, job, stamp), ...], resume_dir, executor)
    batch.results["d1_e01"]   # the task's dict, as read back from its JSON

Every result, made now or read from a file, goes through the same JSON text, so a
resumed batch and a fresh one (on any executor) hand the caller the same data. The
driver writes the files (atomically, as each task ends), so a task needs no shared
storage of its own and a killed driver loses only the tasks not finished yet.
"""

from __future__ import annotations

import hashlib
import json
import logging
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TypeVar

from readtheroom.atomic import write_text
from readtheroom.errors import ConfigError, ReadTheRoomError
from readtheroom.executors.base import Executor, TaskResources, create_executor

log = logging.getLogger(__name__)
J = TypeVar("J")


@dataclass(frozen=True)
class ResumedBatch:
    """Each key's result (in the order the jobs were given), the keys run now, the keys
    resumed from their files, and the failed ones with their one-line errors."""

    results: dict[str, dict[str, Any]]
    done: list[str]
    skipped: list[str]
    failures: dict[str, str]

    def summary(self, what: str = "recordings") -> str:
        n = len(self.done) + len(self.skipped) + len(self.failures)
        return (
            f"{n} {what} ({len(self.done)} done, {len(self.skipped)} resumed, "
            f"{len(self.failures)} failed)"
        )


def stamp(identity: dict[str, Any]) -> str:
    """The hash of what decides a result (its inputs, options, the version)."""
    text = json.dumps(identity, sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()


def file_identity(path: Path) -> dict[str, Any]:
    """A file as a stamp sees it: where, how big, when last written (cheap, no read)."""
    if not path.exists():
        return {"path": str(path), "missing": True}
    st = path.stat()
    return {"path": str(path.resolve()), "size_bytes": st.st_size, "mtime_ns": st.st_mtime_ns}


def run_resumable(
    fn: Callable[[J], dict[str, Any]],
    jobs: Sequence[tuple[str, J, str]],
    resume_dir: Path | None = None,
    executor: Executor | None = None,
    resources: TaskResources | None = None,
) -> ResumedBatch:
    """``fn(job)`` for every ``(key, job, stamp)`` whose ``resume_dir/<key>.json`` holds
    no result made with that stamp; ``resume_dir=None`` keeps nothing (every job runs).
    A bad option (ConfigError) stops the batch; any other failure is the key's."""
    runner = executor or create_executor("local")
    stamps = {key: made_by for key, _, made_by in jobs}
    texts: dict[str, str] = {}
    skipped: list[str] = []
    for key, _, made_by in jobs:
        kept = _kept(resume_dir, key, made_by)
        if kept is not None:
            texts[key] = kept
            skipped.append(key)
    todo = [(key, job) for key, job, _ in jobs if key not in texts]
    done: list[str] = []
    failures: dict[str, str] = {}
    outcomes = runner.run(fn, todo, resources or TaskResources())
    try:
        for outcome in outcomes:
            if outcome.config_error:
                raise ConfigError(outcome.error or "configuration error")
            if outcome.result is None:
                failures[outcome.key] = outcome.error or "failed"
                log.debug("%s failed: %s", outcome.key, failures[outcome.key])
                continue
            record = {"made_by": stamps[outcome.key], "result": outcome.result}
            text = json.dumps(record, default=_plain)
            if resume_dir is not None:
                write_text(_path(resume_dir, outcome.key), text + "\n")
            texts[outcome.key] = text
            done.append(outcome.key)
    finally:
        close = getattr(outcomes, "close", None)
        if close is not None:
            close()  # cancels what is still running when the batch stopped early
    results = {key: json.loads(texts[key])["result"] for key, _, _ in jobs if key in texts}
    order = {key: i for i, (key, _, _) in enumerate(jobs)}
    return ResumedBatch(results, sorted(done, key=order.__getitem__), skipped, failures)


def _plain(obj: Any) -> Any:
    """A numpy scalar as the Python number it holds (a task's counts often are)."""
    item = getattr(obj, "item", None)
    if callable(item):
        return item()
    raise TypeError(f"a task's result holds a {type(obj).__name__}, which JSON cannot")


def _path(resume_dir: Path, key: str) -> Path:
    if not key or "/" in key or "\\" in key or key.startswith("."):
        raise ConfigError(f"{key!r}: cannot name a result file; use ids without / or a dot first")
    return resume_dir / f"{key}.json"


def _kept(resume_dir: Path | None, key: str, made_by: str) -> str | None:
    """The JSON text of ``key``'s result made with ``made_by``, if it is on file."""
    if resume_dir is None:
        return None
    path = _path(resume_dir, key)
    try:
        text = path.read_text()
        if json.loads(text).get("made_by") == made_by:
            return text
    except (OSError, ValueError, AttributeError):
        pass  # missing, torn by another writer, or not ours: run it again
    return None


class BatchFailedError(ReadTheRoomError):
    """Some tasks of a batch failed (``batch`` says which, and why): the results that
    need every one of them (a metric over a split) are not made, the others are kept."""

    def __init__(self, message: str, batch: ResumedBatch) -> None:
        super().__init__(message)
        self.batch = batch
