"""``readtheroom eval policies DATASET_DIR --detector model.skops --out DIR``: every decision
policy x VLM gate on the test split (calibrated on train), against the simulator's truth."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any


def register(sub: Any) -> None:
    parser: argparse.ArgumentParser = sub.add_parser(
        "policies",
        help="policies (prompt, threshold, pomdp) x gates (preamble, voi, both) on the test split",
        description="Calibrate Stage II on the train split, then replay every policy x gate "
        "on the test split and write DIR/policies.json, calibration.json, policies.png and "
        "reliability.png. Stage II is the keypoint `heuristic` backend (no model, no clips). "
        "One task per episode (--executor); DIR/recordings/ keeps each one's streams (a rerun "
        "skips it), DIR/failures.json the failed ones (left out).",
    )
    parser.add_argument("dataset_dir", type=Path, help="a dataset folder (dataset.json)")
    from readtheroom.cli.run import add_detector_argument

    add_detector_argument(parser)
    parser.add_argument("--out", type=Path, required=True, help="output folder")
    parser.add_argument("--seed", type=int, default=0, help="Stage II sampling seed")
    from readtheroom.cli.flags import add_plugin_choice
    from readtheroom.stage2 import STRATEGIES

    add_plugin_choice(
        parser, "--strategy", STRATEGIES, default="consistency", what="Stage II strategy"
    )
    from readtheroom.decisions.costs import Costs  # numpy only: keeps --help quick

    defaults = Costs()
    for name, what in (
        ("r_hit", "reward of approaching an interactant"),
        ("c_intrude", "cost of approaching a person without intent"),
        ("c_miss", "cost of leaving an interactant"),
        ("c_probe", "cost of one 2 s probe step"),
        ("c_vlm", "cost of one Stage II call"),
    ):
        default = getattr(defaults, name)
        parser.add_argument(
            f"--{name.replace('_', '-')}", type=float, default=default, help=f"{what} ({default})"
        )
    from readtheroom.cli.executor import add_executor_arguments

    add_executor_arguments(parser)
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from readtheroom.cli.executor import executor_from_args, report_batch, spec_identity
    from readtheroom.decisions import Costs
    from readtheroom.evaluation.policies import evaluate_dataset

    costs = Costs(args.r_hit, args.c_intrude, args.c_miss, args.c_probe, args.c_vlm)
    executor = executor_from_args(args)  # a missing extra fails before any work
    try:
        result = evaluate_dataset(
            args.dataset_dir,
            args.detector,
            args.out,
            costs,
            seed=args.seed,
            strategy=args.strategy,
            executor=executor,
            resume_dir=args.out / "recordings",  # each episode's streams: a rerun skips it
            detector_id=spec_identity(args.detector),
        )
    finally:
        executor.close()
    print(result)
    if result.recordings is not None:  # a failed episode is left out, as a bad one was
        report_batch("eval policies", result.recordings, args.out)
    print(f"wrote {args.out / 'policies.json'}, calibration.json, policies.png, reliability.png")
    return 0
