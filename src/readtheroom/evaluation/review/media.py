"""Make a recording playable in the review page: a bag, or a video a browser may refuse
(avi, mov, gif, mp4v...), becomes an H.264 mp4 (yuv420p, +faststart) inside RUN_DIR.

Frames keep their recording times (pts from ``Frame.t_s`` relative to the first frame),
so the page's 2 s intervals are the recording's. An existing, newer conversion is reused.
"""

from __future__ import annotations

import logging
from fractions import Fraction
from pathlib import Path

import av
import numpy as np

from readtheroom.errors import EvaluationError, RecordingError

log = logging.getLogger(__name__)

BROWSER_SUFFIXES = (".mp4", ".m4v", ".webm")
MAX_WIDTH_PX = 640


def is_h264_mp4(path: Path) -> bool:
    if path.suffix.lower() not in BROWSER_SUFFIXES:
        return False
    try:
        with av.open(str(path)) as f:
            streams = f.streams.video
            return bool(streams) and streams[0].codec_context.name in ("h264", "vp8", "vp9")
    except (av.FFmpegError, OSError):
        return False


def _mtime(p: Path) -> float:
    if p.is_dir():
        return max((c.stat().st_mtime for c in p.rglob("*") if c.is_file()), default=0.0)
    return p.stat().st_mtime


def to_browser_video(src: str | Path, out: str | Path) -> Path:
    """Write ``out`` (H.264 mp4) from any recording ``open_recording`` reads."""
    from readtheroom.recordings import open_recording

    src_p, out_p = Path(src), Path(out)
    if out_p.is_file() and out_p.stat().st_mtime >= _mtime(src_p):
        return out_p
    out_p.parent.mkdir(parents=True, exist_ok=True)
    tmp = out_p.with_name(f".{out_p.name}.tmp.mp4")
    n = 0
    try:
        with (
            open_recording(src_p) as rec,
            av.open(str(tmp), "w", options={"movflags": "+faststart"}) as container,
        ):
            scale = min(1.0, MAX_WIDTH_PX / max(rec.width_px, 1))
            w = int(rec.width_px * scale) // 2 * 2
            h = int(rec.height_px * scale) // 2 * 2
            stream = container.add_stream("libx264", rate=max(1, round(rec.fps or 15)))
            stream.width, stream.height, stream.pix_fmt = w, h, "yuv420p"
            stream.time_base = Fraction(1, 1000)
            t0: float | None = None
            last_pts = -1
            for frame in rec.frames():
                t0 = frame.t_s if t0 is None else t0
                pts = max(last_pts + 1, round((frame.t_s - t0) * 1000))
                vf = av.VideoFrame.from_ndarray(np.ascontiguousarray(frame.rgb), format="rgb24")
                vf = vf.reformat(width=w, height=h)
                vf.pts, vf.time_base, last_pts = pts, Fraction(1, 1000), pts
                for packet in stream.encode(vf):
                    container.mux(packet)
                n += 1
            for packet in stream.encode():
                container.mux(packet)
    except (av.FFmpegError, OSError) as err:
        tmp.unlink(missing_ok=True)
        raise EvaluationError(f"{src_p}: cannot convert for the browser ({err})") from err
    except RecordingError:
        tmp.unlink(missing_ok=True)
        raise
    if n == 0:
        tmp.unlink(missing_ok=True)
        raise EvaluationError(f"{src_p}: the recording has no video frames to annotate")
    tmp.replace(out_p)
    log.info("converted %s -> %s (%d frames)", src_p, out_p, n)
    return out_p
