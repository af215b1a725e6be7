"""``readtheroom export RUN_DIR --to mcap|rerun OUT``: a run for Foxglove or Rerun."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

HELP = "export a run to a ROS 2 MCAP (Foxglove) or a Rerun .rrd"


def register(sub: Any) -> None:
    from readtheroom.export import EXPORTERS

    p: argparse.ArgumentParser = sub.add_parser(
        "export",
        help=HELP,
        description="One episode of a run: frames, per-person boxes and COCO-17 keypoints, "
        "gaze probability and distance per person, triggers, VLM answers and decisions "
        "(docs/export.md).",
    )
    p.add_argument("run_dir", type=Path, help="the --out folder of `readtheroom run`")
    p.add_argument("out", type=Path, help="file to write (OUT.mcap or OUT.rrd)")
    p.add_argument("--to", dest="target", required=True, choices=EXPORTERS.names())
    p.add_argument("--episode", help="episode of a dataset run (required when it has several)")
    p.add_argument(
        "--recording", type=Path, help="the run's recording (default: from the run's dataset)"
    )
    p.add_argument(
        "--keypoints", type=Path, help="keypoints Parquet (default: from the run's dataset)"
    )
    p.add_argument(
        "--model", type=Path, help="gaze-shift detector (.skops), for the gaze probability"
    )
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from readtheroom.export import export_run

    result = export_run(
        args.run_dir,
        args.target,
        args.out,
        episode=args.episode,
        recording=args.recording,
        keypoints=args.keypoints,
        model=args.model,
    )
    print(result)
    return 0
