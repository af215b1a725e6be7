"""The batch reference the streaming engine is checked against: Stage I over a whole
keypoints table, then one clip job per admitted event (``stage2.job``), decided by the
same :class:`DecisionLayer`. Only the tests use it (it was ``engine/offline.run_batch``).
It replays Stage I events only: gates that also call on plain clips need the per-frame
tick of the streaming engine."""

from __future__ import annotations

import asyncio
from pathlib import Path
from typing import Any

import pandas as pd

from readtheroom.decisions.layer import DecisionLayer, load_decision_model
from readtheroom.engine.config import EngineConfig
from readtheroom.engine.engine import CallRecord, build_reasoner, decide_outcome, load_detector
from readtheroom.errors import ConfigError, ReadTheRoomError
from readtheroom.stage2.job import ClipJob, JobResult, reason_job


def run_batch(
    recording: str | Path,
    keypoints: pd.DataFrame,
    config: EngineConfig,
    out_dir: Path,
    *,
    detector: Any = None,
    reasoner: Any = None,
) -> list[CallRecord]:
    """Every Stage II call of one recording, in event order."""
    from readtheroom.recordings import open_recording
    from readtheroom.stage1 import detect_events, score_frames

    det = detector if detector is not None else load_detector(config.model_path)
    rsn = reasoner if reasoner is not None else build_reasoner(config)
    layer = DecisionLayer(
        config.policy,
        config.gate,
        load_decision_model(config.decision_model_path),
        recording=config.recording,
    )
    if layer.ticks:
        raise ConfigError(f"gate {config.gate!r} calls on plain 2 s clips; stream it")
    events = [
        e
        for e in detect_events(keypoints, det, config.trigger, recording=config.recording)
        if layer.admit(e)
    ]
    scores = score_frames(keypoints, det, config.trigger)
    calls: list[CallRecord] = []
    with open_recording(recording) as rec:
        for event in events:
            job = ClipJob.for_event(
                event, rec.fps, pad_s=config.pad_s, proxemic_s=config.proxemic_s
            )
            flagged = job.flagged_from_table(scores, config.trigger.threshold)
            frames = list(rec.frames(start_s=job.start_s, end_s=job.end_s))
            out_dir.mkdir(parents=True, exist_ok=True)
            try:
                clip = job.cut(
                    frames,
                    keypoints,
                    out_dir / f"{event.event_id}.mp4",
                    flagged,
                    blur_bystanders=config.blur_bystanders,
                    preset=config.clip_preset,
                )
            except ReadTheRoomError as err:
                answer = JobResult(None, None, str(err), 0.0)
            else:
                answer = asyncio.run(reason_job(rsn, clip, job.context(keypoints, flagged)))
            calls.append(decide_outcome(layer, event, job.end_s, answer))
    return calls
