"""``readtheroom train [detector] DATASET_DIR --out model.skops``: fit the gaze-shift
detector; ``readtheroom train decisions DATASET_DIR --detector model.skops --out
decision_model.json``: fit the decision model (what ``run --decision-model`` reads)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

HELP = "train the Stage I gaze-shift detector (or, `train decisions`, the decision model)"
WHAT = ("detector", "decisions")


def register(sub: Any) -> None:
    parser: argparse.ArgumentParser = sub.add_parser(
        "train",
        usage="readtheroom train [detector | decisions] DATASET [DATASET ...] --out FILE [options]",
        help=HELP,
        description="`train DATASET [DATASET ...]` (or `train detector ...`): five-fold "
        "cross-validated grid search on the training days (F1), evaluated once on the test "
        "days. Needs only keypoints and annotations. Several datasets are pooled (e.g. your "
        "own annotated recordings and a simulated set), each split by its own days. Writes "
        "the model (skops, recording what it was trained on) and its metrics beside it "
        "(MODEL.metrics.json). `train decisions DATASET --detector "
        "MODEL`: fit the decision model (calibrators, sensors, transitions) on the train "
        "split's Stage II answers (the keypoint heuristic) and write decision_model.json.",
    )
    parser.add_argument(
        "dataset",
        nargs="+",
        metavar="DATASET",
        help="[detector | decisions] then dataset folder(s) with dataset.json",
    )
    parser.add_argument("--out", required=True, help="file to write (.skops, or .json)")
    parser.add_argument(
        "--detector", type=Path, help="decisions: the Stage I gaze model (.skops) to run"
    )
    parser.add_argument(
        "--strategy", default="consistency", help="decisions: Stage II strategy (consistency)"
    )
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
    from readtheroom.errors import ConfigError

    # A leading `detector` or `decisions` names what to train; the rest are datasets.
    what = args.dataset[0] if args.dataset[0] in WHAT else "detector"
    datasets = args.dataset[1:] if args.dataset[0] in WHAT else args.dataset
    if not datasets:
        raise ConfigError(f"train {what}: give a DATASET folder")
    if what == "decisions":
        if len(datasets) > 1:
            raise ConfigError("train decisions: give one DATASET folder")
        return _train_decisions(args, datasets[0])
    return _train_detector(args, datasets)


def _train_decisions(args: argparse.Namespace, dataset: str) -> int:
    from readtheroom.atomic import write_json
    from readtheroom.decisions import fit_decision_model
    from readtheroom.errors import ConfigError
    from readtheroom.evaluation.streams import split_streams

    if args.detector is None:
        raise ConfigError("train decisions: pass --detector MODEL (the Stage I gaze model)")
    streams, sequences = split_streams(
        dataset, args.detector, "train", seed=args.seed, strategy=args.strategy
    )
    fitted = fit_decision_model(streams, sequences)
    out = Path(args.out)
    write_json(out, fitted.model.to_dict())
    print(
        f"decision model from {len(streams)} train people "
        f"(calibrator {fitted.calibration.get('calibrator')}, "
        f"{fitted.calibration.get('train_clips')} clips) -> {out}"
    )
    return 0


def _train_detector(args: argparse.Namespace, datasets: list[str]) -> int:
    from readtheroom.atomic import write_json
    from readtheroom.stage1 import train_detector

    result = train_detector(
        datasets if len(datasets) > 1 else datasets[0],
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
    from readtheroom.stage1.detectors import mixed_body_rates

    mixed = mixed_body_rates(result.metrics.get("body_fps", []))
    if mixed:
        print(f"readtheroom train: {mixed}", file=sys.stderr)
    return 0
