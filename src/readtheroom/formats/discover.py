"""A dataset manifest for a folder of one's own recordings (``readtheroom dataset init``).

The folder is searched for ROS 2 bags (sqlite3 or MCAP folders), ROS 1 ``.bag`` files and
videos. Each recording becomes one episode; its day comes from the folder it sits in when
every recording's path names one (``day3/``, ``day_3/``, ``2024-05-03/``), else from when
it was recorded (a bag's start time, a video's ``creation_time`` tag, else the file's
modification time; dates in UTC). Days are kept apart by the split: the last days are the
test days, as a deployment is evaluated on the days after the ones it learnt from.

Files that readtheroom writes beside a recording are picked up: ``<stem>.keypoints.parquet``
(what ``readtheroom keypoints DATASET`` writes; ``keypoints.parquet`` inside a bag's parent
folder, as the simulator lays it out) and ``annotations.csv`` at the root (what the annotate
page writes). Folders whose name starts with a dot are skipped (the page keeps its
browser copies and label store in ``.readtheroom/``).
"""

from __future__ import annotations

import logging
import math
import os
import re
from collections import Counter
from dataclasses import dataclass
from datetime import UTC, date, datetime
from pathlib import Path

from readtheroom.errors import FormatError, RecordingError
from readtheroom.formats.keypoints import KEYPOINTS_FILE
from readtheroom.formats.manifest import MANIFEST, Dataset, EpisodeEntry

log = logging.getLogger(__name__)

ANNOTATIONS_CSV = "annotations.csv"  # the annotate page's file, at the dataset root
KEYPOINTS_SUFFIX = ".keypoints.parquet"
WORK_DIR = ".readtheroom"  # the annotate page's browser copies and label store
_DAY_FOLDER = re.compile(r"^day[ _-]?(\d{1,4})$", re.IGNORECASE)
_DATE_FOLDER = re.compile(r"(\d{4})[-_]?(\d{2})[-_]?(\d{2})")
TEST_FRACTION = 0.25  # of the days, at least one when there are two or more


@dataclass(frozen=True, slots=True)
class FoundRecording:
    """One recording found under the dataset folder (``rel`` is relative to it)."""

    rel: str
    kind: str  # ros2 bag | ros1 bag | video
    duration_s: float
    fps: float
    has_depth: bool
    started_at: datetime | None
    started_from: str  # bag metadata | video creation time | file mtime
    folder_day: int | date | None  # a dayN or date folder on its path


@dataclass(frozen=True, slots=True)
class Skipped:
    rel: str
    reason: str


@dataclass(frozen=True)
class InitResult:
    """The manifest written and what the dataset still lacks."""

    dataset: Dataset
    found: tuple[FoundRecording, ...]
    skipped: tuple[Skipped, ...]
    days_from: str  # folder names | recording times

    def missing(self) -> list[str]:
        eps = self.dataset.episodes
        n = len(eps)
        lines = []
        for kind, what in (
            ("keypoints", "keypoints"),
            ("annotations", "annotations"),
        ):
            lacking = sum(kind not in e.files for e in eps)
            if lacking:
                lines.append(f"{what} ({lacking} of {n} episodes)")
        no_depth = sum(not f.has_depth for f in self.found)
        if no_depth:
            lines.append(f"depth ({no_depth} of {n}: no distance, so no proxemic trigger)")
        if not self.dataset.split("test"):
            lines.append("test days (one day only: put each day's recordings in a dayN/ folder)")
        return lines

    def next_command(self) -> str:
        root = self.dataset.root
        eps = self.dataset.episodes
        if any("keypoints" not in e.files for e in eps):
            return f"readtheroom keypoints {root} --pose mediapipe"
        if any("annotations" not in e.files for e in eps):
            return f"readtheroom review --annotate {root}"
        return f"readtheroom train {root} --out model.skops"

    def __str__(self) -> str:
        ds = self.dataset
        lines = [
            f"{ds.root / MANIFEST}: {len(ds.episodes)} episode(s) over "
            f"{len({e.day for e in ds.episodes})} day(s) (days from {self.days_from})"
        ]
        for split in ("train", "test"):
            eps = ds.split(split)
            days = sorted({e.day for e in eps})
            total = sum(e.duration_s for e in eps)
            lines.append(
                f"  {split:<5}  days {', '.join(map(str, days)) or '-'}: "
                f"{len(eps)} episode(s), {total:.1f} s"
            )
        lines.extend(f"  skipped {s.rel}: {s.reason}" for s in self.skipped)
        if missing := self.missing():
            lines.append("  missing: " + "; ".join(missing))
        lines.append(f"next: {self.next_command()}")
        return "\n".join(lines)


