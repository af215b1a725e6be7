"""``readtheroom`` entry point.

Each subcommand lives in its own module under ``readtheroom.cli`` and exposes
``register(subparsers)``, which adds its parser and sets ``func(args) -> int``.
Any :class:`~readtheroom.errors.ReadTheRoomError` becomes one line on stderr and exit 2.
"""

from __future__ import annotations

import argparse
import importlib
import logging
import sys
from collections.abc import Sequence

from readtheroom import __version__
from readtheroom.errors import ReadTheRoomError

# One module per subcommand, in the order of the pipeline.
COMMAND_MODULES: tuple[str, ...] = (
    "inspect",
    "simulate",
    "keypoints",
    "train",
    "detect",
    "evaluate",
    "annotations",
    "review",
    "export",
    "reason",
    "run",
    "demo",
    "ros2",
)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="readtheroom",
        description="Social timing for service robots: preamble detectors gate VLM reasoning.",
    )
    parser.add_argument("--version", action="version", version=f"readtheroom {__version__}")
    parser.add_argument(
        "-v", "--verbose", action="count", default=0, help="more logging (-vv: debug)"
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for name in COMMAND_MODULES:
        module = importlib.import_module(f"readtheroom.cli.{name}")
        module.register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    level = logging.WARNING - 10 * min(args.verbose, 2)
    logging.basicConfig(level=level, format="%(levelname)s %(name)s: %(message)s")
    try:
        code = int(args.func(args) or 0)
    except ReadTheRoomError as err:
        print(f"readtheroom {args.command}: error: {err}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"readtheroom {args.command}: interrupted", file=sys.stderr)
        return 130
    return code


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
