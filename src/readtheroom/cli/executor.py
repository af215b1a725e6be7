"""``--executor local|ray`` and the executors' options (``--ray-address``,
``--vlm-rpm`` ...), built from the registry like the other plug-in flags."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from readtheroom.executors import Executor, ResumedBatch

EXECUTOR_OPTIONS = "_executor_options"
RENAME = {
    "address": "--ray-address",
    "num_cpus": "--ray-cpus",
    "max_retries": "--ray-retries",
    "start_timeout_s": "--ray-start-timeout",
    "vlm_requests_per_min": "--vlm-rpm",  # requests per minute, as providers write quotas
}


def add_executor_arguments(parser: argparse.ArgumentParser) -> None:
    from readtheroom.cli.flags import add_option_flags, add_plugin_choice
    from readtheroom.executors import EXECUTORS
    from readtheroom.executors.base import DEFAULT_EXECUTOR

    add_plugin_choice(
        parser,
        "--executor",
        EXECUTORS,
        default=DEFAULT_EXECUTOR,
        what="where the recordings run, one task each: here, or on a Ray cluster (docs/scale.md)",
    )
    add_option_flags(parser, EXECUTORS, key=EXECUTOR_OPTIONS, rename=RENAME)


def executor_from_args(args: Any) -> Executor:
    """The chosen executor, built now: an unknown name, a bad option or a missing extra
    fails before any work starts, in one line."""
    from readtheroom.cli.flags import chosen_options
    from readtheroom.executors import EXECUTORS, create_executor

    options = chosen_options(args, EXECUTORS, args.executor, EXECUTOR_OPTIONS)
    return create_executor(args.executor, **options)


def requests_per_min(args: Any) -> float | None:
    """``--vlm-rpm`` as given (for a run that needs no executor: one recording)."""
    from readtheroom.cli.flags import chosen_options
    from readtheroom.executors import EXECUTORS

    options = chosen_options(args, EXECUTORS, args.executor, EXECUTOR_OPTIONS)
    rate = options.get("vlm_requests_per_min")
    return float(rate) if rate is not None else None


def spec_identity(spec: str | Path) -> str:
    """A detector (or model) as a resume stamp sees it: a file by where it is, its size
    and mtime; a registered name by its name."""
    from readtheroom.executors.resume import file_identity

    path = Path(spec)
    return json.dumps(file_identity(path), sort_keys=True) if path.is_file() else str(spec)


def report_batch(command: str, batch: ResumedBatch, out: Path) -> None:
    """What ran per recording: the summary line, each failure in one line on stderr
    (``OUT/failures.json`` lists them too, empty when none failed)."""
    from readtheroom.atomic import write_json

    write_json(
        out / "failures.json",
        [{"recording": key, "error": why} for key, why in batch.failures.items()],
    )
    for key, why in batch.failures.items():
        print(f"readtheroom {command}: {key}: error: {why}", file=sys.stderr)
    print(batch.summary())
