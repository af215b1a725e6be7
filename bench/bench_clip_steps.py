"""Where a clip thread's CPU goes (issue 17): one clip's work step by step, on the frames
``run`` really feeds its clips.

    python -m bench.bench_clip_steps [--clip PATH] [--repeats 3]

First ``run --detector geometric --vlm heuristic`` runs in this process with every
:class:`LiveClip`'s inputs recorded (the ring's packed frames, the people, the gaze
score). Then, per repeat, on this thread (``time.thread_time``):

- ``whole``: each clip cut again by a real :class:`LiveClip` (process CPU: nothing else
  runs then), the figure the change is judged by;
- the steps of ``ClipEncoder.add_i420`` one by one, with the same calls: the focal row,
  the copy off the ring, the box, the picture's digest, the frame handed to PyAV, x264,
  the muxer, the flush and the file's close (``+faststart``), the file's own sha256.
  ``--before`` times the session-8 steps instead (SHA-256 of the picture,
  ``VideoFrame.from_ndarray``); with ``PYTHONPATH`` at an older tree's src, ``whole``
  is that tree's clip.
"""

from __future__ import annotations

import argparse
import hashlib
import os
import tempfile
import time
from collections import Counter
from fractions import Fraction
from pathlib import Path
from typing import Any

import av
import numpy as np

from bench.bench_console import CLIP

_T = time.thread_time


def record_clip_inputs(clip: Path) -> list[dict[str, Any]]:
    """Run ``run`` on ``clip``; every LiveClip's arguments and the items fed to it."""
    import readtheroom.engine.live_clip as live_clip
    from readtheroom.cli.main import main
    from readtheroom.stage2.context import in_clip

    recorded: list[dict[str, Any]] = []
    init, feed = live_clip.LiveClip.__init__, live_clip.LiveClip.feed

    def recording_init(self: Any, out_path: Path, *args: Any, **kw: Any) -> None:
        init(self, out_path, *args, **kw)
        self.bench_inputs = {"args": args, "kw": kw, "items": []}
        recorded.append(self.bench_inputs)

    def recording_feed(self: Any, frame: Any, people: Any, p_gaze: float) -> None:
        if in_clip(frame.t_s, self.start_s, self.end_s, self.fps):
            self.bench_inputs["items"].append((frame, people, p_gaze))
        feed(self, frame, people, p_gaze)

    live_clip.LiveClip.__init__ = recording_init  # type: ignore[method-assign]
    live_clip.LiveClip.feed = recording_feed  # type: ignore[method-assign]
    try:
        with tempfile.TemporaryDirectory(prefix="readtheroom-bench-clip-") as tmp:
            argv = ["run", str(clip), "--detector", "geometric", "--vlm", "heuristic"]
            main([*argv, "--out", tmp, "--no-progress"])
    finally:
        live_clip.LiveClip.__init__, live_clip.LiveClip.feed = init, feed  # type: ignore[method-assign]
    return recorded


def whole(inputs: dict[str, Any], out: Path) -> tuple[float, int]:
    """Process CPU seconds of one real LiveClip over the recorded items; the file's bytes."""
    from readtheroom.engine.live_clip import LiveClip

    cpu = sum(os.times()[:2])
    live = LiveClip(out, *inputs["args"], **inputs["kw"])
    for item in inputs["items"]:
        live.feed(*item)
    clip = live.finish().result()
    return sum(os.times()[:2]) - cpu, Path(clip.path).stat().st_size


