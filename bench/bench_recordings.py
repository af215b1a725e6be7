"""Read + decode every stream of a bag: real-time factor and peak memory vs length.

    .venv/bin/python -m bench.bench_recordings [--repeats 5] [--long-min 10]

Builds (with BagWriter, in a temp folder) a 60 s bag shaped like the paper's robot: 640x360
JPEG RGB and 32FC1 depth at 15 fps, /cmd_vel at 15 Hz, 16 kHz audio in 1024-sample chunks;
once plain and once zstd-compressed. Times a full pass of ``rec.frames()`` (JPEG decode,
depth decode, sync), median of several runs. Then reads the 60 s and a long (10 min)
zstd bag in fresh child processes and reports each one's peak RSS.
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time
from pathlib import Path

import numpy as np

from bench.common import machine, median_time, peak_rss_mb_of

W, H, FPS = 640, 360, 15


def scene(i: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """A textured café-like frame with two moving blobs, and its depth."""
    y, x = np.mgrid[0:H, 0:W].astype(np.float32)
    rgb = np.empty((H, W, 3), np.uint8)
    rgb[..., 0] = (120 + 60 * np.sin(x / 40 + i / 15)).astype(np.uint8)
    rgb[..., 1] = (100 + 50 * np.cos(y / 30)).astype(np.uint8)
    rgb[..., 2] = (90 + 40 * np.sin((x + y) / 50)).astype(np.uint8)
    depth = (2.0 + 3.0 * (H - y) / H).astype(np.float32)
    for k, (cx, dist) in enumerate(((200 + 3 * i % 240, 1.5), (470 - 2 * i % 200, 2.8))):
        mask = (x - cx) ** 2 / 60**2 + (y - 200) ** 2 / 130**2 < 1
        rgb[mask] = (200 - 60 * k, 150, 120 + 50 * k)
        depth[mask] = dist
    rgb = np.clip(rgb.astype(np.int16) + rng.integers(-6, 7, rgb.shape, dtype=np.int16), 0, 255)
    depth[:4, :] = np.nan  # the ZED's invalid band
    return rgb.astype(np.uint8), depth


def build(path: Path, seconds: float, compression: str | None, storage: str = "sqlite3") -> float:
    from readtheroom.recordings import BagWriter
    from readtheroom.records import Twist

    rng = np.random.default_rng(0)
    frames = [scene(i, rng) for i in range(FPS * 2)]  # reuse 2 s of content to build fast
    t0 = time.perf_counter()
    chunk = 1024
    next_audio = 0.0
    with BagWriter(
        path, storage=storage, rgb_encoding="jpeg", depth_encoding="32FC1", compression=compression
    ) as w:  # type: ignore[arg-type]
        for i in range(int(seconds * FPS)):
            t = i / FPS
            rgb, depth = frames[i % len(frames)]
            w.write_frame(t, rgb, depth)
            w.write_twist(t, Twist(linear_x_mps=0.3, angular_z_radps=0.1))
            while next_audio <= t:
                w.write_audio(next_audio, rng.integers(-3000, 3000, chunk).astype(np.int16))
                next_audio += chunk / 16000
    return time.perf_counter() - t0


def read_all(path: Path) -> dict[str, float]:
    from readtheroom.recordings import open_recording

    n = depth = audio = twist = 0
    with open_recording(path) as rec:
        for f in rec.frames():
            n += 1
            depth += f.depth_m is not None
            twist += f.twist is not None
            audio += sum(c.samples.size for c in f.audio)
            duration = rec.duration_s
    return {
        "frames": n,
        "with_depth": depth,
        "with_twist": twist,
        "audio_samples": audio,
        "duration_s": duration,
    }


# The child reports its own peak RSS: getrusage(RUSAGE_CHILDREN) in the parent is the
# maximum over every child so far, which would hide a smaller second reading.
CHILD = """
import json, resource, sys
sys.path.insert(0, {root!r})
from bench.bench_recordings import read_all
from pathlib import Path
out = read_all(Path({path!r}))
out["peak_rss_mb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
print(json.dumps(out))
"""


def size_mb(p: Path) -> float:
    return sum(f.stat().st_size for f in p.rglob("*")) / 1e6


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--long-min", type=float, default=10.0)
    args = ap.parse_args()
    root = str(Path(__file__).resolve().parents[1])
    print(f"machine: {machine()}")
    with tempfile.TemporaryDirectory(prefix="bench_rec_") as tmp:
        results = {}
        for storage, comp in (("sqlite3", None), ("sqlite3", "zstd"), ("mcap", "zstd")):
            label = f"{storage} {comp or 'plain'}"
            bag = Path(tmp) / f"60s_{storage}_{comp or 'plain'}"
            wt = build(bag, 60, comp, storage)
            med, times = median_time(lambda bag=bag: read_all(bag), repeats=args.repeats)
            cpu0 = time.process_time()
            stats = read_all(bag)
            cpu = time.process_time() - cpu0  # all threads: robust to a loaded machine
            results[label] = med
            print(
                f"60 s bag {label}: {size_mb(bag):.0f} MB (written in {wt:.1f} s); "
                f"read+decode median {med:.2f} s over {len(times)} runs -> "
                f"{60 / med:.1f}x real time; CPU {cpu:.2f} s (all threads); "
                f"load avg {os.getloadavg()[0]:.1f}; {json.dumps(stats)}"
            )
        short = Path(tmp) / "60s_sqlite3_zstd"
        long = Path(tmp) / f"{args.long_min:g}min_zstd"
        wt = build(long, args.long_min * 60, "zstd")
        print(
            f"{args.long_min:g} min bag sqlite3 zstd: {size_mb(long):.0f} MB (written in {wt:.1f} s)"
        )
        for p in (short, long):
            t0 = time.perf_counter()
            _, out = peak_rss_mb_of(CHILD.format(root=root, path=str(p)))
            print(
                f"peak RSS reading {p.name}: {out['peak_rss_mb']:.0f} MB "
                f"({out['frames']} frames in {time.perf_counter() - t0:.1f} s incl. start-up)"
            )


if __name__ == "__main__":
    main()
