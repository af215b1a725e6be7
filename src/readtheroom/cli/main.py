"""``readtheroom`` entry point.

Each subcommand lives in its own module under ``readtheroom.cli`` and exposes ``HELP``
(its one-line summary) and ``register(subparsers)``, which adds its parser and sets
``func(args) -> int``. Only the command being run is registered in full (its flags come
from the plug-in registries, which import the stages); the others get their ``HELP``
line, so ``readtheroom --help`` imports no stage at all.
Any :class:`~readtheroom.errors.ReadTheRoomError` becomes one line on stderr and exit 2.
"""

from __future__ import annotations

import argparse
import gc
import importlib
import logging
import os
import sys
from collections.abc import Sequence

from readtheroom import __version__
from readtheroom.cli.config_file import FLAG as CONFIG_FLAG
from readtheroom.cli.config_file import HELP as CONFIG_HELP
from readtheroom.cli.config_file import apply_config_file, split_config_flag
from readtheroom.errors import ReadTheRoomError

# One module per subcommand, in the order of the pipeline.
COMMAND_MODULES: tuple[str, ...] = (
    "inspect",
    "simulate",
    "dataset",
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


def build_parser(command: str | None = None, *, full: bool = True) -> argparse.ArgumentParser:
    """The parser; with ``full=False`` only ``command`` (if any) gets its flags."""
    parser = argparse.ArgumentParser(
        prog="readtheroom",
        description="Social timing for service robots: preamble detectors gate VLM reasoning.",
    )
    parser.add_argument("--version", action="version", version=f"readtheroom {__version__}")
    parser.add_argument(
        "-v",
        "--verbose",
        action="count",
        default=0,
        help="more logging (-vv: debug, and what MediaPipe / TFLite print natively)",
    )
    # Read (and taken out of the arguments) by main() before parsing: it may follow the
    # command, and it sets the command's defaults. Here for --help.
    parser.add_argument(CONFIG_FLAG, metavar="FILE", help=CONFIG_HELP)
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for name in COMMAND_MODULES:
        module = importlib.import_module(f"readtheroom.cli.{name}")
        if full or _command_name(name) == command:
            module.register(sub)
        else:
            sub.add_parser(_command_name(name), help=module.HELP, add_help=False)
    return parser


def _command_name(module: str) -> str:
    return "eval" if module == "evaluate" else module


def _command_in(argv: Sequence[str]) -> str | None:
    """The subcommand of ``argv``: its first word that is not a global option (the
    global options take no value)."""
    return next((a for a in argv if not a.startswith("-")), None)


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    try:
        argv, config_file = split_config_flag(argv)
        parser = build_parser(_command_in(argv), full=False)
        if config_file is not None:
            apply_config_file(parser, argv, config_file)
    except ReadTheRoomError as err:
        print(f"readtheroom: error: {err}", file=sys.stderr)
        return 2
    args = parser.parse_args(argv)
    level = logging.WARNING - 10 * min(args.verbose, 2)
    logging.basicConfig(level=level, format="%(levelname)s %(name)s: %(message)s")
    if args.verbose >= 2:
        # readtheroom.perception.native_logs.SHOW_ENV, named here so --help imports no stage
        os.environ.setdefault("READTHEROOM_NATIVE_LOGS", "1")
    try:
        code = int(args.func(args) or 0)
    except ReadTheRoomError as err:
        print(f"readtheroom {args.command}: error: {err}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"readtheroom {args.command}: interrupted", file=sys.stderr)
        return 130
    return code


def console() -> None:
    """The ``readtheroom`` program: :func:`main`, then exit leaving the objects it made to
    the OS. The interpreter's exit would collect them first, every object at each of its
    passes: 0.3-0.6 s with pandas and MediaPipe loaded (bench/RESULTS.md, issue 17 session
    9). Everything a command writes is written and closed when ``main`` returns; objects
    still freed by their last reference (the modules' own) are as before."""
    code = main()
    gc.freeze()  # collections skip these from now on, the exit's too
    sys.exit(code)


if __name__ == "__main__":  # pragma: no cover
    console()