def steps(inputs: dict[str, Any], out: Path, before: bool) -> Counter[str]:
    """Thread CPU seconds per step of ClipEncoder.add_i420 and close, run one by one."""
    from readtheroom.engine.live_clip import LiveClip
    from readtheroom.stage2 import clips
    from readtheroom.stage2.clips import BOX_RGB, GREEN, draw_box_i420

    event, _start, _end, fps = inputs["args"]
    kw = inputs["kw"]
    row_of = LiveClip._row  # the row with LiveClip's rescaling, without a thread
    scaler = type("Scaler", (), {"rows_scale": kw["rows_scale"]})()
    rate = Fraction(fps).limit_denominator(1001)
    cpu: Counter[str] = Counter()
    container = av.open(str(out), "w", format="mp4", options={"movflags": "+faststart"})
    stream = None
    digest = hashlib.sha256()
    for n, (frame, people, p_gaze) in enumerate(inputs["items"]):
        t0 = _T()
        focal = next((p for p in people.people if p.track_id == event.track_id), None)
        row = None if focal is None else row_of(scaler, focal)
        t1 = _T()
        i420 = np.array(frame.i420, dtype=np.uint8, copy=True)
        t2 = _T()
        if row is not None:
            draw_box_i420(i420, row, GREEN if p_gaze >= kw["threshold"] else BOX_RGB[event.kind])
        t3 = _T()
        digest.update(hashlib.sha256(i420.data).digest() if before else clips.picture_digest(i420))
        t4 = _T()
        to_frame = av.VideoFrame.from_ndarray if before else av.VideoFrame.from_numpy_buffer
        vf = to_frame(i420, format="yuv420p")
        vf.pts, vf.time_base = n, 1 / rate
        t5 = _T()
        if stream is None:
            stream = container.add_stream("libx264", rate=rate)
            stream.width, stream.height = i420.shape[1], i420.shape[0] * 2 // 3
            stream.pix_fmt = "yuv420p"
            stream.options = {"crf": "23", "preset": kw["preset"], "threads": "1"}
        packets = stream.encode(vf)
        t6 = _T()
        container.mux(packets)
        t7 = _T()
        for name, dt in zip(
            ("focal row", "copy off the ring", "box", "picture digest", "to an AVFrame",
             "x264 encode", "mux"),
            (t1 - t0, t2 - t1, t3 - t2, t4 - t3, t5 - t4, t6 - t5, t7 - t6),
            strict=True,
        ):  # fmt: skip
            cpu[name] += dt
    assert stream is not None
    t0 = _T()
    container.mux(stream.encode(None))
    container.close()
    t1 = _T()
    hashlib.sha256(out.read_bytes()).hexdigest()
    t2 = _T()
    cpu["flush + close (faststart)"] += t1 - t0
    cpu["file sha256"] += t2 - t1
    return cpu


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--clip", type=Path, default=CLIP)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--before", action="store_true", help="time session 8's steps")
    args = ap.parse_args()
    recorded = record_clip_inputs(args.clip)
    frames = sum(len(r["items"]) for r in recorded)
    print(f"{args.clip.name}: {len(recorded)} clips, {frames} clip frames "
          f"({', '.join(str(len(r['items'])) for r in recorded)}); load "
          f"{'/'.join(f'{x:.1f}' for x in os.getloadavg())}")  # fmt: skip
    with tempfile.TemporaryDirectory(prefix="readtheroom-bench-clip-") as tmp:
        for rep in range(args.repeats):
            cut = [whole(r, Path(tmp) / f"w{i}.mp4") for i, r in enumerate(recorded)]
            cpu, size = [c for c, _ in cut], [b for _, b in cut]
            split: Counter[str] = Counter()
            for i, r in enumerate(recorded):
                split.update(steps(r, Path(tmp) / f"s{i}.mp4", args.before))
            print(f"repeat {rep}: whole {sum(cpu):.2f} CPU-s = {1000 * sum(cpu) / frames:.2f} ms a "
                  f"clip frame, {sum(cpu) / len(cpu):.2f} s a clip, {sum(size)} bytes; steps "
                  f"{1000 * sum(split.values()) / frames:.2f} ms a frame:")  # fmt: skip
            for name, seconds in split.items():
                print(f"  {1000 * seconds / frames:6.2f} ms  {name}")


if __name__ == "__main__":
    main()
