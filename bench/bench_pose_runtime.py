"""MediaPipeBackend's two runtimes (issue 17, session 9) on the same real frames.

    python -m bench.bench_pose_runtime [--clips DIR] [--repeats 3] [--width 640] [--hz 3]

Every clip in DIR is read at ``--hz`` (the body's default rate), scaled to ``--width``
as ``run`` does, and run through ``runtime=graph`` and ``runtime=litert``, alternately
``--repeats`` times. Per clip: track ids each way, frames whose people count differs,
the keypoint differences (median / p95 px, people matched by box IoU) per COCO group,
and CPU ms per body frame (``time.process_time``, median of the repeats). Each backend is
built and given one frame before the timing: litert's interpreters are built at start-up,
while the graph runtime starts a PoseLandmarker whenever a follower starts, so that cost
stays in its figure.
"""

from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path

import av
import numpy as np
from scipy.optimize import linear_sum_assignment

from readtheroom.perception.mediapipe_backend import MediaPipeBackend, MediaPipeOptions
from readtheroom.perception.tracking import iou_matrix
from readtheroom.perception.working_size import at_working_size
from readtheroom.records import Frame, FramePeople

GROUPS = {"head": range(0, 5), "arms": range(5, 11), "legs": range(11, 17)}
RUNTIMES = ("graph", "litert")


def frames_at(path: Path, hz: float) -> list[Frame]:
    out = []
    next_s = 0.0
    with av.open(str(path)) as c:
        for i, f in enumerate(c.decode(c.streams.video[0])):
            t = float(f.time) if f.time is not None else i / 25.0
            if t + 1e-6 >= next_s:
                out.append(Frame(index=i, t_s=t, rgb=f.to_ndarray(format="rgb24")))
                next_s += 1.0 / hz
    return out


def run(frames: list[Frame], runtime: str, width: int) -> tuple[list[FramePeople], list[float]]:
    backend = at_working_size(MediaPipeBackend(MediaPipeOptions(runtime=runtime)), width)
    backend.process(frames[0])
    backend.reset()
    out, cpu = [], []
    for frame in frames:
        t0 = time.process_time()
        out.append(backend.process(frame))
        cpu.append(time.process_time() - t0)
    backend.close()
    return out, cpu


def differences(a: list[FramePeople], b: list[FramePeople]) -> tuple[dict[str, list[float]], int]:
    err: dict[str, list[float]] = {k: [] for k in GROUPS}
    differ = 0
    for x, y in zip(a, b, strict=True):
        differ += len(x.people) != len(y.people)
        if not x.people or not y.people:
            continue
        iou = iou_matrix(
            np.array([p.bbox_xyxy_px for p in x.people]),
            np.array([p.bbox_xyxy_px for p in y.people]),
        )
        for i, j in zip(*linear_sum_assignment(-iou), strict=True):
            if iou[i, j] < 0.3:
                continue
            e = np.linalg.norm(x.people[i].keypoints_xy_px - y.people[j].keypoints_xy_px, axis=1)
            for k, idx in GROUPS.items():
                part = e[list(idx)]
                err[k].extend(part[np.isfinite(part)].tolist())
    return err, differ


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--clips", type=Path, default=Path("../shared/realdata"))
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--width", type=int, default=640)
    ap.add_argument("--hz", type=float, default=3.0)
    args = ap.parse_args()
    totals = {r: 0.0 for r in RUNTIMES}
    steady: dict[str, list[float]] = {r: [] for r in RUNTIMES}
    for path in sorted(args.clips.iterdir()):
        if path.suffix.lower() not in (".mp4", ".avi", ".gif", ".mkv", ".mov"):
            continue
        frames = frames_at(path, args.hz)
        people: dict[str, list[FramePeople]] = {}
        per_frame: dict[str, list[float]] = {r: [] for r in RUNTIMES}
        for _ in range(args.repeats):
            for r in RUNTIMES:
                people[r], cpu = run(frames, r, args.width)
                per_frame[r].append(sum(cpu) / len(cpu))
                steady[r].extend(cpu[5:])
        err, differ = differences(people["graph"], people["litert"])
        ids = {r: len({p.track_id for fp in people[r] for p in fp.people}) for r in RUNTIMES}
        ms = {r: 1000 * statistics.median(per_frame[r]) for r in RUNTIMES}
        for r in RUNTIMES:
            totals[r] += ms[r] * len(frames) / 1000
        groups = "  ".join(
            f"{k} {np.median(v):.1f}/{np.percentile(v, 95):.1f}" if v else f"{k} -"
            for k, v in err.items()
        )
        print(
            f"{path.name:28s} {len(frames):3d} body frames; ids graph {ids['graph']} "
            f"litert {ids['litert']}; frames with other people {differ}; px median/p95 "
            f"{groups}; CPU ms/body frame graph {ms['graph']:.0f} litert {ms['litert']:.0f}",
            flush=True,
        )
    med = {r: 1000 * statistics.median(steady[r]) for r in RUNTIMES}
    print(
        f"steady state (body frames after the 5th, median): graph {med['graph']:.1f} ms, "
        f"litert {med['litert']:.1f} ms; all clips: graph {totals['graph']:.2f} CPU-s, "
        f"litert {totals['litert']:.2f} CPU-s"
    )


if __name__ == "__main__":
    main()
