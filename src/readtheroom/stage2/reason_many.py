"""``reason`` over the events of several recordings: the events are grouped by the
recording they name (``PreambleEvent.recording``), and each group is one task on an
executor (``local`` or ``ray``) writing ``OUT/<recording>/calls.jsonl`` and its clips.

A task reads its recording and keypoints itself (paths every node sees; no frames
cross), builds its own reasoner from the job's options and opens the response cache
itself: ``OUT/cache.sqlite`` on one machine, a folder of files (``OUT/responses/``)
when the tasks may run on several (SQLite is not safe there: docs/scale.md).
Resumable twice over: a recording whose events were all answered with this config is
skipped (``OUT/recordings/``), and inside a recording the events already answered are
(:func:`~readtheroom.stage2.event_file.reason_events`). A recording with a failed
event is a failed task: the rerun asks again for those events only.
"""

from __future__ import annotations

import asyncio
import os
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from readtheroom.errors import ConfigError, FormatError, StageTwoError
from readtheroom.executors import Executor, ResumedBatch, run_resumable
from readtheroom.executors.resume import file_identity, stamp
from readtheroom.records import PreambleEvent
from readtheroom.stage2.cache import ReplyStore
from readtheroom.stage2.event_file import ReasonSummary


@dataclass(frozen=True)
class ReasonerSpec:
    """How each task builds its reasoner (``build_reasoner``'s arguments) and cache."""

    vlm: str
    backend_options: dict[str, Any] = field(default_factory=dict)
    reasoner_options: dict[str, Any] = field(default_factory=dict)
    cache_path: Path | None = None  # None: no cache
    reuse_cache: bool = True
    blur_bystanders: bool = False


@dataclass(frozen=True)
class ReasonJob:
    """One recording's events, as an executor ships them: the events as dicts and paths."""

    recording: Path
    keypoints: Path | None  # None: keypoints_for's default (beside it, else perception)
    events: tuple[dict[str, Any], ...]
    out_dir: Path
    spec: ReasonerSpec


def reason_recording(job: ReasonJob) -> dict[str, Any]:
    """Reason one recording's events into ``job.out_dir`` (module-level, so a remote
    executor can ship it); the summary as a dict. Failed events raise, after their rows
    are written: the batch lists the recording, a rerun retries those events."""

    from readtheroom.stage2.cache import open_cache
    from readtheroom.stage2.reasoner import build_reasoner

    spec = job.spec
    cache = None if spec.cache_path is None else open_cache(spec.cache_path, reuse=spec.reuse_cache)
    reasoner = build_reasoner(spec.vlm, spec.backend_options, cache, **spec.reasoner_options)
    events = [PreambleEvent.from_dict(e) for e in job.events]
    summary = reason_recording_events(
        reasoner,
        cache,
        events,
        job.recording,
        job.keypoints,
        job.out_dir,
        blur_bystanders=spec.blur_bystanders,
    )
    failed_vlm = summary.statuses.get("failed", 0)
    if summary.failed or failed_vlm:
        first = summary.failed[0][1] if summary.failed else "status 'failed' in calls.jsonl"
        raise StageTwoError(
            f"{len(summary.failed) + failed_vlm} of {len(events)} event(s) failed (first: "
            f"{first}); rerun to ask again for those"
        )
    return {
        "done": summary.done,
        "skipped": summary.skipped,
        "actions": summary.actions,
        "statuses": summary.statuses,
    }


def reason_recording_events(
    reasoner: Any,
    cache: ReplyStore | None,
    events: list[PreambleEvent],
    recording: str | os.PathLike[str],
    keypoints: str | os.PathLike[str] | None,
    out_dir: str | os.PathLike[str],
    *,
    blur_bystanders: bool = False,
) -> ReasonSummary:
    """One recording's events through ``reasoner`` into ``out_dir`` (``reason_events``),
    its backend checked first (a wrong URL fails in seconds, before any perception) and
    closed after, and ``cache`` closed (SQLite checkpoints its WAL now)."""
    from readtheroom.perception import keypoints_for
    from readtheroom.stage2.event_file import reason_events

    async def go() -> ReasonSummary:
        try:
            await reasoner.preflight()
            table = keypoints_for(recording, keypoints)
            return await reason_events(
                events, recording, table, reasoner, out_dir, blur_bystanders=blur_bystanders
            )
        finally:
            await reasoner.backend.aclose()

    try:
        return asyncio.run(go())
    finally:
        if cache is not None:
            cache.close()


