"""The gaze-shift training set from a dataset's annotations and keypoints.

Positives are the annotated 2 s intervals whose preamble is ``gaze-shift``; negatives
are the 2 s just before each positive (the paper's balancing rule), and, optionally,
``extra_negatives`` more random intervals without a preamble per positive (the same
person's resting, busy or already-facing moments; ``rows.source`` says which rule
picked each window: ``preamble``, ``before`` or ``extra``). The window
of an interval is the one ending at its ``t_end_s`` on the detector's grid. Intervals
whose window is invalid (the person was not tracked, or too much is missing) are left
out and counted.
"""

from __future__ import annotations

import logging
import os
from collections.abc import Collection
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from readtheroom.errors import StageOneError
from readtheroom.formats.annotations import merged_view, read_annotations
from readtheroom.formats.keypoints import HEAD_POSE_COLUMNS, read_keypoints
from readtheroom.formats.manifest import Dataset, EpisodeEntry, read_dataset
from readtheroom.stage1.config import GateConfig
from readtheroom.stage1.features import F64, N_FEATURES
from readtheroom.stage1.windows import TrackWindows, track_windows, window_at

log = logging.getLogger(__name__)

GAZE = "gaze-shift"


@dataclass(frozen=True)
class TrainingSet:
    X: F64  # (n, 21)
    y: np.ndarray  # (n,) 1 = gaze-shift preamble
    day: np.ndarray  # (n,) deployment day of each window
    rows: pd.DataFrame  # episode_id, person_id, t_start_s, t_end_s, label, day
    skipped: int = 0
    counts: dict[str, int] = field(default_factory=dict)

    def __len__(self) -> int:
        return len(self.y)

    @classmethod
    def concat(cls, parts: Collection[TrainingSet]) -> TrainingSet:
        """Windows of several datasets in one set (rows keep their episode ids)."""
        items = list(parts)
        return cls(
            X=np.vstack([p.X for p in items]),
            y=np.concatenate([p.y for p in items]),
            day=np.concatenate([p.day for p in items]),
            rows=pd.concat([p.rows for p in items], ignore_index=True),
            skipped=sum(p.skipped for p in items),
        )

    def select(self, days: Collection[int], extra: bool = True) -> TrainingSet:
        """The windows of ``days``; ``extra=False`` keeps only the paper's pairs."""
        m = np.isin(self.day, list(days))
        if not extra:
            m &= (self.rows["source"] != "extra").to_numpy()
        return TrainingSet(self.X[m], self.y[m], self.day[m], self.rows[m].reset_index(drop=True))


def load_annotations(dataset: Dataset, episodes: Collection[EpisodeEntry]) -> pd.DataFrame:
    """Merged annotation rows of ``episodes`` (one file per episode, or one shared file)."""
    known = {e.episode_id for e in dataset.episodes}
    frames: dict[Path, pd.DataFrame] = {}
    for e in episodes:
        path = dataset.path(e, "annotations")
        if path not in frames:
            frames[path] = merged_view(
                read_annotations(path, known, known_people=dataset.known_people())
            )
    if not frames:
        return pd.DataFrame(columns=["episode_id", "person_id", "t_start_s", "t_end_s"])
    ann = pd.concat(frames.values(), ignore_index=True)
    wanted = {e.episode_id for e in episodes}
    return ann[ann["episode_id"].isin(wanted)].reset_index(drop=True)


def episode_windows(
    dataset: Dataset, episode: EpisodeEntry, config: GateConfig
) -> dict[int, TrackWindows]:
    path = dataset.path(episode, "keypoints")
    df = read_keypoints(path)
    return {tw.track_id: tw for tw in track_windows(df, config, str(path))}


def head_pose_rows(dataset: Dataset, episodes: Collection[EpisodeEntry]) -> tuple[int, int]:
    """``(rows with a head pose, rows)`` over the keypoints files of ``episodes``: whether
    a detector trained on them saw the head-pose stream (perception.head_pose). Reads one
    column, not the tables."""
    import pyarrow.parquet as pq

    col = HEAD_POSE_COLUMNS[0]
    with_pose = total = 0
    for e in episodes:
        if "keypoints" not in e.files:
            continue
        path = dataset.path(e, "keypoints")
        total += pq.read_metadata(path).num_rows
        if col in pq.read_schema(path).names:
            yaw = pq.read_table(path, columns=[col]).column(0).to_numpy(zero_copy_only=False)
            with_pose += int(np.count_nonzero(~np.isnan(yaw.astype(np.float64))))
    return with_pose, total


