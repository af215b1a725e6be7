"""``readtheroom eval stage1 DATASET_DIR --detector model.skops --out DIR [--executor ray]``:
one task per episode (Stage I, the baseline, the scoring), then the metrics here."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any


def register(sub: Any) -> None:
    parser: argparse.ArgumentParser = sub.add_parser(
        "stage1",
        help="Stage I against the paper's baselines on the test split",
        description="Writes DIR/metrics.json, episodes.csv, comparison.md, events_*.jsonl "
        "and the figures baselines.png, preamble_distances.png, glance_velocities.png; "
        "DIR/recordings/ keeps each episode's share (a rerun skips it), DIR/failures.json the "
        "failed ones.",
    )
    parser.add_argument("dataset", help="dataset folder (with dataset.json)")
    from readtheroom.cli.run import add_detector_argument

    add_detector_argument(parser)
    parser.add_argument("--out", required=True, help="output folder")
    parser.add_argument("--split", default="test", help="episodes to evaluate (default test)")
    parser.add_argument("--threshold", type=float, default=0.5, help="gaze probability threshold")
    parser.add_argument("--tolerance-s", type=float, default=1.0, help="timing tolerance")
    from readtheroom.cli.executor import add_executor_arguments

    add_executor_arguments(parser)
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from readtheroom.cli.executor import executor_from_args, report_batch, spec_identity
    from readtheroom.evaluation.stage1 import evaluate_stage1, write_stage1
    from readtheroom.executors import BatchFailedError
    from readtheroom.formats import read_dataset
    from readtheroom.stage1 import GateConfig, load_detector

    executor = executor_from_args(args)  # a missing extra fails before any work
    detector = load_detector(str(args.detector))
    print(f"detector: {detector.describe()}")
    dataset = read_dataset(args.dataset)
    config = GateConfig(fps=detector.fps, window_s=detector.window_s, threshold=args.threshold)
    out = Path(args.out)
    try:
        result = evaluate_stage1(
            dataset,
            detector,
            config,
            args.split,
            args.tolerance_s,
            executor=executor,
            resume_dir=out / "recordings",  # each episode's share: a rerun skips it
            detector_id=spec_identity(args.detector),
        )
    except BatchFailedError as err:
        report_batch("eval stage1", err.batch, out)
        raise
    finally:
        executor.close()
    if result.recordings is not None:
        report_batch("eval stage1", result.recordings, out)
    written = write_stage1(result, args.out, dataset, detector, config)
    print(result)
    print(f"wrote {len(written)} file(s) to {args.out}")
    return 0
