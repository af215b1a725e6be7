"""The public face of the recordings layer: :func:`open_recording` and :class:`Recording`.

A recording is a ROS 2 bag (a folder with metadata.yaml, or the .db3/.mcap inside it),
a ROS 1 ``.bag`` file, or a video file (mp4, avi, mov, mkv, gif, webm) with an optional
depth sidecar. Every kind streams the same :class:`~readtheroom.records.Frame` records.

Time base: ``Frame.index`` is the ordinal of the RGB message (0, 1, 2 ...) and
``Frame.t_s`` its time minus the time of the first RGB message, so frame 0 is at 0.0.
"""

from __future__ import annotations

import abc
import json
from collections.abc import Iterator
from dataclasses import asdict, dataclass, field
from pathlib import Path
from types import TracebackType
from typing import Any

from readtheroom.errors import RecordingError
from readtheroom.records import Frame

VIDEO_SUFFIXES: tuple[str, ...] = (".mp4", ".avi", ".mov", ".mkv", ".gif", ".webm", ".m4v")
BAG_FILE_SUFFIXES: tuple[str, ...] = (".db3", ".mcap", ".bag")


@dataclass(frozen=True, slots=True)
class TopicSummary:
    """One topic (or, for videos, one container stream)."""

    name: str
    msgtype: str
    count: int
    rate_hz: float


# The streams Stage I reads and what it loses without each (twist, audio and skeletons are
# recorded and replayed, but no stage needs them).
_MISSING_COST = {
    "rgb": "no camera: nothing for perception or Stage I to run on",
    "depth": "no distance: proxemic trigger off",
}


@dataclass(frozen=True, slots=True)
class RecordingInfo:
    """What a recording holds and which streams the pipeline will read.

    ``streams`` maps each role (rgb, depth, twist, audio, skeletons) to the topic used, or
    None; ``notes`` says how an ambiguous choice was made.
    """

    path: str
    kind: str
    duration_s: float
    fps: float
    frame_count: int | None
    width_px: int
    height_px: int
    topics: tuple[TopicSummary, ...]
    streams: dict[str, str | None]
    notes: tuple[str, ...] = field(default=())

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["topics"] = [asdict(t) for t in self.topics]
        d["notes"] = list(self.notes)
        return d

    def missing_streams(self) -> list[str]:
        """Each stream Stage I reads that the recording lacks, with what that costs."""
        return [
            f"{role} ({cost})" for role, cost in _MISSING_COST.items() if not self.streams.get(role)
        ]

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), indent=2)

    def __str__(self) -> str:
        count = "?" if self.frame_count is None else str(self.frame_count)
        camera = (
            f"{count} frames at {self.fps:.2f} fps, {self.width_px}x{self.height_px} px"
            if self.streams.get("rgb")
            else "no camera"
        )
        lines = [f"{self.path}  ({self.kind})", f"  duration {self.duration_s:.2f} s, {camera}"]
        name_w = max([len("topic"), *(len(t.name) for t in self.topics)])
        type_w = max([len("type"), *(len(t.msgtype) for t in self.topics)])
        lines.append(
            f"  {'topic':<{name_w}}  {'type':<{type_w}}  {'count':>7}  {'rate_hz':>8}  use"
        )
        used = {v: k for k, v in self.streams.items() if v is not None}
        for t in self.topics:
            lines.append(
                f"  {t.name:<{name_w}}  {t.msgtype:<{type_w}}  {t.count:>7}  "
                f"{t.rate_hz:>8.2f}  {used.get(t.name, '')}"
            )
        lines.append("  streams: " + ", ".join(f"{k}={v or '-'}" for k, v in self.streams.items()))
        if missing := self.missing_streams():
            lines.append("  missing: " + "; ".join(missing))
        lines.extend(f"  note: {n}" for n in self.notes)
        return "\n".join(lines)


class Recording(abc.ABC):
    """An open recording. Use as a context manager; :meth:`frames` may be called again."""

    path: Path
    fps: float
    duration_s: float
    frame_count: int | None
    width_px: int
    height_px: int

    @abc.abstractmethod
    def info(self) -> RecordingInfo:
        """Topics, types, counts, rates and the streams the pipeline uses."""

    @abc.abstractmethod
    def frames(
        self, start_s: float | None = None, end_s: float | None = None, *, every: int = 1
    ) -> Iterator[Frame]:
        """Stream synchronized frames with ``start_s <= t_s <= end_s``, in time order.

        ``every`` > 1 yields only the frames whose index is a multiple of it (a run at
        the detector's rate, ``perception.pose_rate.frames_per_pose``); the others are
        skipped before their pixels are converted, and the indices stay the recording's.
        """

    def messages(
        self, topic: str, start_s: float | None = None, end_s: float | None = None
    ) -> Iterator[tuple[float, Any]]:
        """Deserialized messages of one topic as (t_s, msg); only bags have topics."""
        raise RecordingError(f"{self.path}: a video has no topic {topic!r}; only bags do")

    def verify(self) -> tuple[str, ...]:
        """Read the whole recording through (no decoding) and check it against its own
        index; raises :class:`RecordingError` when it is corrupt, returns notes for damage
        that leaves it usable (a truncated video). ``inspect`` calls it; ``info`` does not."""
        return ()

    @abc.abstractmethod
    def close(self) -> None:
        """Release files; idempotent."""

    def __enter__(self) -> Recording:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()

    def __repr__(self) -> str:
        return f"{type(self).__name__}({str(self.path)!r})"


def is_recording(path: Path) -> bool:
    """Whether ``path`` looks like a recording (used to expand folders of recordings)."""
    if path.is_dir():
        return (path / "metadata.yaml").is_file()
    return path.suffix.lower() in (*VIDEO_SUFFIXES, *BAG_FILE_SUFFIXES)


def recording_name(path: str | Path) -> str:
    """The name a recording's events and outputs carry, the same in every command
    (``detect``, ``run``, ``reason``, ``eval``): a file's stem (``clip.mp4`` -> ``clip``,
    ``ep.mcap`` -> ``ep``), a bag folder's name. Event ids start with it, so the outputs
    of two commands on one recording join on ``event_id``."""
    p = Path(path)
    return p.stem if p.suffix.lower() in (*VIDEO_SUFFIXES, *BAG_FILE_SUFFIXES) else p.name


def open_recording(
    path: str | Path,
    *,
    rgb_topic: str | None = None,
    depth_topic: str | None = None,
    twist_topic: str | None = None,
    audio_topic: str | None = None,
    depth_sidecar: str | Path | None = None,
) -> Recording:
    """Open a bag or a video. Raises :class:`RecordingError` with a one-line fix."""
    p = Path(path)
    if not p.exists():
        raise RecordingError(f"{p}: no such file or folder; check the path")
    if p.is_file() and p.suffix.lower() in VIDEO_SUFFIXES:
        from .video import VideoRecording

        return VideoRecording(p, depth_sidecar=depth_sidecar)
    if p.is_dir() or p.suffix.lower() in BAG_FILE_SUFFIXES:
        from .bag import BagRecording

        return BagRecording(
            p,
            rgb_topic=rgb_topic,
            depth_topic=depth_topic,
            twist_topic=twist_topic,
            audio_topic=audio_topic,
        )
    raise RecordingError(
        f"{p}: not a recording; expected a ROS 2 bag folder (with metadata.yaml), a .db3, "
        f".mcap or .bag file, or a video ({', '.join(VIDEO_SUFFIXES)})"
    )
