"""Plain videos (mp4, avi, mov, mkv, gif, webm) through PyAV, with an optional depth sidecar.

Depth sidecar: a NumPy ``.npy`` file holding an ``(N, H, W)`` array, frame ``i`` of the
video paired with ``depth[i]``; float32/float16 metres or uint16 millimetres, with NaN,
inf and 0 meaning "no reading". By default ``<video stem>.depth.npy`` next to the video
is used when present (``walk.mp4`` -> ``walk.depth.npy``). It is memory-mapped, so only
the frame being read is in memory. Frames beyond ``N`` have no depth.

Videos carry no twist; their audio track is not read (bags carry the robot's audio).
"""

from __future__ import annotations

import logging
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import av
import numpy as np

from readtheroom.errors import RecordingError
from readtheroom.records import FloatArray, Frame

from .reader import Recording, RecordingInfo, TopicSummary

log = logging.getLogger(__name__)

_DEPTH_DTYPES = (
    np.dtype(np.float32),
    np.dtype(np.float16),
    np.dtype(np.float64),
    np.dtype(np.uint16),
)


def default_sidecar(video: Path) -> Path:
    """Where the depth sidecar of ``video`` is looked for."""
    return video.with_name(video.stem + ".depth.npy")


def load_sidecar(path: Path) -> np.ndarray[Any, Any]:
    """Memory-map a depth sidecar and check its shape and dtype."""
    try:
        arr = np.load(path, mmap_mode="r", allow_pickle=False)
    except Exception as err:
        raise RecordingError(
            f"{path}: unreadable depth sidecar ({err}); write it with numpy.save as an "
            "(N, H, W) float32 metres or uint16 millimetres array"
        ) from err
    if arr.ndim != 3 or arr.dtype not in _DEPTH_DTYPES:
        raise RecordingError(
            f"{path}: depth sidecar is {arr.dtype} with shape {arr.shape}; expected (N, H, W) "
            "float32 metres or uint16 millimetres"
        )
    return np.asarray(arr) if not isinstance(arr, np.ndarray) else arr


def sidecar_depth(arr: np.ndarray[Any, Any], i: int) -> FloatArray:
    """Frame ``i`` of a sidecar as float32 metres with NaN holes."""
    raw = np.asarray(arr[i])
    if raw.dtype == np.uint16:
        out = raw.astype(np.float32) * np.float32(0.001)
    else:
        out = raw.astype(np.float32, copy=True)
    out[~np.isfinite(out) | (out <= 0)] = np.nan
    return out


def _open_container(path: Path) -> Any:
    try:
        container = av.open(str(path))
    except Exception as err:
        why = "the file is empty" if path.stat().st_size == 0 else " ".join(str(err).split())
        raise RecordingError(
            f"{path}: cannot open the video ({why}); re-export it as H.264 mp4 (e.g. with ffmpeg)"
        ) from err
    if not container.streams.video:
        container.close()
        raise RecordingError(
            f"{path}: the file has no video stream; pass a video with a camera track"
        )
    return container