def group_events(
    events: Sequence[PreambleEvent], recordings: dict[str, tuple[Path, Path | None]]
) -> dict[str, list[PreambleEvent]]:
    """The events by the recording they name, in the order of ``recordings``; an event
    naming none of them is refused (the events of another dataset?)."""
    unknown = sorted({e.recording for e in events} - set(recordings))
    if unknown:
        raise FormatError(
            f"events name recording(s) {', '.join(repr(u) for u in unknown[:3])} that "
            f"--recording does not hold (it has {len(recordings)}: "
            f"{', '.join(list(recordings)[:3])}...); point --recording at their folder or dataset"
        )
    return {
        name: [e for e in events if e.recording == name]
        for name in recordings
        if any(e.recording == name for e in events)
    }


def reason_many(
    events: Sequence[PreambleEvent],
    recordings: dict[str, tuple[Path, Path | None]],
    out_dir: Path,
    spec: ReasonerSpec,
    *,
    executor: Executor | None = None,
) -> ResumedBatch:
    """Every recording's events one task each (module docstring); ``recordings`` maps a
    name to its recording and keypoints file (None: the default)."""
    from readtheroom import __version__
    from readtheroom.stage2.cache import is_folder_cache

    distributed = executor is not None and executor.distributed
    if distributed and spec.cache_path is not None and not is_folder_cache(spec.cache_path):
        raise ConfigError(
            f"--cache {spec.cache_path}: a SQLite cache is not safe on storage several "
            "machines share; name a folder (docs/scale.md)"
        )
    jobs = []
    for name, evs in group_events(events, recordings).items():
        recording, keypoints = recordings[name]
        job = ReasonJob(recording, keypoints, tuple(e.to_dict() for e in evs), out_dir / name, spec)
        made_by = stamp(
            {
                "version": __version__,
                "events": job.events,
                "recording": file_identity(recording),
                "keypoints": None if keypoints is None else file_identity(keypoints),
                "vlm": spec.vlm,
                "backend_options": spec.backend_options,
                "reasoner_options": spec.reasoner_options,
                "blur_bystanders": spec.blur_bystanders,
            }
        )
        jobs.append((name, job, made_by))
    return run_resumable(reason_recording, jobs, out_dir / "recordings", executor)


def recordings_under(
    target: Path, keypoints_dir: Path | None = None
) -> dict[str, tuple[Path, Path | None]] | None:
    """``name -> (recording, keypoints)`` of a dataset (its keypoints files where it
    lists them) or of a folder of recordings (``keypoints_dir/<name>.parquet`` where
    there is one, as ``keypoints FOLDER --out DIR`` writes them); None: one recording."""
    from readtheroom.formats.manifest import MANIFEST, read_dataset
    from readtheroom.recordings import is_recording, recording_name

    if (target / MANIFEST).is_file():
        ds = read_dataset(target)
        return {
            ep.episode_id: (
                ds.path(ep, "bag"),
                ds.path(ep, "keypoints") if "keypoints" in ep.files else None,
            )
            for ep in ds.episodes
            if "bag" in ep.files
        }
    if not target.is_dir() or is_recording(target):
        return None
    found: dict[str, tuple[Path, Path | None]] = {}
    for p in sorted(p for p in target.iterdir() if is_recording(p)):
        name = recording_name(p)
        kp = keypoints_dir / f"{name}.parquet" if keypoints_dir is not None else None
        found[name] = (p, kp if kp is not None and kp.is_file() else None)
    return found or None
