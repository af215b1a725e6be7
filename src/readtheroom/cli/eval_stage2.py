"""``readtheroom eval stage2 RUN_DIR [RUN_DIR ...] [--annotations A]``: Stage II metrics."""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path
from typing import Any

from readtheroom.atomic import write_json


def register(sub: Any) -> None:
    parser: argparse.ArgumentParser = sub.add_parser(
        "stage2",
        help="Stage II metrics (log accuracy, action accuracy, invented behaviours, deferrals)",
        description="Score a run's Stage II calls from the expert's review verdicts and, "
        "where they are missing, against ground-truth annotations. Several runs (e.g. one "
        "per prompting strategy) give one table.",
    )
    parser.add_argument(
        "run_dirs", type=Path, nargs="+", metavar="RUN_DIR", help="--out folder(s) of a run"
    )
    parser.add_argument(
        "--annotations",
        type=Path,
        help="annotations CSV to judge against (default: the run's dataset annotations)",
    )
    parser.add_argument(
        "--out",
        type=Path,
        help="metrics JSON (default RUN_DIR/metrics_stage2.json; required for several runs)",
    )
    parser.add_argument("--no-report", action="store_true", help="do not rewrite report.html")
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from readtheroom.errors import ConfigError
    from readtheroom.evaluation.report import write_report
    from readtheroom.evaluation.rundir import load_run
    from readtheroom.evaluation.stage2 import (
        GroundTruth,
        score_run,
        stage2_metrics,
        summarize,
        truth_source,
    )
    from readtheroom.evaluation.verdicts import VERDICTS_DB, VerdictStore

    if len(args.run_dirs) > 1 and args.out is None:
        raise ConfigError("eval stage2: several runs need --out for the combined metrics JSON")
    scores = []
    sources = set()
    for path in args.run_dirs:
        rd = load_run(path)
        store = VerdictStore(rd.root) if (rd.root / VERDICTS_DB).is_file() else None
        truth = GroundTruth.for_run(rd, args.annotations)
        mine = score_run(rd, store, truth)
        if len(args.run_dirs) > 1:  # keys are only unique within a run: prefix the path given
            mine = [dataclasses.replace(s, key=f"{path}:{s.key}") for s in mine]
        scores.extend(mine)
        sources.add(truth_source(store, truth))
        if not args.no_report:
            print(f"wrote {write_report(rd, stage2_metrics(rd, store, truth))}")
    metrics = summarize(scores, " / ".join(sorted(sources)))
    out = args.out or load_run(args.run_dirs[0]).root / "metrics_stage2.json"
    write_json(out, metrics.to_dict())
    print(
        f"Stage II metrics of {', '.join(map(str, args.run_dirs))} (judged by {metrics.truth_source})"
    )
    print(metrics)
    print(f"wrote {out}")
    return 0
