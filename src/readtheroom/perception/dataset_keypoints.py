"""Keypoints for every episode of a dataset that has none (``readtheroom keypoints DATASET``).

Each episode's keypoints go beside its recording (``<stem>.keypoints.parquet``, see
:func:`readtheroom.formats.discover.keypoints_path`) and the manifest is rewritten after
each one, so an interrupted pass keeps what it finished and a rerun does only the rest.
"""

from __future__ import annotations

import dataclasses
import logging
import os
from dataclasses import dataclass
from typing import Any

from readtheroom.formats import read_dataset, write_keypoints
from readtheroom.formats.discover import keypoints_path

from .extract import extract_keypoints
from .head_pose import estimator_identity

log = logging.getLogger(__name__)


@dataclass(frozen=True, slots=True)
class EpisodeKeypoints:
    episode_id: str
    path: str  # relative to the dataset folder
    rows: int  # 0 and ``kept`` when the file was there already
    tracks: int
    kept: bool = False
    # a kept file's body rate, Hz, when not the one asked for (None: the same, or unsaid)
    kept_body_fps: float | None = None


def dataset_keypoints(
    root: str | os.PathLike[str],
    backend: str,
    *,
    force: bool = False,
    progress: bool = False,
    **options: Any,
) -> list[EpisodeKeypoints]:
    """Run ``backend`` over each episode's recording that has no keypoints yet (every one
    with ``force``) and record the files in ``dataset.json`` (``options`` go to
    :func:`extract_keypoints`, ``head_pose`` among them)."""
    dataset = read_dataset(root)
    done: list[EpisodeKeypoints] = []
    for i, episode in enumerate(dataset.episodes):
        if "keypoints" in episode.files and not force:
            other = _other_body_rate(dataset.path(episode, "keypoints"), options)
            done.append(
                EpisodeKeypoints(episode.episode_id, episode.files["keypoints"], 0, 0, True, other)
            )
            continue
        rel = keypoints_path(episode.files["bag"]) if "bag" in episode.files else None
        if rel is None:
            dataset.path(episode, "bag")  # raises, naming the episode
            continue
        df = extract_keypoints(dataset.path(episode, "bag"), backend, progress=progress, **options)
        meta = {k: df.attrs.get(k) for k in ("fps", "width_px", "height_px")}
        head_pose = estimator_identity(options.get("head_pose"))
        write_keypoints(
            dataset.root / rel, df, metadata={**meta, "source": backend, "head_pose": head_pose}
        )
        episodes = list(dataset.episodes)
        episodes[i] = dataclasses.replace(episode, files={**episode.files, "keypoints": rel})
        dataset = dataclasses.replace(dataset, episodes=tuple(episodes))
        dataset.write()
        tracks = int(df["track_id"].nunique()) if len(df) else 0
        log.info("%s: %d rows, %d track(s)", rel, len(df), tracks)
        done.append(EpisodeKeypoints(episode.episode_id, rel, len(df), tracks))
    return done


def _other_body_rate(path: Any, options: dict[str, Any]) -> float | None:
    """The body rate a kept keypoints file records when it is not ``options``' (None:
    the same, or a file that does not say: the simulator's, or one from before)."""
    from readtheroom.formats.keypoints import read_keypoints_metadata

    asked = options.get("body_fps")
    made = read_keypoints_metadata(path).get("body_fps") if path.is_file() else None
    if asked is None or not isinstance(made, (int, float)) or float(made) == asked:
        return None
    return float(made)