def find_recordings(root: Path) -> list[Path]:
    """Bags and videos under ``root`` (dot-folders skipped), in path order."""
    from readtheroom.recordings.reader import VIDEO_SUFFIXES

    found: list[Path] = []
    for here_s, dirs, files in os.walk(root):
        here = Path(here_s)
        if "metadata.yaml" in files or any(f.endswith((".db3", ".mcap")) for f in files):
            found.append(here)  # a ROS 2 bag folder: its files are one recording
            dirs.clear()
            continue
        dirs[:] = sorted(d for d in dirs if not d.startswith("."))
        found.extend(
            here / f
            for f in sorted(files)
            if Path(f).suffix.lower() in (*VIDEO_SUFFIXES, ".bag") and not f.startswith(".")
        )
    return sorted(found)


def folder_day(rel: str) -> int | date | None:
    """The day a folder on the path names: ``day3`` -> 3, ``2024-05-03`` -> that date."""
    for part in reversed(Path(rel).parts[:-1]):
        if m := _DAY_FOLDER.match(part):
            return int(m.group(1))
        if m := _DATE_FOLDER.fullmatch(part) or _DATE_FOLDER.match(part):
            try:
                return date(int(m.group(1)), int(m.group(2)), int(m.group(3)))
            except ValueError:
                continue
    return None


def _started_at(path: Path, kind: str) -> tuple[datetime | None, str]:
    if kind != "video":
        from rosbags.highlevel import AnyReader

        from readtheroom.recordings.typestore import pipeline_typestore

        try:
            with AnyReader([path], default_typestore=pipeline_typestore()) as reader:
                return datetime.fromtimestamp(reader.start_time / 1e9, UTC), "bag metadata"
        except Exception as err:  # rosbags raises several unrelated types here
            log.debug("%s: no start time from the bag (%s)", path, err)
    else:
        import av

        try:
            with av.open(str(path)) as container:
                tag = container.metadata.get("creation_time")
            if tag:
                stamp = datetime.fromisoformat(tag.replace("Z", "+00:00"))
                return (stamp if stamp.tzinfo else stamp.replace(tzinfo=UTC)), (
                    "video creation time"
                )
        except (av.FFmpegError, OSError, ValueError) as err:
            log.debug("%s: no creation time (%s)", path, err)
    return datetime.fromtimestamp(path.stat().st_mtime, UTC), "file mtime"


def describe(root: Path, path: Path) -> FoundRecording:
    """Open ``path`` and read what the manifest needs (raises RecordingError)."""
    from readtheroom.recordings import open_recording

    rel = path.relative_to(root).as_posix()
    kind = "ros1 bag" if path.suffix.lower() == ".bag" else "ros2 bag" if path.is_dir() else "video"
    with open_recording(path) as rec:
        info = rec.info()
    if not info.streams.get("rgb"):
        raise RecordingError(f"{path}: no camera stream; the pipeline needs an image topic")
    started, source = _started_at(path, kind)
    return FoundRecording(
        rel=rel,
        kind=kind,
        duration_s=round(float(info.duration_s), 3),
        fps=float(info.fps),
        has_depth=bool(info.streams.get("depth")),
        started_at=started,
        started_from=source,
        folder_day=folder_day(rel),
    )


def _days(found: list[FoundRecording]) -> tuple[list[int], str]:
    """Day numbers (1-based) of each recording, and where they came from."""
    marks = [f.folder_day for f in found]
    if all(isinstance(m, int) for m in marks):
        return [int(m) for m in marks if isinstance(m, int)], "folder names"
    folder_dates = [m for m in marks if isinstance(m, date)]
    if len(folder_dates) == len(marks):
        ranked = sorted(set(folder_dates))
        return [ranked.index(d) + 1 for d in folder_dates], "folder names"
    dates = [f.started_at.date() if f.started_at else date.min for f in found]
    order = sorted(set(dates))
    sources = ", ".join(sorted({f.started_from for f in found}))
    return [order.index(d) + 1 for d in dates], f"recording times: {sources}"


