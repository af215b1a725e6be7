"""Keypoints of many recordings (a folder or a dataset) into ``OUT/<name>.parquet``, one
task per recording on an executor (``local`` or ``ray``), resumable.

Each file records what made it (``made_by`` in its Parquet metadata: the pose backend,
its options, the recording's size and mtime, the readtheroom version, hashed); a file
made by this very configuration is skipped, any other is made again (the write is
atomic, so a file either is whole or is not there). A failed recording is reported,
listed in ``OUT/failures.json``, and the rest go on.
"""

from __future__ import annotations

import hashlib
import json
import logging
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from readtheroom.atomic import write_json
from readtheroom.errors import ConfigError
from readtheroom.executors import Executor, TaskResources, create_executor

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class KeypointsJob:
    """One recording's keypoints, as an executor ships it: paths and options only."""

    recording: Path
    out: Path
    pose: str
    options: dict[str, Any] = field(default_factory=dict)
    made_by: str = ""


@dataclass(frozen=True)
class KeypointsDone:
    name: str
    out: Path
    rows: int
    tracks: int
    frames: int


@dataclass
class KeypointsBatch:
    """What :func:`keypoints_many` did: made, skipped (already made so), failed."""

    done: list[KeypointsDone]
    skipped: list[str]
    failures: dict[str, str]


def made_by(recording: Path, pose: str, options: dict[str, Any]) -> str:
    """The hash of what decides a recording's keypoints file."""
    from readtheroom import __version__
    from readtheroom.perception.head_pose import estimator_identity

    files = (
        sorted(p for p in recording.rglob("*") if p.is_file())
        if recording.is_dir()
        else [recording]
    )
    stats = [p.stat() for p in files if p.exists()]
    identity = {
        "version": __version__,
        "pose": pose,
        "options": options,
        # a fixed estimator (its revision bumped) makes the head-pose columns again
        "head_pose": estimator_identity(options.get("head_pose")),
        "recording": str(recording.resolve()),
        "size_bytes": sum(s.st_size for s in stats),
        "mtime_ns": max((s.st_mtime_ns for s in stats), default=0),
    }
    return hashlib.sha256(json.dumps(identity, sort_keys=True, default=str).encode()).hexdigest()


def _made_by_of(path: Path) -> str | None:
    """The ``made_by`` a keypoints file records (None: no file, or not one of ours)."""
    if not path.is_file():
        return None
    import pyarrow.parquet as pq

    try:
        meta = pq.read_schema(path).metadata or {}
        value = json.loads(meta.get(b"readtheroom", b"{}")).get("made_by")
    except (OSError, ValueError):
        return None
    return value if isinstance(value, str) else None


def keypoints_job(job: KeypointsJob) -> KeypointsDone:
    """Run one :class:`KeypointsJob` (module-level, so a remote executor can ship it)."""
    from readtheroom.formats import write_keypoints
    from readtheroom.perception.extract import extract_keypoints
    from readtheroom.perception.head_pose import estimator_identity

    df = extract_keypoints(job.recording, job.pose, **job.options)
    meta = {
        "fps": df.attrs.get("fps"),
        "width_px": df.attrs.get("width_px"),
        "height_px": df.attrs.get("height_px"),
        "source": job.pose,
        "head_pose": estimator_identity(job.options.get("head_pose")),
        "made_by": job.made_by,
    }
    write_keypoints(job.out, df, metadata=meta)
    tracks = int(df["track_id"].nunique()) if len(df) else 0
    return KeypointsDone(job.out.stem, job.out, len(df), tracks, int(df.attrs.get("frames", 0)))


def keypoints_many(
    items: list[tuple[str, Path]],
    out_dir: Path,
    pose: str,
    options: dict[str, Any] | None = None,
    *,
    executor: Executor | None = None,
    force: bool = False,
) -> KeypointsBatch:
    """``OUT/<name>.parquet`` for every ``(name, recording)``; see the module docstring."""
    options = dict(options or {})
    runner = executor or create_executor("local")
    out_dir.mkdir(parents=True, exist_ok=True)
    jobs, skipped = [], []
    for name, path in items:
        out = out_dir / f"{name}.parquet"
        stamp = made_by(path, pose, options)
        if not force and _made_by_of(out) == stamp:
            skipped.append(name)
            continue
        jobs.append((name, KeypointsJob(path, out, pose, options, stamp)))
    on_gpu = str(options.get("device", "cpu")).startswith(("cuda", "gpu"))
    resources = TaskResources(num_cpus=1.0, num_gpus=1.0 if on_gpu else 0.0)
    done: dict[str, KeypointsDone] = {}
    failures: dict[str, str] = {}
    outcomes = runner.run(keypoints_job, jobs, resources)
    try:
        for outcome in outcomes:
            if outcome.config_error:
                raise ConfigError(outcome.error or "configuration error")
            if outcome.result is not None:
                done[outcome.key] = outcome.result
            else:
                failures[outcome.key] = outcome.error or "failed"
                log.debug("keypoints of %s failed: %s", outcome.key, failures[outcome.key])
    finally:
        close = getattr(outcomes, "close", None)
        if close is not None:
            close()
    write_json(
        out_dir / "failures.json",
        [
            {"recording": name, "path": str(path), "error": failures[name]}
            for name, path in items
            if name in failures
        ],
    )
    ordered = [done[name] for name, _ in items if name in done]
    return KeypointsBatch(ordered, skipped, failures)
