"""Stage II latency: one event's full decision against a server that answers each request
after 500 ms, with the real google-genai and openai SDKs over loopback HTTP.

    .venv/bin/python -m bench.bench_stage2 [--repeats 5] [--delay-s 0.5]

Self-consistency is 5 analyses + synthesis + action (7 requests, 3.5 s if sequential);
self-critique is 5 analyses + contradictions + verification + action (8 requests, 4.0 s).
The analyses run concurrently, so a decision should take about 3 (4) round trips. Also:
the same decision made sequentially (one request at a time, the baseline), a cached
re-run, the keypoint heuristic's decision, and cutting + encoding a 6 s 640x480 clip.
Each figure is the median of ``--repeats`` runs (after one warm-up).
"""

from __future__ import annotations

import argparse
import asyncio
import os
import shutil
import statistics
import tempfile
import time
from collections.abc import Awaitable, Callable
from pathlib import Path
from typing import Any

from bench.common import machine, median_time
from readtheroom.records import Clip
from readtheroom.stage2 import ClipContext, Reasoner, ResponseCache, create_backend, cut_clip
from readtheroom.stage2.testing.loopback import FakeVLMServer
from readtheroom.stage2.testing.tracks import synthetic_event, synthetic_frames, synthetic_track

FPS = 15.0


def median_async(fn: Callable[[], Awaitable[Any]], repeats: int) -> tuple[float, list[float]]:
    async def go() -> list[float]:
        await fn()  # warm-up: connection pools, imports
        times = []
        for _ in range(repeats):
            t0 = time.perf_counter()
            await fn()
            times.append(time.perf_counter() - t0)
        return times

    times = asyncio.run(go())
    return statistics.median(times), times


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--delay-s", type=float, default=0.5)
    args = ap.parse_args()
    os.environ.setdefault("GEMINI_API_KEY", "bench-fake-key")
    os.environ.setdefault("OPENAI_API_KEY", "bench-fake-key")

    tmp = Path(tempfile.mkdtemp(prefix="bench_stage2_"))
    event = synthetic_event()
    track = synthetic_track("wave", n_frames=90)
    frames = synthetic_frames(90, size=(480, 640))

    t_clip, clip_runs = median_time(
        lambda: cut_clip(frames, event, track, tmp / "c.mp4", fps=FPS), repeats=args.repeats
    )
    hd = synthetic_frames(90, size=(720, 1280))
    t_hd, hd_runs = median_time(
        lambda: cut_clip(hd, event, track, tmp / "hd.mp4", fps=FPS), repeats=args.repeats
    )
    clip = cut_clip(frames, event, track, tmp / "c.mp4", fps=FPS)
    ctx = ClipContext(event, track, FPS, (), 0.0, 6.0)

    rows: list[tuple[str, float, list[float]]] = []
    rows.append(("cut + encode a 6 s 640x480 clip (90 frames, libx264)", t_clip, clip_runs))
    rows.append(("cut + encode a 6 s 1280x720 clip (scaled to 960x540)", t_hd, hd_runs))
    with FakeVLMServer(delay_s=args.delay_s) as server:
        for name, url in (("gemini", server.url), ("openai", server.openai_base_url)):
            for strategy in ("consistency", "critique"):
                backend = create_backend(name, base_url=url)
                reasoner = Reasoner(backend, strategy=strategy)
                med, times = median_async(lambda r=reasoner: r.reason(clip), args.repeats)
                rows.append((f"{name} SDK, {strategy}, K=5, concurrent", med, times))
            seq = create_backend(name, base_url=url, max_concurrency=1)
            med, times = median_async(lambda s=seq: Reasoner(s).reason(clip), args.repeats)
            rows.append((f"{name} SDK, consistency, K=5, one request at a time", med, times))
        cache = ResponseCache(tmp / "cache.sqlite")
        backend = create_backend("gemini", base_url=server.url)
        asyncio.run(Reasoner(backend, cache=cache).reason(clip))
        before = server.count()
        med, times = median_async(lambda: Reasoner(backend, cache=cache).reason(clip), args.repeats)
        assert server.count() == before, "a cached re-run reached the server"
        rows.append(("gemini SDK, consistency, cached re-run (0 requests)", med, times))
    heuristic = create_backend("heuristic")
    for strategy in ("consistency", "critique"):
        med, times = median_async(
            lambda s=strategy: Reasoner(heuristic, strategy=s).reason(clip_stub(), ctx),
            args.repeats,
        )
        rows.append((f"heuristic, {strategy}, K=5 (no model)", med, times))

    shutil.rmtree(tmp, ignore_errors=True)
    print(
        f"Machine: {machine()}; server delay {args.delay_s * 1000:.0f} ms per request; median of {args.repeats}"
    )
    print("| what | median | runs |")
    print("|---|---|---|")
    for what, med, times in rows:
        runs = ", ".join(f"{t:.3f}" for t in times)
        print(f"| {what} | {med:.3f} s | {runs} |")


def clip_stub() -> Clip:
    from readtheroom.records import TriggerKind

    return Clip("ev1", "/none.mp4", TriggerKind.GAZE, 0.0, 6.0, FPS, "0" * 64, "0" * 64)


if __name__ == "__main__":
    main()
