"""The flaky ``reason`` test's scenario, made to happen: does a replay find the answers of
clips cut again after the process freed other data?

    MALLOC_MMAP_THRESHOLD_=33554432 .venv/bin/python -m bench.bench_clip_key [--runs 5]
        [--real VIDEO]

Each run does what tests/test_stage2_reasoner.py::test_cli_reason_writes_clips_and_calls_
and_resumes does (``reason`` with the heuristic, which fills the cache, then ``reason
--vlm replay`` over that cache), with one step between: memory filled with 0xfe is
allocated and freed, the way the tests a pytest worker ran before leave the heap. x264's
macroblock tree reads memory it never wrote, so the replay's clips can be other bytes.
The threshold keeps allocations of a few hundred kB on the heap instead of fresh pages.

``--real VIDEO``: the first 6 s of VIDEO encoded as ClipEncoder does (960 px long side,
crf 23, veryfast, one thread) with and without the macroblock tree: bytes and time.
"""

from __future__ import annotations

import argparse
import contextlib
import ctypes
import hashlib
import io
import json
import tempfile
import time
from fractions import Fraction
from pathlib import Path

import av
import cv2
import numpy as np
import pandas as pd

from readtheroom.cli.main import main
from readtheroom.formats.keypoints import write_keypoints
from readtheroom.records import TriggerKind
from readtheroom.stage2.testing.tracks import synthetic_event, synthetic_track

FPS = 15
_SIZES_B = (64, 256, 1024, 4096, 8192, 20_000, 40_000, 100_000, 120_000)


def free_dirty_memory(fill: int = 0xFE, rounds: int = 300) -> None:
    """Allocate blocks of the sizes an encoder asks for, fill them, free them."""
    libc = ctypes.CDLL(None)
    libc.malloc.restype = ctypes.c_void_p
    libc.malloc.argtypes = [ctypes.c_size_t]
    libc.free.argtypes = [ctypes.c_void_p]
    libc.memset.argtypes = [ctypes.c_void_p, ctypes.c_int, ctypes.c_size_t]
    blocks = [(libc.malloc(n), n) for n in _SIZES_B * rounds]
    for ptr, n in blocks:
        libc.memset(ptr, fill, n)
    for ptr, _ in blocks:
        libc.free(ptr)


def write_inputs(folder: Path) -> list[str]:
    """The flaky test's recording, keypoints and events; the ``reason`` arguments."""
    with av.open(str(folder / "rec.mp4"), "w") as out:
        stream = out.add_stream("libx264", rate=FPS)
        stream.width, stream.height, stream.pix_fmt = 320, 240, "yuv420p"
        for i in range(120):
            img = np.full((240, 320, 3), 100 + i % 50, np.uint8)
            out.mux(stream.encode(av.VideoFrame.from_ndarray(img, format="rgb24")))
        out.mux(stream.encode(None))
    tracks = [
        synthetic_track("wave", n_frames=120, x_px=120.0),
        synthetic_track("away", n_frames=120, track_id=2, x_px=220.0, distance_m=(1.2, 3.6)),
    ]
    write_keypoints(folder / "kp.parquet", pd.concat(tracks), {"fps": float(FPS)})
    events = [
        synthetic_event(TriggerKind.GAZE, event_id="g1", track_id=1, t_start_s=2.0, t_end_s=4.0),
        synthetic_event(
            TriggerKind.PROXEMIC, event_id="p2", track_id=2, t_start_s=3.0, t_end_s=5.0
        ),
    ]
    (folder / "events.jsonl").write_text("".join(json.dumps(e.to_dict()) + "\n" for e in events))
    return [
        str(folder / "events.jsonl"),
        "--recording",
        str(folder / "rec.mp4"),
        "--keypoints",
        str(folder / "kp.parquet"),
        "--strategy",
        "consistency",
        "--blur-bystanders",
    ]


def rows(out: Path) -> list[dict[str, object]]:
    return [json.loads(line) for line in (out / "calls.jsonl").read_text().splitlines()]


def one_run(folder: Path, args: list[str], n: int) -> tuple[bool, bool]:
    """Whether the replay answered every event as the first run did, and whether its
    clip of g1 is other bytes than the first run's."""
    first, second = folder / f"first{n}", folder / f"replay{n}"
    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
        main(["reason", *args, "--vlm", "heuristic", "--out", str(first)])
        free_dirty_memory()
        cache = str(first / "cache.sqlite")
        main(["reason", *args, "--vlm", "replay", "--cache", cache, "--out", str(second)])
    a, b = rows(first), rows(second)
    same = [r["action"] for r in a] == [r["action"] for r in b]
    answered = same and len(b) == 2 and all(r["status"] != "failed" for r in b)
    g1 = [hashlib.sha256((o / "clips" / "g1.mp4").read_bytes()).digest() for o in (first, second)]
    return answered, g1[0] != g1[1]


def encode(frames: list[np.ndarray], fps: float, *, mbtree: bool) -> tuple[int, float]:
    """Bytes and seconds of ``frames`` through libx264 with ClipEncoder's settings."""
    buf = io.BytesIO()
    t0 = time.perf_counter()
    with av.open(buf, "w", format="mp4") as out:
        stream = out.add_stream("libx264", rate=Fraction(fps).limit_denominator(1001))
        stream.height, stream.width = frames[0].shape[:2]
        stream.pix_fmt = "yuv420p"
        options = {"crf": "23", "preset": "veryfast", "threads": "1"}
        stream.options = options if mbtree else {**options, "mbtree": "0"}
        for i, img in enumerate(frames):
            vf = av.VideoFrame.from_ndarray(img, format="rgb24")
            vf.pts = i
            out.mux(stream.encode(vf))
        out.mux(stream.encode(None))
    return len(buf.getvalue()), time.perf_counter() - t0


def real_clip(path: str) -> None:
    with av.open(path) as f:
        stream = f.streams.video[0]
        fps = float(stream.average_rate or 30)
        frames = []
        for i, fr in enumerate(f.decode(stream)):
            if i >= round(6 * fps):
                break
            img = fr.to_ndarray(format="rgb24")
            scale = min(1.0, 960 / max(img.shape[:2]))
            size = (round(img.shape[1] * scale) // 2 * 2, round(img.shape[0] * scale) // 2 * 2)
            frames.append(np.asarray(cv2.resize(img, size, interpolation=cv2.INTER_AREA)))
    for mbtree in (True, False):
        sizes, times = zip(*(encode(frames, fps, mbtree=mbtree) for _ in range(3)), strict=True)
        print(
            f"{Path(path).name} {frames[0].shape[1]}x{frames[0].shape[0]}, {len(frames)} "
            f"frames, macroblock tree {'on ' if mbtree else 'off'}: {sizes[0]:,} bytes, "
            f"best of 3 {min(times):.2f} s"
        )


def run() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=5)
    parser.add_argument("--real", help="also encode 6 s of this video with and without mbtree")
    opts = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        args = write_inputs(folder)
        results = [one_run(folder, args, n) for n in range(opts.runs)]
    print(f"replay answered every event in {sum(r[0] for r in results)} of {opts.runs} runs")
    print(f"g1's clip other bytes the second time in {sum(r[1] for r in results)} of {opts.runs}")
    if opts.real:
        real_clip(opts.real)


if __name__ == "__main__":
    run()
