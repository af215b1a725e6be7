"""Tiny test videos: solid frames, one encoder loop for every test that needs a file, and
clips of given frames."""

from __future__ import annotations

from collections.abc import Callable, Iterable, Mapping, Sequence
from pathlib import Path

import av
import numpy as np

from readtheroom.records import Clip, Frame, PreambleEvent
from readtheroom.stage2.clips import ClipEncoder


def write_solid_video(
    path: Path,
    n_frames: int,
    *,
    fps: int,
    size: tuple[int, int],
    level: Callable[[int], int],
    codec: str = "libx264",
) -> Path:
    """``n_frames`` frames of ``size`` (width, height), frame ``i`` one grey ``level(i)``."""
    w, h = size
    greys = (np.full((h, w, 3), level(i), np.uint8) for i in range(n_frames))
    return write_frames(path, greys, fps=fps, size=size, codec=codec)


def write_frames(
    path: Path,
    images: Iterable[np.ndarray],
    *,
    fps: int,
    size: tuple[int, int],
    codec: str = "libx264",
    options: Mapping[str, str] | None = None,
) -> Path:
    """A video of ``images`` (RGB, ``size`` = width, height), encoded as they come."""
    w, h = size
    with av.open(str(path), "w") as out:
        stream = out.add_stream(codec, rate=fps, options=dict(options or {}))
        stream.width, stream.height, stream.pix_fmt = w, h, "yuv420p"
        for img in images:
            for packet in stream.encode(av.VideoFrame.from_ndarray(img, format="rgb24")):
                out.mux(packet)
        for packet in stream.encode():
            out.mux(packet)
    return path


def encode_clip(
    path: Path,
    frames: Sequence[Frame],
    event: PreambleEvent,
    *,
    fps: float,
    metadata: Mapping[str, str] | None = None,
    crf: int = 23,
) -> Clip:
    """``frames`` through one :class:`ClipEncoder` (no boxes), with ``metadata`` in the
    container: the same pictures can be made into other file bytes."""
    encoder = ClipEncoder(path, event, fps=fps, crf=crf)
    encoder.container.metadata.update(metadata or {})
    for frame in frames:
        encoder.add(frame, None)
    return encoder.close()
