"""The face mesh through LiteRT against MediaPipe's graph, on the same real head crops.

    python -m bench.bench_facemesh --keypoints-dir DIR [--every 2] [--repeats 3]

The crops are the head crops (``head_crop``) of the people in keypoints files that
``eval realdata --cache-dir DIR`` wrote (``{clip}.{size}.*.parquet``, the first match
for each clip and size), cut from the clip's frames at that size. Each crop is meshed
by both runtimes in static mode; per size this prints the share of crops where one
finds a face and the other does not, the landmark distance in crop pixels (median and
95th percentile over every landmark of every face both find), the yaw / pitch / roll
differences (median and max, degrees), and the CPU per crop of each (process time,
median of ``--repeats`` passes, one thread).
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from pathlib import Path
from typing import Any

import numpy as np

REALDATA = Path(__file__).resolve().parents[1].parent / "shared" / "realdata"


def crops(video: Path, size: str, keypoints: Path, every: int) -> list[np.ndarray]:
    from readtheroom.evaluation.realdata_keypoints import ResizedVideo, parse_size
    from readtheroom.formats.keypoints import observations_from_table, read_keypoints
    from readtheroom.perception.head_pose import cut_square, head_crop

    by_frame = {fp.frame_index: fp for fp in observations_from_table(read_keypoints(keypoints))}
    out = []
    for frame in ResizedVideo(video, parse_size(size)).frames():
        fp = by_frame.get(frame.index)
        if fp is None or frame.index % every:
            continue
        for person in fp.people:
            box = head_crop(person)
            if box is not None:
                out.append(cut_square(frame.rgb, *box))
    return out


def graph_mesh(min_face_score: float) -> Any:
    from readtheroom.perception.head_pose import GraphFaceMesh

    return GraphFaceMesh(tracking=False, min_face_score=min_face_score)


def lite_mesh(min_face_score: float) -> Any:
    from readtheroom.perception.face_models import LiteFaceMesh

    return LiteFaceMesh(min_face_score)


def cpu_ms_per_crop(mesh: Any, images: list[np.ndarray], repeats: int) -> float:
    passes = []
    for _ in range(repeats):
        t0 = time.process_time()
        for img in images:
            mesh.process(img)
        passes.append((time.process_time() - t0) * 1000 / len(images))
    return statistics.median(passes)


def compare(images: list[np.ndarray], repeats: int, min_face_score: float) -> dict[str, Any]:
    from readtheroom.perception.head_pose import head_pose_from_landmarks

    graph, lite = graph_mesh(min_face_score), lite_mesh(min_face_score)
    dist, angles, only_graph, only_lite = [], [], 0, 0
    for img in images:
        side = img.shape[0]
        a, b = graph.process(img), lite.process(img)
        if a is None or b is None:
            only_graph += a is not None
            only_lite += b is not None
            continue
        a, b = a * side, b * side
        dist.append(np.linalg.norm(a[:, :2] - b[:, :2], axis=1))
        pa, pb = head_pose_from_landmarks(a), head_pose_from_landmarks(b)
        angles.append(
            [
                abs(pa.yaw_deg - pb.yaw_deg),
                abs(pa.pitch_deg - pb.pitch_deg),
                abs(pa.roll_deg - pb.roll_deg),
            ]
        )
    d = np.concatenate(dist) if dist else np.zeros(1)
    ang = np.array(angles) if angles else np.zeros((1, 3))
    out = {
        "crops": len(images),
        "both_found": len(dist),
        "graph_only": only_graph,
        "litert_only": only_lite,
        "landmark_px_median": round(float(np.median(d)), 3),
        "landmark_px_p95": round(float(np.percentile(d, 95)), 3),
        **{
            f"{name}_deg_{stat}": round(float(fn(ang[:, i])), 3)
            for i, name in enumerate(("yaw", "pitch", "roll"))
            for stat, fn in (("median", np.median), ("max", np.max))
        },
        "graph_cpu_ms": round(cpu_ms_per_crop(graph, images, repeats), 2),
        "litert_cpu_ms": round(cpu_ms_per_crop(lite, images, repeats), 2),
    }
    graph.close()
    return out


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--keypoints-dir", type=Path, required=True)
    parser.add_argument("--realdata", type=Path, default=REALDATA)
    parser.add_argument("--sizes", nargs="+", default=["native", "640x360"])
    parser.add_argument("--every", type=int, default=1, help="every n-th frame's crops")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--min-face-score", type=float, default=0.3)
    args = parser.parse_args(argv)
    for size in args.sizes:
        images = []
        for video in sorted(args.realdata.iterdir()):
            found = sorted(args.keypoints_dir.glob(f"{video.stem}.{size}.*.parquet"))
            if video.suffix in (".mp4", ".avi", ".gif") and found:
                images += crops(video, size, found[0], args.every)
        result = compare(images, args.repeats, args.min_face_score)
        print(json.dumps({"size": size, **result}))


if __name__ == "__main__":
    main()
