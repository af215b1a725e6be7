"""Perception throughput: frames per second of a pose backend on the real clips.

    .venv/bin/python -m bench.bench_perception [--backend mediapipe] [--frames 150] [--repeats 3]

One person (woman_frontal.mp4) and two (two_girls_turns.mp4), at 640x360 and 1280x720.
Frames are decoded and resized beforehand, so the figure is the backend alone (the
recording reader has its own benchmark). Each run resets the backend (tracks forgotten,
so people are detected again) and processes the same frames; the figure is the median
over the runs. Target: the default backend >= 15 fps at 640x360 with two people.
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

import cv2
import numpy as np

from bench.common import machine, median_time
from readtheroom.perception import create_backend
from readtheroom.recordings import open_recording
from readtheroom.records import Frame

REALDATA = Path(__file__).resolve().parents[1].parent / "shared" / "realdata"
CLIPS = {"1 person": "woman_frontal.mp4", "2 people": "two_girls_turns.mp4"}
SIZES = ((640, 360), (1280, 720))


def load(path: Path, size: tuple[int, int], n: int) -> list[Frame]:
    frames = []
    with open_recording(path) as rec:
        for frame in rec.frames():
            if len(frames) >= n:
                break
            rgb = frame.rgb
            if (rgb.shape[1], rgb.shape[0]) != size:
                rgb = cv2.resize(rgb, size, interpolation=cv2.INTER_AREA)
            frames.append(Frame(index=frame.index, t_s=frame.t_s, rgb=np.ascontiguousarray(rgb)))
    return frames


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--backend", default="mediapipe")
    ap.add_argument("--frames", type=int, default=150)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--people", choices=("1", "2"), help="only this clip")
    ap.add_argument("--size", choices=("640x360", "1280x720"), help="only this size")
    args = ap.parse_args()
    backend = create_backend(args.backend)
    rows = []
    try:
        for label, clip in CLIPS.items():
            if args.people and not label.startswith(args.people):
                continue
            for size in SIZES:
                if args.size and f"{size[0]}x{size[1]}" != args.size:
                    continue
                frames = load(REALDATA / clip, size, args.frames)
                people: list[int] = []

                def run(frames: list[Frame] = frames, people: list[int] = people) -> None:
                    backend.reset()
                    people[:] = [len(backend.process(f).people) for f in frames]

                cpu0 = time.process_time()
                med, times = median_time(run, repeats=args.repeats, warmup=1)
                # CPU time of all threads: what the frames cost when the cores are shared.
                cpu_ms = (time.process_time() - cpu0) / (args.repeats + 1) / len(frames) * 1e3
                fps = len(frames) / med
                rows.append(
                    {
                        "people": label,
                        "size": f"{size[0]}x{size[1]}",
                        "fps": round(fps, 1),
                        "cpu_ms_per_frame": round(cpu_ms, 1),
                        "runs_s": [round(t, 2) for t in times],
                        "mean_people_per_frame": round(float(np.mean(people)), 2),
                    }
                )
                print(json.dumps(rows[-1]), flush=True)
    finally:
        backend.close()
    print(f"\n{args.backend}, {args.frames} frames, median of {args.repeats}; {machine()}")
    print(f"load average at end: {os.getloadavg()[0]:.1f}")
    print("| people | size | fps | CPU ms/frame | people/frame |\n|---|---|---|---|---|")
    for r in rows:
        print(
            f"| {r['people']} | {r['size']} | {r['fps']} | {r['cpu_ms_per_frame']} "
            f"| {r['mean_people_per_frame']} |"
        )


if __name__ == "__main__":
    main()
