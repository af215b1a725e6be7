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
        "reliability.png. Stage II is the keypoint `heuristic` backend (no model, no clips).",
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
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from readtheroom.decisions import Costs
    from readtheroom.evaluation.policies import evaluate_dataset

    costs = Costs(args.r_hit, args.c_intrude, args.c_miss, args.c_probe, args.c_vlm)
    result = evaluate_dataset(
        args.dataset_dir, args.detector, args.out, costs, seed=args.seed, strategy=args.strategy
    )
    print(result)
    print(f"wrote {args.out / 'policies.json'}, calibration.json, policies.png, reliability.png")
    return 0
