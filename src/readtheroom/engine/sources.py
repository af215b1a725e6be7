"""What ``readtheroom run`` was pointed at: one recording, a folder of them, or a dataset."""

from __future__ import annotations

import dataclasses
from pathlib import Path

from readtheroom.engine.config import EngineConfig
from readtheroom.errors import RecordingError
from readtheroom.formats.manifest import MANIFEST, read_dataset
from readtheroom.recordings import is_recording, recording_name


def plan_items(
    target: Path,
    config: EngineConfig,
    *,
    split: str | None = "test",
    use_dataset_keypoints: bool = True,
) -> list[tuple[str, Path, EngineConfig]]:
    """``(name, recording, config)`` per recording under ``target``."""
    if (target / MANIFEST).is_file():
        ds = read_dataset(target)
        episodes = ds.split(split) if split else ds.episodes
        items = []
        for ep in episodes:
            cfg = config
            if use_dataset_keypoints and "keypoints" in ep.files:
                cfg = dataclasses.replace(config, keypoints_path=ds.path(ep, "keypoints"))
            items.append((ep.episode_id, ds.path(ep, "bag"), cfg))
        return items
    if is_recording(target):
        return [(recording_name(target), target, config)]
    if target.is_dir():
        found = sorted(p for p in target.iterdir() if is_recording(p))
        if found:
            return [(recording_name(p), p, config) for p in found]
    raise RecordingError(
        f"{target}: not a recording, a folder of recordings or a dataset (no {MANIFEST}); "
        "point `run` at a bag folder, a video file, or a folder holding them"
    )
