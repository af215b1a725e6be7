"""``readtheroom reason``: Stage II over a file of Stage I events. Each event is one clip
job (``stage2.job``): cut from the recording, reasoned, one row appended to
``calls.jsonl``. Resumable (events already answered in ``calls.jsonl`` are skipped; one
whose reasoning ``failed``, a backend down or a reply unreadable, is asked again and its
row replaced) and a bad
event is reported and skipped, not fatal. The keypoints come from the caller (the CLI
reads them, or runs perception): Stage II runs no perception."""

from __future__ import annotations

import json
import logging
import os
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pandas as pd

from readtheroom.atomic import read_jsonl, write_jsonl
from readtheroom.errors import ConfigError, FormatError, ReadTheRoomError
from readtheroom.records import PreambleEvent
from readtheroom.stage2.job import ClipJob, ClipReasoner, window_scores
from readtheroom.stage2.reasoner import result_to_dict

log = logging.getLogger(__name__)


def read_events(path: str | os.PathLike[str]) -> list[PreambleEvent]:
    """Stage I events, one JSON object per line (``PreambleEvent.to_dict``)."""
    p = Path(path)
    if not p.is_file():
        raise FormatError(f"{p}: events file not found; write it with `readtheroom detect`")
    events = []
    for n, line in enumerate(p.read_text().splitlines(), start=1):
        if not line.strip():
            continue
        try:
            events.append(PreambleEvent.from_dict(json.loads(line)))
        except (json.JSONDecodeError, KeyError, ValueError, TypeError) as err:
            raise FormatError(
                f"{p}:{n}: not a PreambleEvent ({err}); one JSON event per line"
            ) from err
    return events


@dataclass
class ReasonSummary:
    """What ``reason_events`` did with an events file."""

    done: int = 0
    skipped: int = 0
    failed: list[tuple[str, str]] = field(default_factory=list)
    actions: dict[str, int] = field(default_factory=dict)
    statuses: dict[str, int] = field(default_factory=dict)  # answered / deferred / failed


async def reason_events(
    events: list[PreambleEvent],
    recording: str | os.PathLike[str],
    keypoints: pd.DataFrame,
    reasoner: ClipReasoner,
    out_dir: str | os.PathLike[str],
    *,
    blur_bystanders: bool = False,
    open_recording: Callable[[str], Any] | None = None,
) -> ReasonSummary:
    out = Path(out_dir)
    calls_path = out / "calls.jsonl"
    rows: list[dict[str, Any]] = read_jsonl(calls_path) if calls_path.is_file() else []
    rows = [r for r in rows if not _backend_failed(r)]  # rows of older runs too
    # a failed event is not done: it is retried (the cache holds only answers, so a
    # healthy server is asked again) and its old row replaced
    seen = {str(r["event"]["event_id"]) for r in rows if r.get("status") != "failed"}
    summary = ReasonSummary()
    if open_recording is None:
        from readtheroom.recordings import open_recording as _open

        open_recording = _open
    with open_recording(str(recording)) as rec:
        fps = float(rec.fps)
        for event in events:
            if event.event_id in seen:
                summary.skipped += 1
                continue
            try:
                job = ClipJob.for_event(event, fps)
                rows_in = job.rows(keypoints)
                focal_t = rows_in.loc[rows_in["track_id"] == event.track_id, "t_s"].tolist()
                flagged = job.flagged(focal_t, window_scores(event, focal_t), threshold=0.5)
                frames = list(rec.frames(start_s=job.start_s, end_s=job.end_s))
                clip = job.cut(
                    frames,
                    rows_in,
                    out / "clips" / f"{event.event_id}.mp4",
                    flagged,
                    blur_bystanders=blur_bystanders,
                )
                result = await reasoner.reason(clip, job.context(rows_in, flagged))
            except ConfigError:
                raise  # a bad key or model name fails every event alike: stop at the first
            except ReadTheRoomError as err:
                log.error("event %s: %s", event.event_id, err)
                summary.failed.append((event.event_id, str(err)))
                continue
            row = {
                "event": event.to_dict(),
                "clip": clip.path,
                "clip_sha256": clip.media_sha256,
                "clip_frames_sha256": clip.frames_sha256,
            }
            row.update(result_to_dict(result))
            rows = [r for r in rows if str(r["event"]["event_id"]) != event.event_id]
            rows.append(row)
            write_jsonl(calls_path, rows)  # after every event: an interrupted run resumes
            summary.done += 1
            summary.actions[result.action.value] = summary.actions.get(result.action.value, 0) + 1
            summary.statuses[result.status.value] = summary.statuses.get(result.status.value, 0) + 1
    if not calls_path.exists():
        write_jsonl(calls_path, rows)
    return summary


def _backend_failed(row: dict[str, Any]) -> bool:
    """Whether a calls.jsonl row holds a backend failure (rows written before ``failure``
    existed say so in their justification)."""
    if "failure" in row:
        return row.get("status") == "failed" and row["failure"] == "backend"
    return str(row.get("justification", "")).startswith("backend failed")


#: The name ``ReasonSummary`` had in ``stage2.batch`` (kept for one release).
BatchSummary = ReasonSummary
