"""Stage I throughput: batched features + prediction (windows/s, one core) and the
streaming gate's cost per frame with 10 tracked people.

    .venv/bin/python -m bench.bench_stage1
"""

from __future__ import annotations

import json
import statistics
import time
from collections.abc import Callable

from bench.common import machine, median_time, single_core

single_core()

import numpy as np  # noqa: E402

from readtheroom.records import FramePeople, PersonObservation  # noqa: E402
from readtheroom.stage1 import GateConfig, GazeShiftDetector, PreambleGate  # noqa: E402
from readtheroom.stage1.features import head_pixel_features, window_features  # noqa: E402


def detector(rng: np.random.Generator) -> GazeShiftDetector:
    """The paper's hyper-parameters, fitted on random windows (the cost is the same)."""
    x = rng.normal(size=(400, 21))
    y = (x[:, 0] + rng.normal(0, 0.5, 400) > 0).astype(int)
    return GazeShiftDetector().fit(x, y)


def people_frames(rng: np.random.Generator, n_people: int, n_frames: int) -> list[FramePeople]:
    base = rng.uniform(100, 500, size=(n_people, 17, 2)).astype(np.float32)
    frames = []
    for i in range(n_frames):
        people = tuple(
            PersonObservation(
                track_id=p,
                bbox_xyxy_px=(0.0, 0.0, 10.0, 10.0),
                keypoints_xy_px=base[p] + rng.normal(0, 1.0, (17, 2)).astype(np.float32),
                keypoint_conf=np.full(17, 0.9, np.float32),
                distance_m=float(2.0 + p * 0.1),
            )
            for p in range(n_people)
        )
        frames.append(FramePeople(frame_index=i, t_s=i / 15.0, people=people))
    return frames


def cpu_time(fn: Callable[[], None], repeats: int = 5) -> float:
    """Median process CPU time: on a shared machine, wall time also counts waiting."""
    fn()
    times = []
    for _ in range(repeats):
        t0 = time.process_time()
        fn()
        times.append(time.process_time() - t0)
    return statistics.median(times)


def main() -> None:
    rng = np.random.default_rng(0)
    det = detector(rng)
    n_windows, length = 10_000, 30
    xy = rng.uniform(100, 500, size=(n_windows * length, 17, 2))

    def batch() -> None:
        px = head_pixel_features(xy).reshape(n_windows, length, 8)
        det.score_windows(window_features(px))

    t_batch, _ = median_time(batch, repeats=5)
    c_batch = cpu_time(batch)
    frames = people_frames(rng, 10, 300)

    def stream() -> None:
        gate = PreambleGate(det, GateConfig())
        for fp in frames:
            gate.update(fp)

    t_stream, _ = median_time(stream, repeats=5)
    c_stream = cpu_time(stream)
    # the first 29 frames per track only fill the window; count every frame anyway
    out = {
        "machine": machine(),
        "batch_windows_per_s": round(n_windows / t_batch),
        "batch_windows_per_cpu_s": round(n_windows / c_batch),
        "stream_ms_per_frame_10_people": round(1000 * t_stream / len(frames), 3),
        "stream_cpu_ms_per_frame_10_people": round(1000 * c_stream / len(frames), 3),
    }
    print(json.dumps(out))


if __name__ == "__main__":
    main()
