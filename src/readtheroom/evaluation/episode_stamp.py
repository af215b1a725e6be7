"""The resume stamp of a task over one dataset episode (``eval stage1``, ``eval
policies``): what decides its result, so a rerun skips the episodes it already has."""

from __future__ import annotations

from dataclasses import asdict
from typing import Any

from readtheroom.executors.resume import file_identity, stamp
from readtheroom.formats.manifest import Dataset, EpisodeEntry
from readtheroom.stage1.config import GateConfig


def episode_stamp(
    dataset: Dataset,
    episode: EpisodeEntry,
    detector_id: str,
    config: GateConfig,
    **settings: Any,
) -> str:
    """The hash of the version, the detector, the gate's config, the episode's entry
    and files (keypoints, annotations), and the task's own ``settings``."""
    from readtheroom import __version__

    return stamp(
        {
            "version": __version__,
            "detector": detector_id,
            "config": asdict(config),
            "episode": asdict(episode),
            "keypoints": file_identity(dataset.path(episode, "keypoints")),
            "annotations": file_identity(dataset.path(episode, "annotations")),
            **settings,
        }
    )
