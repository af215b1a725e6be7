"""``readtheroom eval realdata CLIPS_DIR --detector model.skops --out DIR``: Stage I on
real labelled clips (labels CSV: clip,person,t_start_s,t_end_s,event)."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any


def register(sub: Any) -> None:
    parser: argparse.ArgumentParser = sub.add_parser(
        "realdata",
        help="Stage I on real labelled clips: hits on turns toward the camera, false alarms",
        description="Runs pose estimation and the head-pose stream (cached per clip and size "
        "in --cache-dir) and the gate on every labelled clip. Writes DIR/results.csv, summary.md, events.csv and "
        "traces/*.png (per-window probability per person).",
    )
    parser.add_argument("clips", help="folder of the clips (and of labels.csv by default)")
    parser.add_argument(
        "--detector",
        action="append",
        help="detector: a file from `readtheroom train`, or a registered detector name "
        "(default geometric); repeat to compare (NAME=SPEC names a column)",
    )
    parser.add_argument("--labels", help="labels CSV (default CLIPS/labels.csv)")
    parser.add_argument("--out", required=True, help="output folder")
    parser.add_argument(
        "--sizes",
        nargs="+",
        default=["native", "640x360"],
        help="frame sizes: native and/or WxH (fitted inside, aspect kept; default both)",
    )
    parser.add_argument(
        "--cache-dir",
        default=str(Path.home() / ".cache" / "readtheroom" / "realdata"),
        help="keypoints cache, one Parquet file per clip and size (default %(default)s)",
    )
    parser.add_argument("--backend", default="mediapipe", help="pose backend (default mediapipe)")
    parser.add_argument(
        "--head-pose",
        default="facemesh",
        help="head-pose estimator on each head crop, cached beside the keypoints "
        "(default %(default)s; 'none': the keypoints' head yaw only)",
    )
    from readtheroom.cli.run import add_pose_width_argument

    # 0: pose sees each size's own pixels, so "native" measures the detector on the
    # camera's resolution; `--pose-width 640` measures what `run` sees by default
    add_pose_width_argument(parser, default=0)
    from readtheroom.cli.run import add_body_fps_argument

    add_body_fps_argument(parser)
    parser.add_argument(
        "--pose-fps",
        type=float,
        default=0.0,
        metavar="HZ",
        help="pose on the frames `run --pose-fps` reads only (15: every other frame of a "
        "30 fps clip, as run by default; default: 0, every frame)",
    )
    parser.add_argument("--threshold", type=float, default=0.5, help="gaze probability threshold")
    parser.add_argument("--tolerance-s", type=float, default=0.5, help="label time tolerance")
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from readtheroom.cli.run import body_fps, pose_fps, pose_width
    from readtheroom.evaluation.realdata import evaluate_realdata, read_labels, write_realdata
    from readtheroom.stage1 import DEFAULT_DETECTOR, GateConfig, load_detector

    width = pose_width(args.pose_width)  # a bad flag fails before anything is read
    body = body_fps(args.body_fps)
    rate = pose_fps(args.pose_fps)
    detectors = {}
    for spec in args.detector or [DEFAULT_DETECTOR]:
        name, _, target = spec.rpartition("=") if "=" in spec else ("", "", spec)
        det = load_detector(target)
        detectors[name or Path(target).stem] = det
    first = next(iter(detectors.values()))
    config = GateConfig(fps=first.fps, window_s=first.window_s, threshold=args.threshold)
    labels = read_labels(args.labels or Path(args.clips) / "labels.csv")
    result = evaluate_realdata(
        args.clips,
        detectors,
        labels,
        sizes=args.sizes,
        cache_dir=args.cache_dir,
        config=config,
        backend=args.backend,
        tolerance_s=args.tolerance_s,
        head_pose=None if args.head_pose == "none" else args.head_pose,
        pose_width_px=width,
        body_fps=body,
        pose_fps=rate,
    )
    written = write_realdata(result, labels, args.out, config, args.tolerance_s)
    print(result)
    print(f"wrote {len(written)} file(s) to {args.out}")
    return 0
