"""``readtheroom train DATASET_DIR --out model.skops``: fit the gaze-shift detector."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any


def register(sub: Any) -> None:
    parser: argparse.ArgumentParser = sub.add_parser(
        "train",
        help="train the Stage I gaze-shift detector on a dataset's annotations",
        description="Five-fold cross-validated grid search on the training days (F1), "
        "evaluated once on the test days. Needs only keypoints and annotations. Writes the "
        "model (skops, recording what it was trained on) and its metrics beside it "
        "(MODEL.metrics.json).",
    )
    parser.add_argument(
        "dataset",
        nargs="+",
        help="dataset folder(s) with dataset.json; several are pooled (e.g. your own "
        "annotated recordings and a simulated set), each split by its own days",
    )
    parser.add_argument("--out", required=True, help="model file to write (.skops)")
    parser.add_argument(
        "--grid",
        choices=("small", "large", "tiny"),
        default="small",
        help="hyper-parameter grid: small (8 settings, default), large (108), tiny (tests)",
    )
    parser.add_argument("--folds", type=int, default=5, help="cross-validation folds")
    parser.add_argument(
        "--extra-negatives",
        type=int,
        default=3,
        help="random preamble-free windows per positive, beyond the one just before it "
        "(default 3; 0: the paper's set exactly)",
    )
    parser.add_argument(
        "--paper-features",
        action="store_true",
        help="the paper's 21 velocity statistics only, without the direction features "
        "(with --extra-negatives 0: the paper's training exactly)",
    )
    parser.add_argument("--train-days", type=int, nargs="+", help="default: the train split")
    parser.add_argument("--test-days", type=int, nargs="+", help="default: the test split")
    parser.add_argument("--jobs", type=int, default=None, help="parallel grid-search fits")
    parser.add_argument("--seed", type=int, default=0)
    parser.set_defaults(func=run)


def metrics_path(model: Path) -> Path:
    return model.with_name(model.stem + ".metrics.json")


def run(args: argparse.Namespace) -> int:
    from readtheroom.atomic import write_json
    from readtheroom.stage1 import train_detector

    result = train_detector(
        args.dataset,
        grid=args.grid,
        train_days=args.train_days,
        test_days=args.test_days,
        folds=args.folds,
        extra_negatives=args.extra_negatives,
        n_jobs=args.jobs,
        seed=args.seed,
        paper_features=args.paper_features,
    )
    out = Path(args.out)
    result.detector.save(out, extra={"val_f1": result.metrics["val_f1"], "metrics": result.metrics})
    write_json(metrics_path(out), result.metrics)
    print(result)
    print(f"detector: {result.detector.describe()}")
    print(f"wrote {out} and {metrics_path(out)}")
    return 0
