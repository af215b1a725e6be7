"""``--executor local|ray`` and the executors' options (``--ray-address``,
``--vlm-rpm`` ...), built from the registry like the other plug-in flags."""

from __future__ import annotations

import argparse
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from readtheroom.executors import Executor

EXECUTOR_OPTIONS = "_executor_options"
RENAME = {
    "address": "--ray-address",
    "num_cpus": "--ray-cpus",
    "max_retries": "--ray-retries",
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