def body_rates(dataset: Dataset, episodes: Collection[EpisodeEntry]) -> list[float]:
    """The whole-body rates, Hz, the keypoints files of ``episodes`` record
    (``body_fps``, perception.extract; 0: every frame), distinct and sorted; files made
    by no pose (the simulator's) record none. Reads the files' metadata, not the rows."""
    from readtheroom.formats.keypoints import read_keypoints_metadata

    rates = set()
    for e in episodes:
        if "keypoints" in e.files:
            rate = read_keypoints_metadata(dataset.path(e, "keypoints")).get("body_fps")
            if isinstance(rate, (int, float)):
                rates.add(float(rate))
    return sorted(rates)


def build_training_set(
    dataset: Dataset | str | os.PathLike[str],
    config: GateConfig | None = None,
    days: Collection[int] | None = None,
    extra_negatives: int = 0,
    seed: int = 0,
) -> TrainingSet:
    """Windows and labels for the episodes of ``days`` (default: every episode)."""
    ds = dataset if isinstance(dataset, Dataset) else read_dataset(dataset)
    cfg = config or GateConfig()
    episodes = [e for e in ds.episodes if days is None or e.day in set(days)]
    ann = load_annotations(ds, episodes)
    rng = np.random.default_rng(seed)
    xs: list[F64] = []
    labels: list[int] = []
    meta: list[tuple[str, int, float, float, int, int, str]] = []
    skipped = 0
    by_episode = {eid: g for eid, g in ann.groupby("episode_id", sort=False)}
    for e in episodes:
        rows = by_episode.get(e.episode_id)
        if rows is None or not (rows["preamble"] == GAZE).any():
            continue
        tracks = episode_windows(ds, e, cfg)
        for pid, g in rows.groupby("person_id", sort=True):
            g = g.sort_values("t_start_s")
            pos = g[g["preamble"] == GAZE]
            gaze_starts = set(np.round(pos["t_start_s"].to_numpy(), 3))
            picks: list[tuple[float, float, int, str]] = []
            for a, b in zip(pos["t_start_s"], pos["t_end_s"], strict=True):
                picks.append((float(a), float(b), 1, "preamble"))
                before = round(float(a) - cfg.window_s, 3)
                if before >= 0.0 and before not in gaze_starts:
                    picks.append((before, float(a), 0, "before"))
            if extra_negatives:
                quiet = g[(g["preamble"] == "none") & (g["t_start_s"] >= 0.0)]
                taken = {round(p[0], 3) for p in picks}
                quiet = quiet[~quiet["t_start_s"].round(3).isin(taken)]
                n = min(len(quiet), extra_negatives * len(pos))
                for i in rng.choice(len(quiet), size=n, replace=False):
                    r = quiet.iloc[int(i)]
                    picks.append((float(r["t_start_s"]), float(r["t_end_s"]), 0, "extra"))
            tw = tracks.get(int(str(pid)))
            lost: set[float] = set()  # preambles without a valid window
            for a, b, label, source in picks:
                row = None if tw is None else window_at(tw, b, cfg.fps)
                # the balancing rule pairs each negative with its positive: none alone
                orphan = source == "before" and round(b, 3) in lost
                if tw is None or row is None or np.isnan(tw.X[row]).all() or orphan:
                    skipped += 1
                    if source == "preamble":
                        lost.add(round(a, 3))
                    continue
                xs.append(tw.X[row])
                labels.append(label)
                meta.append((e.episode_id, int(str(pid)), a, b, label, e.day, source))
    if skipped:
        log.info("training set: %d annotated interval(s) had no valid window, left out", skipped)
    x = np.vstack(xs) if xs else np.zeros((0, N_FEATURES))
    y = np.asarray(labels, dtype=np.int64)
    if len(np.unique(y)) < 2:
        raise StageOneError(
            f"{ds.root}: the annotations of the selected days give {len(y)} usable window(s) "
            "without both gaze-shift preambles and negatives; check the days and the "
            "annotations' preamble column"
        )
    table = pd.DataFrame(
        meta,
        columns=["episode_id", "person_id", "t_start_s", "t_end_s", "label", "day", "source"],
    )
    return TrainingSet(
        X=x,
        y=y,
        day=table["day"].to_numpy(dtype=np.int64),
        rows=table,
        skipped=skipped,
        counts={"positives": int(y.sum()), "negatives": int((y == 0).sum())},
    )
