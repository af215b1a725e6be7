"""Offline Stage II over a file of Stage I events: cut each clip from the recording,
reason, append one row per event to ``calls.jsonl``. Resumable (events already in
``calls.jsonl`` are skipped) and a bad event is reported and skipped, not fatal."""

from __future__ import annotations

import json
import logging
import os
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pandas as pd

from readtheroom.atomic import read_jsonl, write_jsonl
from readtheroom.errors import ConfigError, FormatError, ReadTheRoomError, RecordingError
from readtheroom.formats.keypoints import read_keypoints
from readtheroom.records import PreambleEvent, TriggerKind
from readtheroom.stage2.clips import cut_clip
from readtheroom.stage2.context import ClipContext, clip_window
from readtheroom.stage2.reasoner import Reasoner, result_to_dict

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


def load_keypoints(
    recording: str | os.PathLike[str], keypoints: str | os.PathLike[str] | None
) -> pd.DataFrame:
    """``--keypoints`` if given, else ``keypoints.parquet`` beside the recording, else
    perception's ``extract_keypoints``."""
    if keypoints is not None:
        return read_keypoints(keypoints)
    beside = Path(recording).with_name("keypoints.parquet")
    if beside.is_file():
        return read_keypoints(beside)
    try:
        from readtheroom.perception import extract_keypoints
    except ImportError as err:
        raise RecordingError(
            f"{recording}: no keypoints given and perception's extract_keypoints is unavailable; pass --keypoints"
        ) from err
    result: pd.DataFrame = extract_keypoints(recording)
    return result


def default_green_t_s(event: PreambleEvent, kp_times: Iterable[float]) -> tuple[float, ...]:
    """Offline, the frames the detector flagged are those of the preamble window that
    fired (events carry no per-frame scores); a proxemic event flags none."""
    if event.kind is not TriggerKind.GAZE:
        return ()
    return tuple(t for t in kp_times if event.t_start_s - 1e-6 <= t <= event.t_end_s + 1e-6)


@dataclass
class BatchSummary:
    done: int = 0
    skipped: int = 0
    failed: list[tuple[str, str]] = field(default_factory=list)
    actions: dict[str, int] = field(default_factory=dict)
    statuses: dict[str, int] = field(default_factory=dict)  # answered / deferred / failed


async def reason_events(
    events: list[PreambleEvent],
    recording: str | os.PathLike[str],
    keypoints: pd.DataFrame,
    reasoner: Reasoner,
    out_dir: str | os.PathLike[str],
    *,
    blur_bystanders: bool = False,
    open_recording: Callable[[str], Any] | None = None,
) -> BatchSummary:
    out = Path(out_dir)
    calls_path = out / "calls.jsonl"
    rows: list[dict[str, Any]] = read_jsonl(calls_path) if calls_path.is_file() else []
    seen = {str(r["event"]["event_id"]) for r in rows}
    summary = BatchSummary()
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
                start, end = clip_window(event)
                frames = [f for f in rec.frames(start_s=start, end_s=end) if f.t_s < end]
                window = keypoints[(keypoints["t_s"] >= start - 1e-6) & (keypoints["t_s"] < end)]
                focal = window[window["track_id"] == event.track_id]
                others = window[window["track_id"] != event.track_id]
                green = default_green_t_s(event, focal["t_s"].tolist())
                clip = cut_clip(
                    frames,
                    event,
                    focal,
                    out / "clips" / f"{event.event_id}.mp4",
                    fps=fps,
                    green_t_s=green,
                    others=others,
                    blur_bystanders=blur_bystanders,
                )
                ctx = ClipContext(event, focal.reset_index(drop=True), fps, green, start, end)
                result = await reasoner.reason(clip, ctx)
            except ConfigError:
                raise  # a bad key or model name fails every event alike: stop at the first
            except ReadTheRoomError as err:
                log.error("event %s: %s", event.event_id, err)
                summary.failed.append((event.event_id, str(err)))
                continue
            row = {"event": event.to_dict(), "clip": clip.path, "clip_sha256": clip.media_sha256}
            row.update(result_to_dict(result))
            rows.append(row)
            write_jsonl(calls_path, rows)  # after every event: an interrupted run resumes
            summary.done += 1
            summary.actions[result.action.value] = summary.actions.get(result.action.value, 0) + 1
            summary.statuses[result.status.value] = summary.statuses.get(result.status.value, 0) + 1
    if not calls_path.exists():
        write_jsonl(calls_path, rows)
    return summary
