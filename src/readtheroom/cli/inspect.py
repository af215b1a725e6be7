"""``readtheroom inspect RECORDING... [--json]``: what a recording holds and what we read."""

from __future__ import annotations

import argparse
import json
import sys
from typing import Any

HELP = "describe bags and videos: topics, types, counts, rates, streams used"


def register(sub: Any) -> None:
    parser = sub.add_parser(
        "inspect",
        help=HELP,
        description=(
            "Describe ROS 2 / ROS 1 bags and videos: topics, message types, counts, duration, "
            "rates, and which streams the pipeline reads. A folder is searched for recordings."
        ),
    )
    parser.add_argument("recordings", nargs="+", metavar="RECORDING", help="bag, video or folder")
    parser.add_argument("--json", action="store_true", help="print one JSON document")
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from readtheroom.recordings.inspect import inspect_recordings

    failed = 0
    reports: list[dict[str, Any]] = []
    for result in inspect_recordings(args.recordings):
        if result.error is not None:
            failed += 1
            print(f"readtheroom inspect: error: {result.error}", file=sys.stderr)
            continue
        assert result.info is not None
        if args.json:
            reports.append(result.info.to_dict())
        else:
            print(result.info)
            print()
    if args.json:
        print(json.dumps(reports, indent=2))
    return 2 if failed else 0