def pick_test_days(days: list[int]) -> set[int]:
    """The last quarter of the days (at least one) once there are two; none for one day."""
    distinct = sorted(set(days))
    if len(distinct) < 2:
        return set()
    n = max(1, math.floor(len(distinct) * TEST_FRACTION + 0.5))
    return set(distinct[-n:])


def _episode_id(rel: str, taken: set[str]) -> str:
    stem = rel.rsplit(".", 1)[0] if "." in Path(rel).name else rel
    base = re.sub(r"[^A-Za-z0-9_.-]+", "_", stem.replace("/", "_")).strip("_") or "recording"
    eid, k = base, 2
    while eid in taken:
        eid, k = f"{base}_{k}", k + 1
    taken.add(eid)
    return eid


def keypoints_path(rel: str) -> str:
    """Where ``readtheroom keypoints DATASET`` writes a recording's keypoints."""
    p = Path(rel)
    stem = p.name if not p.suffix or p.suffix.lower() in (".db3", ".mcap") else p.stem
    return (p.parent / f"{stem}{KEYPOINTS_SUFFIX}").as_posix()


def _sidecars(root: Path, rel: str) -> dict[str, str]:
    files: dict[str, str] = {}
    kp = keypoints_path(rel)
    nested = (Path(rel).parent / KEYPOINTS_FILE).as_posix()  # the simulator's layout
    for cand in (kp, nested):
        if (root / cand).is_file():
            files["keypoints"] = cand
            break
    if (root / ANNOTATIONS_CSV).is_file():
        files["annotations"] = ANNOTATIONS_CSV
    return files


def init_dataset(
    folder: str | os.PathLike[str], *, force: bool = False, test: set[int] | None = None
) -> InitResult:
    """Write ``FOLDER/dataset.json`` for the recordings under it and return what was found.

    Refuses to replace an existing manifest unless ``force``. ``test``: the test days
    (default :func:`pick_test_days`). Recordings that cannot be opened are skipped and listed.
    """
    root = Path(folder)
    if not root.is_dir():
        raise FormatError(f"{root}: not a folder; give the folder that holds your recordings")
    manifest = root / MANIFEST
    if manifest.exists() and not force:
        raise FormatError(f"{manifest}: already exists; pass --force to write it afresh")
    paths = find_recordings(root)
    if not paths:
        from readtheroom.recordings.reader import VIDEO_SUFFIXES

        raise FormatError(
            f"{root}: no recordings found; expected ROS 2 bag folders, .bag files or videos "
            f"({', '.join(VIDEO_SUFFIXES)})"
        )
    found: list[FoundRecording] = []
    skipped: list[Skipped] = []
    for p in paths:
        try:
            found.append(describe(root, p))
        except RecordingError as err:
            skipped.append(Skipped(p.relative_to(root).as_posix(), str(err).split(": ", 1)[-1]))
    if not found:
        raise FormatError(
            f"{root}: none of the {len(paths)} recording(s) could be read "
            f"(first: {skipped[0].rel}: {skipped[0].reason})"
        )
    days, days_from = _days(found)
    tests = pick_test_days(days) if test is None else set(test)
    unknown = tests - set(days)
    if unknown:
        raise FormatError(
            f"{root}: test day(s) {', '.join(map(str, sorted(unknown)))} not among the days "
            f"found ({', '.join(map(str, sorted(set(days))))})"
        )
    taken: set[str] = set()
    episodes = tuple(
        EpisodeEntry(
            episode_id=_episode_id(f.rel, taken),
            day=day,
            split="test" if day in tests else "train",
            duration_s=f.duration_s,
            files={"bag": f.rel, **_sidecars(root, f.rel)},
        )
        for f, day in zip(found, days, strict=True)
    )
    fps = Counter(round(f.fps, 3) for f in found if f.fps > 0).most_common(1)
    dataset = Dataset(
        root=root,
        episodes=episodes,
        fps=fps[0][0] if fps else 15.0,
        meta={"source": "dataset init"},
    )
    dataset.write()
    return InitResult(dataset, tuple(found), tuple(skipped), days_from)
