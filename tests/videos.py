"""Tiny test videos: solid frames, one encoder loop for every test that needs a file."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import av
import numpy as np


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
    with av.open(str(path), "w") as out:
        stream = out.add_stream(codec, rate=fps)
        stream.width, stream.height, stream.pix_fmt = w, h, "yuv420p"
        for i in range(n_frames):
            img = np.full((h, w, 3), level(i), np.uint8)
            for packet in stream.encode(av.VideoFrame.from_ndarray(img, format="rgb24")):
                out.mux(packet)
        for packet in stream.encode():
            out.mux(packet)
    return path
