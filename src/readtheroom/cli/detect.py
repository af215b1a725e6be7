"""``readtheroom detect RECORDING --detector model.skops --out events.jsonl``: Stage I events."""

from __future__ import annotations

import argparse
import sys
from collections import Counter
from pathlib import Path
from typing import Any

HELP = "run the Stage I gate over a recording: gaze-shift and proxemic events"


def register(sub: Any) -> None:
    from readtheroom.cli.run import (
        add_body_fps_argument,
        add_detector_argument,
        add_pose_argument,
        add_pose_width_argument,
    )

    parser: argparse.ArgumentParser = sub.add_parser(
        "detect",
        help=HELP,
        description="Without --keypoints, runs perception (the --pose backend) first.",
    )
    parser.add_argument("recording", help="bag or video")
    from readtheroom.stage1.detectors import DEFAULT_DETECTOR

    add_detector_argument(
        parser,
        default=DEFAULT_DETECTOR,
        help="detector: a file from `readtheroom train`, or a registered name (default "
        "%(default)s: training-free, the better one on real footage; docs/stage1.md)",
    )
    pose = parser.add_mutually_exclusive_group()
    add_pose_argument(pose, default=None)
    pose.add_argument("--keypoints", help="keypoints Parquet of the recording (skips perception)")
    add_pose_width_argument(parser)
    add_body_fps_argument(parser)
    parser.add_argument("--out", required=True, help="events JSONL to write")
    parser.add_argument("--threshold", type=float, default=0.5, help="gaze probability threshold")
    parser.add_argument("--near-m", type=float, default=1.2, help="proxemic entry distance")
    parser.add_argument("--far-m", type=float, default=4.0, help="ignore people beyond this")
    parser.add_argument(
        "--merge-s", type=float, default=1.0, help="merge triggers closer than this"
    )
    parser.add_argument("--min-conf", type=float, default=0.0, help="keypoint confidence floor")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from readtheroom.atomic import write_jsonl
    from readtheroom.formats import read_keypoints
    from readtheroom.stage1 import GateConfig, detect_events, load_detector

    keypoints = read_keypoints(args.keypoints) if args.keypoints else None
    if args.keypoints and not Path(args.recording).exists():
        from readtheroom.errors import RecordingError

        # the events are named after it and clips are cut from it later
        raise RecordingError(
            f"{args.recording}: recording not found; give the recording the keypoints came from"
        )
    from readtheroom.cli.startup import startup_line
    from readtheroom.perception import DEFAULT_BACKEND

    detector = load_detector(str(args.detector))  # before perception, which takes long
    print(f"detector: {detector.describe()}")
    pose = args.pose or DEFAULT_BACKEND
    from readtheroom.cli.run import body_fps
    from readtheroom.perception.head_pose import body_rate, default_estimator

    body = body_rate(default_estimator(pose), body_fps(args.body_fps))  # as run's
    line = startup_line(
        "detect",
        Path(args.recording),
        pose=pose,
        detector=Path(args.detector).name,
        keypoints=Path(args.keypoints) if args.keypoints else None,
        has_distance=None if keypoints is None else bool(keypoints["distance_m"].notna().any()),
        body_fps=body,
    )
    print(line, file=sys.stderr)
    warn_head_pose_mismatch("detect", detector, pose, keypoints)
    made_at = body if keypoints is None else keypoints.attrs.get("body_fps")
    warn_body_rate_mismatch("detect", detector, made_at)
    if keypoints is None:
        from readtheroom.cli.run import pose_width
        from readtheroom.perception import extract_keypoints

        keypoints = extract_keypoints(
            args.recording,
            pose,
            progress=not args.no_progress,
            width_px=pose_width(args.pose_width),
            head_pose=default_estimator(pose),  # mediapipe: the face mesh
            body_fps=body,
        )
    config = GateConfig(
        fps=detector.fps,
        window_s=detector.window_s,
        threshold=args.threshold,
        near_m=args.near_m,
        far_m=args.far_m,
        merge_s=args.merge_s,
        min_conf=args.min_conf,
    )
    from readtheroom.recordings import recording_name

    events = detect_events(keypoints, detector, config, recording=recording_name(args.recording))
    write_jsonl(args.out, (e.to_dict() for e in events))
    kinds = Counter(e.kind.value for e in events)
    print(
        f"{len(events)} event(s) ({kinds.get('gaze', 0)} gaze, {kinds.get('proxemic', 0)} "
        f"proxemic) for {keypoints['track_id'].nunique()} track(s); wrote {args.out}"
    )
    for e in events:
        print(
            f"  {e.t_trigger_s:7.2f} s  person {e.track_id:<3} {e.kind.value:<8} score {e.score:.2f}"
        )
    return 0


def warn_head_pose_mismatch(command: str, detector: Any, pose: str, keypoints: Any) -> None:
    """One stderr line when the detector's training keypoints and these (a table, or
    None: what ``pose`` makes) differ in the head-pose stream
    (stage1.detectors.head_pose_mismatch)."""
    from readtheroom.formats.keypoints import rows_with_head_pose
    from readtheroom.perception.head_pose import default_estimator
    from readtheroom.stage1.detectors import head_pose_mismatch

    with_head_pose = (
        default_estimator(pose) is not None
        if keypoints is None
        else rows_with_head_pose(keypoints) > 0
    )
    mismatch = head_pose_mismatch(detector, with_head_pose)
    if mismatch:
        print(f"readtheroom {command}: {mismatch}", file=sys.stderr)


def warn_body_rate_mismatch(command: str, detector: Any, body_fps: Any) -> None:
    """One stderr line when the detector's training keypoints were made at another body
    rate than ``body_fps``, these keypoints' (the rate pose will run at, or the one a
    keypoints file records; None: unknown) (stage1.detectors.body_rate_mismatch)."""
    from readtheroom.stage1.detectors import body_rate_mismatch

    rate = body_fps if isinstance(body_fps, (int, float)) else None
    mismatch = body_rate_mismatch(detector, rate)
    if mismatch:
        print(f"readtheroom {command}: {mismatch}", file=sys.stderr)
