"""What an export draws for one episode of a run, read through the run directory's reader.

A run directory holds the events, the Stage II calls and the decisions, but not the
frames nor the per-frame keypoints. They come from the recording the run was made on: a
dataset run names its dataset in ``run.json``, whose manifest gives each episode's bag
and keypoints Parquet. Without it (a single-recording run, or a dataset moved away) the
frames are the clips' own, placed at the clip windows' recording times, and the people
come only from a ``--keypoints`` file if one is given. The gaze probability per frame
needs the detector: ``--model``, by default the one ``run.json`` names (dataset runs).
"""

from __future__ import annotations

import logging
import os
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import pandas as pd

from readtheroom.errors import ExportError, ReadTheRoomError
from readtheroom.evaluation.rundir import RunDir, RunItem, load_run
from readtheroom.records import ImageArray

log = logging.getLogger(__name__)

JPEG_QUALITY = 85


@dataclass(frozen=True, slots=True)
class ImageFrame:
    """One camera frame, JPEG-encoded, at ``t_s`` seconds of recording time."""

    t_s: float
    jpeg: bytes
    width_px: int
    height_px: int


@dataclass(frozen=True)
class EpisodeView:
    """One episode of a run on the recording's clock.

    ``people`` holds keypoints rows (docs/formats.md) plus ``p_gaze`` (NaN when no
    detector was given); ``events``, ``calls`` and ``decisions`` are the run's rows.
    ``frames_source`` says where :meth:`frames` reads: ``recording``, ``clips`` or ``none``.
    """

    episode: str
    events: tuple[dict[str, Any], ...]
    calls: tuple[dict[str, Any], ...]
    decisions: tuple[dict[str, Any], ...]
    people: pd.DataFrame
    frames_source: str
    _frames: Callable[[], Iterator[ImageFrame]] = field(repr=False)

    def frames(self) -> Iterator[ImageFrame]:
        return self._frames()

    @property
    def track_ids(self) -> list[int]:
        ids = {int(t) for t in self.people["track_id"]} if len(self.people) else set()
        ids |= {int(e["track_id"]) for e in self.events if "track_id" in e}
        ids |= {int(d["track_id"]) for d in self.decisions if "track_id" in d}
        return sorted(ids)


def encode_jpeg(rgb: ImageArray, quality: int = JPEG_QUALITY) -> bytes:
    ok, buf = cv2.imencode(
        ".jpg", cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR), [cv2.IMWRITE_JPEG_QUALITY, quality]
    )
    if not ok:
        raise ExportError(f"could not JPEG-encode a {rgb.shape} frame")
    return bytes(buf.tobytes())


def choose_episode(run: RunDir, episode: str | None) -> str:
    if episode is not None:
        if episode not in run.episodes:
            raise ExportError(
                f"{run.root}: no episode {episode!r} in this run; "
                f"choose one of: {', '.join(run.episodes)}"
            )
        return episode
    if len(run.episodes) == 1:
        return run.episodes[0]
    raise ExportError(
        f"{run.root}: the run holds {len(run.episodes)} episodes; pass --episode, "
        f"one of: {', '.join(run.episodes)}"
    )


def _dataset_files(run: RunDir, episode: str) -> tuple[Path | None, Path | None]:
    """The episode's (bag, keypoints) from the dataset named in run.json, where present."""
    root = run.dataset_path
    if root is None or not episode:
        return None, None
    from readtheroom.formats import read_dataset

    try:
        ds = read_dataset(root)
        entry = ds.episode(episode)
    except ReadTheRoomError as err:
        log.warning("%s: dataset not usable (%s); exporting without it", root, err)
        return None, None
    bag = ds.path(entry, "bag") if "bag" in entry.files else None
    kp = ds.path(entry, "keypoints") if "keypoints" in entry.files else None
    return (bag if bag and bag.exists() else None), (kp if kp and kp.is_file() else None)


def _people(keypoints: Path | None, model: Path | None) -> pd.DataFrame:
    from readtheroom.formats import read_keypoints
    from readtheroom.formats.keypoints import empty_table

    if keypoints is None:
        df = empty_table()
        df["p_gaze"] = pd.Series(dtype="float64")
        return df
    df = read_keypoints(keypoints)
    if model is None or not len(df):
        df["p_gaze"] = np.nan
        return df
    from readtheroom.evaluation.timeline import with_gaze_probability
    from readtheroom.stage1.detector import GazeShiftDetector

    return with_gaze_probability(df, GazeShiftDetector.load(model))


def _recording_frames(path: Path) -> Callable[[], Iterator[ImageFrame]]:
    def frames() -> Iterator[ImageFrame]:
        from readtheroom.recordings import open_recording

        with open_recording(path) as rec:
            for f in rec.frames():
                yield ImageFrame(f.t_s, encode_jpeg(f.rgb), f.width_px, f.height_px)

    return frames


def _clip_frames(run: RunDir, items: list[RunItem]) -> Callable[[], Iterator[ImageFrame]]:
    """Frames of the episode's clips in time order; where clips overlap, the earlier
    clip's frames are kept. A clip starts at its window's start (not before 0 s)."""
    with_clip = sorted((it for it in items if it.clip), key=lambda it: it.clip_window_s()[0])

    def frames() -> Iterator[ImageFrame]:
        import av

        last = -float("inf")
        for it in with_clip:
            assert it.clip is not None
            path = run.root / it.clip
            t0 = max(0.0, it.clip_window_s()[0])
            try:
                with av.open(str(path)) as container:
                    for vf in container.decode(video=0):
                        t = t0 + float(vf.time or 0.0)
                        if t <= last:
                            continue
                        rgb = np.asarray(vf.to_ndarray(format="rgb24"), dtype=np.uint8)
                        yield ImageFrame(t, encode_jpeg(rgb), rgb.shape[1], rgb.shape[0])
                        last = t
            except (av.error.FFmpegError, OSError) as err:
                log.warning("%s: clip not readable (%s); skipped", path, err)

    return frames


def episode_view(
    run_dir: str | os.PathLike[str],
    episode: str | None = None,
    *,
    recording: str | os.PathLike[str] | None = None,
    keypoints: str | os.PathLike[str] | None = None,
    model: str | os.PathLike[str] | None = None,
) -> EpisodeView:
    """The episode's rows, people and frames; ``recording`` / ``keypoints`` override what
    the run's dataset names; ``model`` (a .skops detector; default: run.json's) adds the gaze probability."""
    run = load_run(run_dir)
    ep = choose_episode(run, episode)
    items = [it for it in run.items if it.episode == ep]
    bag, kp = _dataset_files(run, ep)
    bag = Path(recording) if recording is not None else bag
    if model is None and run.meta.get("model") and Path(str(run.meta["model"])).is_file():
        model = str(run.meta["model"])  # the detector `readtheroom run` used
    kp = Path(keypoints) if keypoints is not None else kp
    if bag is not None:
        source, frames = "recording", _recording_frames(bag)
    elif any(it.clip for it in items):
        source, frames = "clips", _clip_frames(run, items)
    else:
        source, frames = "none", lambda: iter(())
    return EpisodeView(
        episode=ep,
        events=tuple(it.event for it in items),
        calls=tuple(it.call for it in items if it.call is not None),
        decisions=tuple(run.decisions.get(ep, [])),
        people=_people(kp, Path(model) if model is not None else None),
        frames_source=source,
        _frames=frames,
    )
