"""The annotate page over a dataset folder (``readtheroom review --annotate DATASET``).

Each episode with a recording is offered for annotation under its ``episode_id``; its
people are the tracks of its keypoints file, whose boxes the page draws on the video.
Labels go to the page's store (``DATASET/.readtheroom/labels.sqlite``) and, after every
change, to ``DATASET/annotations.csv`` (written atomically, validated as ``train`` reads
it), which the manifest then names as each offered episode's ``annotations`` file. At
start-up the store is reloaded from that CSV, so the CSV stays the one source of truth
(edit it by hand, or import ELAN files into it, and the page shows the change).

Episodes whose manifest names another annotations file are left alone (not offered).
Recordings a browser cannot play (bags, avi, mp4v...) are converted once into
``DATASET/.readtheroom/annotate/`` (see :mod:`.media`).
"""

from __future__ import annotations

import dataclasses
import logging
import threading
from functools import cached_property
from pathlib import Path
from typing import Any

from readtheroom.errors import EvaluationError
from readtheroom.evaluation.review.boxes import read_boxes
from readtheroom.evaluation.verdicts import VerdictStore
from readtheroom.formats.annotations import read_annotations, write_annotations
from readtheroom.formats.discover import ANNOTATIONS_CSV, WORK_DIR
from readtheroom.formats.manifest import MANIFEST, Dataset, EpisodeEntry, read_dataset

log = logging.getLogger(__name__)

LABELS_DB = "labels.sqlite"


def is_dataset_folder(path: str | Path) -> bool:
    return Path(path).is_dir() and (Path(path) / MANIFEST).is_file()


class DatasetAnnotation:
    """The recordings, tracks and label file of one dataset, for the review server."""

    def __init__(self, root: str | Path) -> None:
        self.dataset: Dataset = read_dataset(root)
        self.root = self.dataset.root.resolve()
        work = self.root / WORK_DIR
        work.mkdir(exist_ok=True)
        self.store = VerdictStore(work / LABELS_DB)
        # the server's threads save one at a time: each save reads the store after every
        # change that came before it, so the last CSV written holds them all
        self._saving = threading.Lock()
        self.episodes: tuple[EpisodeEntry, ...] = tuple(
            e
            for e in self.dataset.episodes
            if "bag" in e.files and e.files.get("annotations", ANNOTATIONS_CSV) == ANNOTATIONS_CSV
        )
        self.elsewhere = tuple(
            e for e in self.dataset.episodes if e not in self.episodes and "bag" in e.files
        )
        if not self.episodes:
            raise EvaluationError(
                f"{self.root / MANIFEST}: no episode to annotate (each needs a 'bag' file and no "
                f"annotations file other than {ANNOTATIONS_CSV})"
            )
        self._reload_store()
        self.media: list[tuple[str, Path]] = [
            (e.episode_id, self._browser_video(e)) for e in self.episodes
        ]

    @property
    def csv_path(self) -> Path:
        return self.root / ANNOTATIONS_CSV

    def without_keypoints(self) -> list[str]:
        return [e.episode_id for e in self.episodes if "keypoints" not in e.files]

    def _reload_store(self) -> None:
        """The store's labels become the CSV's rows (the CSV is the source of truth)."""
        self.store.clear_labels()
        if not self.csv_path.is_file():
            return
        df = read_annotations(self.csv_path, {e.episode_id for e in self.dataset.episodes})
        for row in df.to_dict("records"):
            self.store.put_label(
                {str(k): v for k, v in row.items()} | {"recording": row["episode_id"]}
            )

    def _browser_video(self, episode: EpisodeEntry) -> Path:
        from readtheroom.evaluation.review.media import is_h264_mp4, to_browser_video

        src = self.dataset.path(episode, "bag")
        if src.is_file() and is_h264_mp4(src):
            return src.resolve()
        out = self.root / WORK_DIR / "annotate" / f"{episode.episode_id}.mp4"
        return to_browser_video(src, out).resolve()

    # -- what the page asks -------------------------------------------------------------
    def recordings(self) -> list[dict[str, Any]]:
        out = []
        for i, e in enumerate(self.episodes):
            tracks = self._tracks.get(e.episode_id)
            out.append(
                {
                    "name": e.episode_id,
                    "url": f"/media/{i}",
                    "source": "dataset",
                    "people": sorted({int(t) for t in tracks["track_id"]}) if tracks else [],
                    "keypoints": tracks is not None,
                    "hint": None
                    if tracks is not None
                    else f"no keypoints yet: run `readtheroom keypoints {self.root}` "
                    "to see each person's box and pick them by track",
                }
            )
        return out

    def duration_s(self, name: str) -> float | None:
        for e in self.episodes:
            if e.episode_id == name:
                return e.duration_s or None
        return None

    def tracks(self, name: str) -> dict[str, Any]:
        """The boxes of ``name``'s keypoints, column by column (pixels of ``width_px``)."""
        return self._tracks.get(name) or {"track_id": []}

    @cached_property
    def _tracks(self) -> dict[str, dict[str, Any] | None]:
        return {e.episode_id: self._read_tracks(e) for e in self.episodes}

    def _read_tracks(self, e: EpisodeEntry) -> dict[str, Any] | None:
        if "keypoints" not in e.files:
            return None
        path, recording = self.dataset.path(e, "keypoints"), self.dataset.path(e, "bag")
        return read_boxes(path, recording, f"episode {e.episode_id}")

    # -- after every change --------------------------------------------------------------
    def save(self) -> None:
        """Write the labels to ``annotations.csv`` (atomically) and name it in the manifest."""
        with self._saving:
            self._save()

    def _save(self) -> None:
        df = self.store.labels()  # its episode_id column holds the recording's name
        write_annotations(self.csv_path, df)
        episodes = tuple(
            dataclasses.replace(e, files={**e.files, "annotations": ANNOTATIONS_CSV})
            if e in self.episodes and e.files.get("annotations") != ANNOTATIONS_CSV
            else e
            for e in self.dataset.episodes
        )
        if episodes != self.dataset.episodes:
            offered = {e.episode_id for e in self.episodes}
            self.dataset = dataclasses.replace(self.dataset, episodes=episodes)
            self.dataset.write()
            self.episodes = tuple(e for e in episodes if e.episode_id in offered)
        log.debug("wrote %s (%d rows)", self.csv_path, len(df))
