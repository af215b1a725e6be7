"""``readtheroom eval decisions RUN_DIR [RUN_DIR ...]``: what runs did per person."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any


def register(sub: Any) -> None:
    parser: argparse.ArgumentParser = sub.add_parser(
        "decisions",
        help="score a run's per-person decisions (intrusions, misses, calls) against intents",
        description="Read the decisions a `readtheroom run` over a dataset wrote and score "
        "them per person against the dataset's intents: the first Approach or Leave is the "
        "robot's decision, none is a Leave. The end-to-end check of `eval policies`.",
    )
    parser.add_argument("run_dirs", type=Path, nargs="+", metavar="RUN_DIR")
    parser.add_argument(
        "--dataset", type=Path, help="dataset folder (default: the one run.json names)"
    )
    parser.add_argument("--out", type=Path, help="write the scores as JSON here")
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from readtheroom.atomic import write_json
    from readtheroom.evaluation.run_decisions import score_run_decisions

    head = "| run | people | VLM calls (to decision / all) | accuracy | intrusions | misses | int.+miss | undecided |"
    lines = [head, "|" + "---|" * 8]
    out = {}
    for path in args.run_dirs:
        s = score_run_decisions(path, args.dataset)
        out[str(path)] = s.to_dict()
        lines.append(
            f"| {path} | {s.people} | {s.vlm_calls} / {s.vlm_calls_total} | {s.accuracy:.3f} | "
            f"{s.intrusions} | {s.misses} | {s.errors} | {s.undecided} |"
        )
    print("\n".join(lines))
    if args.out is not None:
        write_json(args.out, out)
        print(f"wrote {args.out}")
    return 0
