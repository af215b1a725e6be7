"""The batch path: Stage I over a whole keypoints table, then Stage II per event.

It gives the same decisions as the streaming engine on the same recording (the test
suite checks it); evaluation uses it where frame-by-frame streaming adds nothing. It
replays Stage I events only: gates that also call on plain clips (``voi``, ``both``) need
the per-frame tick of the streaming engine.
"""

from __future__ import annotations

import asyncio
import time
from pathlib import Path
from typing import Any

import pandas as pd

from readtheroom.decisions.layer import DecisionLayer, load_decision_model
from readtheroom.engine.config import EngineConfig
from readtheroom.engine.engine import (
    Answer,
    Outcome,
    build_reasoner,
    decide_outcome,
    load_detector,
)
from readtheroom.errors import ConfigError, ReadTheRoomError


def run_batch(
    recording: str | Path,
    keypoints: pd.DataFrame,
    config: EngineConfig,
    out_dir: Path,
    *,
    detector: Any = None,
    reasoner: Any = None,
) -> list[Outcome]:
    """Every Stage II outcome of one recording, in event order."""
    from readtheroom.recordings import open_recording
    from readtheroom.stage1 import detect_events, score_frames
    from readtheroom.stage2 import ClipContext, clip_window, cut_clip
    from readtheroom.stage2.context import in_clip

    det = detector if detector is not None else load_detector(config.model_path)
    rsn = reasoner if reasoner is not None else build_reasoner(config)
    layer = DecisionLayer(
        config.policy,
        config.gate_kind,
        load_decision_model(config.decision_model_path),
        recording=config.recording,
    )
    if layer.ticks:
        raise ConfigError(
            f"gate {config.gate_kind!r} calls on plain 2 s clips, which the batch path "
            "does not replay; use the streaming engine (readtheroom run) for it"
        )
    events = [
        e
        for e in detect_events(keypoints, det, config.gate, recording=config.recording)
        if layer.admit(e)
    ]
    scores = score_frames(keypoints, det, config.gate)
    flagged = scores[scores["p_gaze"] >= config.gate.threshold]
    outcomes: list[Outcome] = []
    with open_recording(recording) as rec:
        fps = rec.fps
        for event in events:
            start_s, end_s = clip_window(event, pad_s=config.pad_s, proxemic_s=config.proxemic_s)
            in_window = keypoints[in_clip(keypoints["t_s"], start_s, end_s, fps)]
            others = in_window[in_window["track_id"] != event.track_id].reset_index(drop=True)
            green = tuple(
                float(t)
                for t in flagged.loc[
                    (flagged["track_id"] == event.track_id)
                    & in_clip(flagged["t_s"], start_s, end_s, fps),
                    "t_s",
                ]
            )
            ctx = ClipContext.for_event(
                event, keypoints, fps, green, pad_s=config.pad_s, proxemic_s=config.proxemic_s
            )
            frames = list(rec.frames(start_s=start_s, end_s=end_s))
            out_dir.mkdir(parents=True, exist_ok=True)
            t0 = time.perf_counter()
            clip = None
            try:
                clip = cut_clip(
                    frames,
                    event,
                    ctx.focal_track,
                    out_dir / f"{event.event_id}.mp4",
                    fps=fps,
                    green_t_s=green,
                    others=others,
                    blur_bystanders=config.blur_bystanders,
                    preset=config.clip_preset,
                )
                result = asyncio.run(rsn.reason(clip, ctx))
                answer = Answer(clip, result, None, time.perf_counter() - t0)
            except ReadTheRoomError as err:
                answer = Answer(clip, None, str(err), time.perf_counter() - t0)
            outcomes.append(decide_outcome(layer, event, end_s, answer))
    return outcomes
