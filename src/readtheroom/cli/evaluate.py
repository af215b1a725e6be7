"""``readtheroom eval {stage1,stage2,policies,decisions}``: one parent command, one module per kind."""

from __future__ import annotations

import argparse
import importlib
from typing import Any

# Each module exposes ``register(subparsers)`` like the top-level command modules.
EVAL_MODULES: tuple[str, ...] = (
    "eval_stage1",
    "eval_realdata",
    "eval_stage2",
    "eval_policies",
    "eval_decisions",
)


HELP = "evaluate a stage against annotations (stage1, stage2, policies, decisions)"


def register(sub: Any) -> None:
    parser: argparse.ArgumentParser = sub.add_parser("eval", help=HELP)
    kinds = parser.add_subparsers(dest="eval_kind", metavar="KIND", required=True)
    for name in EVAL_MODULES:
        importlib.import_module(f"readtheroom.cli.{name}").register(kinds)
