"""``readtheroom dataset init FOLDER``: a dataset manifest for your own recordings."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

HELP = "make dataset.json for a folder of your own bags and videos (`dataset init FOLDER`)"


def register(sub: Any) -> None:
    parser: argparse.ArgumentParser = sub.add_parser("dataset", help=HELP)
    cmds = parser.add_subparsers(dest="dataset_cmd", metavar="CMD", required=True)
    init = cmds.add_parser(
        "init",
        help="find the bags and videos under FOLDER and write FOLDER/dataset.json",
        description="Each ROS 2 bag folder, ROS 1 .bag and video under FOLDER becomes an "
        "episode. Days come from dayN/ or YYYY-MM-DD/ folders when every recording sits in "
        "one, else from the recording's start (bag metadata, the video's creation time, "
        "else the file's modification time; UTC dates). The last quarter of the days (at "
        "least one) is the test split, so no day is in both. Then says what is missing "
        "and the next command to run.",
    )
    init.add_argument("folder", type=Path, help="the folder holding your recordings")
    init.add_argument(
        "--test-days",
        type=int,
        nargs="+",
        metavar="DAY",
        help="the test days (default: the last quarter of the days, at least one)",
    )
    init.add_argument("--force", action="store_true", help="replace an existing dataset.json")
    init.set_defaults(func=_init)


def _init(args: argparse.Namespace) -> int:
    import sys

    from readtheroom.formats.discover import init_dataset

    result = init_dataset(
        args.folder, force=args.force, test=set(args.test_days) if args.test_days else None
    )
    print(result)
    for s in result.skipped:
        print(f"readtheroom dataset: error: {args.folder / s.rel}: {s.reason}", file=sys.stderr)
    return 2 if result.skipped else 0
