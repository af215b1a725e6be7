"""Past one machine (issue 20): the same dataset on 1 and on 2 Ray workers.

    .venv/bin/python -m bench.bench_ray [--episodes 8] [--repeats 3]

A simulated café (precomputed keypoints, the training-free ``geometric`` detector, the
``heuristic`` VLM) is run with ``--executor ray`` on a local Ray instance of 1 CPU, then
of 2 CPUs (one task per recording, one CPU each: 1 or 2 workers at once), ``repeats``
times each into a fresh run directory, after one warm-up run that starts the workers.
Ray's own start-up is timed apart. Printed: the median batch wall time for each, the
speed-up as a ratio, the per-recording cost (median wall of a recording's task), and a
projection for N nodes from that cost.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import statistics
import tempfile
import time
from pathlib import Path
from typing import Any

from bench.common import machine


def make_dataset(root: Path, episodes: int) -> Path:
    from readtheroom.sim import simulate

    data = root / "cafe"
    simulate(data, days=1, episodes=episodes, seed=3, jobs=2)
    return data


def batch_once(data: Path, out: Path) -> tuple[float, list[float], float]:
    """One batch over every episode: its wall time, each recording's wall, recorded s."""
    from readtheroom.engine import EngineConfig
    from readtheroom.engine.run import run_many
    from readtheroom.engine.sources import plan_items
    from readtheroom.executors import create_executor

    items = plan_items(data, EngineConfig(model_path=Path("geometric")), split=None)
    executor = create_executor("ray")  # finds the instance connected and keeps it
    t0 = time.perf_counter()
    batch = run_many(items, out, executor=executor)
    wall = time.perf_counter() - t0
    assert not batch.failures, batch.failures
    return wall, [r.wall_s for r in batch.results], sum(r.duration_s for r in batch.results)


def on_workers(data: Path, root: Path, workers: int, repeats: int) -> dict[str, Any]:
    import ray

    from readtheroom.executors.ray_backend import connect

    t0 = time.perf_counter()
    connect(num_cpus=workers)
    startup = time.perf_counter() - t0
    try:
        batch_once(data, root / f"warmup{workers}")  # starts the workers, imports the stages
        walls, per_recording = [], []
        for r in range(repeats):
            wall, each, recorded = batch_once(data, root / f"w{workers}-{r}")
            walls.append(wall)
            per_recording += each
    finally:
        ray.shutdown()
    return {
        "workers": workers,
        "ray_startup_s": startup,
        "batch_wall_s": statistics.median(walls),
        "runs_s": walls,
        "recording_wall_s": statistics.median(per_recording),
        "recorded_s": recorded,
        "load_avg_1min": os.getloadavg()[0],
    }


def projection(per_recording_s: float, recording_s: float, nodes: int, cores: int) -> str:
    """Hours of compute for 500 h of recordings on ``nodes`` x ``cores``, from the cost
    of one recording on one core (tasks are independent: the batch scales with the
    number of cores until the shared disk or the VLM quota is the limit)."""
    recordings = math.ceil(500 * 3600 / recording_s)
    waves = math.ceil(recordings / (nodes * cores))
    return f"{nodes} node(s) x {cores} cores: {waves * per_recording_s / 3600:.1f} h"


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--episodes", type=int, default=8)
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        data = make_dataset(root, args.episodes)
        one = on_workers(data, root, 1, args.repeats)
        two = on_workers(data, root, 2, args.repeats)
    per = one["recording_wall_s"]
    recording_s = one["recorded_s"] / args.episodes
    print(f"machine: {machine()}")
    print(json.dumps({"one_worker": one, "two_workers": two}, indent=2))
    print(
        f"{args.episodes} recordings ({one['recorded_s']:.0f} s recorded): "
        f"1 worker {one['batch_wall_s']:.1f} s, 2 workers {two['batch_wall_s']:.1f} s, "
        f"speed-up {one['batch_wall_s'] / two['batch_wall_s']:.2f}x "
        f"(Ray start-up {one['ray_startup_s']:.1f} s / {two['ray_startup_s']:.1f} s, not counted)"
    )
    print(
        f"per recording: {per:.2f} s of one core for {recording_s:.1f} s recorded; "
        "500 h of recordings on:"
    )
    for nodes, cores in ((1, 2), (4, 8), (16, 8), (64, 8)):
        print("  " + projection(per, recording_s, nodes, cores))


if __name__ == "__main__":
    main()