class VideoRecording(Recording):
    """A video file opened for streaming. Prefer :func:`open_recording`."""

    kind = "video"

    def __init__(self, path: Path, *, depth_sidecar: str | Path | None = None) -> None:
        self.path = path
        container = _open_container(path)
        try:
            stream = container.streams.video[0]
            rate = stream.average_rate or stream.guessed_rate or stream.base_rate
            self._codec = str(stream.codec_context.name)
            self.width_px = int(stream.codec_context.width)
            self.height_px = int(stream.codec_context.height)
            self.frame_count = int(stream.frames) or None
            fps = float(rate) if rate else 0.0
            if stream.duration is not None and stream.time_base is not None:
                duration = float(stream.duration * stream.time_base)
            elif container.duration is not None:
                duration = container.duration / 1_000_000
            else:
                duration = 0.0
            first = self._first_frame(container)
        finally:
            container.close()
        if first is None:
            raise RecordingError(
                f"{path}: the video has no decodable frames; re-export it as H.264 mp4"
            )
        self.width_px, self.height_px = first
        if fps <= 0:
            fps = (self.frame_count / duration) if self.frame_count and duration else 15.0
        self.fps = fps
        if self.frame_count is None and duration > 0:
            self.frame_count = round(duration * fps)
        self.duration_s = (self.frame_count / fps) if self.frame_count else duration
        self.notes: list[str] = []
        sidecar = Path(depth_sidecar) if depth_sidecar is not None else default_sidecar(path)
        self._depth: np.ndarray[Any, Any] | None = None
        self.sidecar: Path | None = None
        if depth_sidecar is not None and not sidecar.is_file():
            raise RecordingError(f"{sidecar}: depth sidecar not found; check the path")
        if sidecar.is_file():
            self._depth = load_sidecar(sidecar)
            self.sidecar = sidecar
            n = int(self._depth.shape[0])
            if self.frame_count is not None and n != self.frame_count:
                self.notes.append(
                    f"depth sidecar has {n} frames, the video {self.frame_count}; "
                    "frames beyond the sidecar have no depth"
                )

    def _first_frame(self, container: Any) -> tuple[int, int] | None:
        try:
            for frame in container.decode(video=0):
                return int(frame.width), int(frame.height)
        except Exception as err:
            raise RecordingError(
                f"{self.path}: the video is unreadable ({' '.join(str(err).split())}); "
                "re-export it as H.264 mp4"
            ) from err
        return None

    def info(self) -> RecordingInfo:
        topics = [
            TopicSummary(f"video:0 ({self._codec})", "video", self.frame_count or 0, self.fps)
        ]
        if self._depth is not None and self.sidecar is not None:
            topics.append(
                TopicSummary(
                    str(self.sidecar.name),
                    f"depth sidecar {self._depth.dtype}",
                    int(self._depth.shape[0]),
                    self.fps,
                )
            )
        return RecordingInfo(
            path=str(self.path),
            kind=self.kind,
            duration_s=self.duration_s,
            fps=self.fps,
            frame_count=self.frame_count,
            width_px=self.width_px,
            height_px=self.height_px,
            topics=tuple(topics),
            streams={
                "rgb": topics[0].name,
                "depth": None if self.sidecar is None else str(self.sidecar.name),
                "twist": None,
                "audio": None,
                "skeletons": None,
            },
            notes=tuple(self.notes),
        )

    def verify(self) -> tuple[str, ...]:
        """Demux every packet (no decoding): a truncated video holds fewer frames than its
        header says. Still usable, so this is a note, not an error."""
        container = _open_container(self.path)
        try:
            stream = container.streams.video[0]
            n = sum(1 for packet in container.demux(stream) if packet.size)
        except av.error.FFmpegError:
            n = -1  # damaged past the header: say so below without a count
        finally:
            container.close()
        return (self._short_note(max(n, 0)),) if self._is_short(n) else ()

    def _is_short(self, n: int) -> bool:
        return n < 0 or (self.frame_count is not None and n < self.frame_count)

    def _short_note(self, n: int) -> str:
        total = self.frame_count or 0
        return (
            f"truncated: {n} of the {total} frames its header lists could be read "
            f"({n / self.fps:.1f} of {total / self.fps:.1f} s); the rest of the video is lost"
        )

    def frames(
        self, start_s: float | None = None, end_s: float | None = None, *, every: int = 1
    ) -> Iterator[Frame]:
        if every < 1:
            raise ValueError(f"every {every} frames: use 1 or more")
        container = _open_container(self.path)
        try:
            stream = container.streams.video[0]
            stream.thread_type = "AUTO"
            t0: float | None = None
            index = 0
            try:
                for vf in container.decode(stream):
                    t = float(vf.time) if vf.time is not None else index / self.fps
                    if t0 is None:
                        t0 = t
                    t_s = t - t0
                    if end_s is not None and t_s > end_s + 1e-9:
                        return
                    # H.264 decodes every frame; the skipped ones are never converted to RGB
                    kept = index % every == 0
                    if kept and (start_s is None or t_s >= start_s - 1e-9):
                        depth = None
                        if self._depth is not None and index < self._depth.shape[0]:
                            depth = sidecar_depth(self._depth, index)
                        yield Frame(
                            index=index, t_s=t_s, rgb=vf.to_ndarray(format="rgb24"), depth_m=depth
                        )
                    index += 1
            except av.error.FFmpegError as err:
                raise RecordingError(
                    f"{self.path}: video decoding failed at frame {index} "
                    f"({' '.join(str(err).split())}); re-export it as H.264 mp4"
                ) from err
            if end_s is None and self._is_short(index):
                # one line for the user, instead of a silent short read
                log.warning("%s: %s", self.path, self._short_note(index))
        finally:
            container.close()

    def close(self) -> None:
        # The sidecar memory map is released with the array.
        self._depth = None
