"""Training the gaze-shift detector as the paper does: split by whole days, five-fold
cross-validated grid search on the training days optimising F1, one evaluation on the
held-out days."""

from __future__ import annotations

import logging
import os
import time
from collections.abc import Collection, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from sklearn.metrics import accuracy_score, confusion_matrix, f1_score, roc_auc_score
from sklearn.model_selection import GridSearchCV, StratifiedKFold

from readtheroom.errors import StageOneError
from readtheroom.formats.manifest import Dataset, read_dataset
from readtheroom.stage1.config import GateConfig
from readtheroom.stage1.dataset import (
    TrainingSet,
    body_rates,
    build_training_set,
    head_pose_rows,
)
from readtheroom.stage1.detector import GazeShiftDetector
from readtheroom.stage1.detectors import Detector

log = logging.getLogger(__name__)

# The paper's best (0.1, 7, 100, 8) is in both grids.
SMALL_GRID: dict[str, list[Any]] = {
    "learning_rate": [0.05, 0.1],
    "max_depth": [3, 7],
    "max_iter": [100],
    "min_samples_leaf": [8, 20],
}
LARGE_GRID: dict[str, list[Any]] = {
    "learning_rate": [0.03, 0.1, 0.3],
    "max_depth": [3, 5, 7, None],
    "max_iter": [50, 100, 200],
    "min_samples_leaf": [4, 8, 20],
}
# Beyond the paper's "2 s before each preamble" negatives, this many random preamble-free
# windows of the same person per positive. With the paper's rule alone the detector
# learns "still head = gaze shift" (the 2 s before a preamble are busy ones) and fires on
# people who simply face the robot; see docs/stage1.md. 0 gives the paper's set exactly.
DEFAULT_EXTRA_NEGATIVES = 3

# For tests and smoke runs only.
TINY_GRID: dict[str, list[Any]] = {
    "learning_rate": [0.1],
    "max_depth": [3, 7],
    "max_iter": [20],
    "min_samples_leaf": [8],
}
GRIDS = {"small": SMALL_GRID, "large": LARGE_GRID, "tiny": TINY_GRID}


@dataclass(frozen=True)
class TrainResult:
    detector: GazeShiftDetector
    metrics: dict[str, Any]

    def __str__(self) -> str:
        m = self.metrics
        (tn, fp), (fn, tp) = m["confusion_matrix"]
        return (
            f"best {m['best_params']}  (train {m['n_train']} windows, test {m['n_test']})\n"
            f"validation F1 {m['val_f1']:.3f}   test F1 {m['test_f1']:.3f}   "
            f"accuracy {m['test_accuracy']:.3f}   ROC AUC {m['test_auc']:.3f}\n"
            f"confusion [[tn fp] [fn tp]] = [[{tn} {fp}] [{fn} {tp}]]"
        )


def split_days(dataset: Dataset) -> tuple[list[int], list[int]]:
    train = sorted({e.day for e in dataset.split("train")})
    test = sorted({e.day for e in dataset.split("test")})
    return train, test


def classifier_metrics(detector: Detector, test: TrainingSet) -> dict[str, Any]:
    if len(test) == 0:
        return {
            "test_f1": float("nan"),
            "test_accuracy": float("nan"),
            "test_auc": float("nan"),
            "confusion_matrix": [[0, 0], [0, 0]],
            "n_test": 0,
        }
    proba = detector.predict_proba(test.X)[:, 1]
    pred = (proba >= 0.5).astype(int)
    auc = float(roc_auc_score(test.y, proba)) if len(np.unique(test.y)) == 2 else float("nan")
    cm = confusion_matrix(test.y, pred, labels=[0, 1])
    return {
        "test_f1": float(f1_score(test.y, pred, zero_division=0)),
        "test_accuracy": float(accuracy_score(test.y, pred)),
        "test_auc": auc,
        "confusion_matrix": [[int(v) for v in r] for r in cm],
        "n_test": len(test),
    }


DatasetLike = Dataset | str | os.PathLike[str]


def _datasets(dataset: DatasetLike | Sequence[DatasetLike]) -> list[Dataset]:
    many = (
        list(dataset)
        if isinstance(dataset, Sequence) and not isinstance(dataset, (str, Dataset))
        else [dataset]
    )
    if not many:
        raise StageOneError("train_detector: no dataset given")
    return [d if isinstance(d, Dataset) else read_dataset(d) for d in many]


def train_detector(
    dataset: DatasetLike | Sequence[DatasetLike],
    config: GateConfig | None = None,
    grid: Mapping[str, Sequence[Any]] | str = "small",
    train_days: Collection[int] | None = None,
    test_days: Collection[int] | None = None,
    folds: int = 5,
    extra_negatives: int = DEFAULT_EXTRA_NEGATIVES,
    n_jobs: int | None = None,
    seed: int = 0,
    paper_features: bool = False,
) -> TrainResult:
    """Grid search on the training days, refit on all of them, score the test days.

    Several datasets (simulated and real recordings, each with its own manifest) are
    pooled: each keeps its own day split (``train_days``/``test_days`` apply to every
    one of them), so no day of any dataset is both trained and tested on.
    ``metrics["trained_on"]`` records each dataset's path, episodes, days and windows,
    and the keypoint rows with a head pose; ``metrics["head_pose_fraction"]`` pools them.
    """
    datasets = _datasets(dataset)
    cfg = config or GateConfig()
    if isinstance(grid, str):
        if grid not in GRIDS:
            raise StageOneError(f"unknown grid {grid!r}; choose one of {', '.join(GRIDS)}")
        grid = GRIDS[grid]
    t0 = time.perf_counter()
    trains: list[TrainingSet] = []
    tests: list[TrainingSet] = []
    trained_on: list[dict[str, Any]] = []
    skipped = 0
    posed_rows = keypoint_rows = 0
    rates: set[float] = set()
    for ds in datasets:
        d_train, d_test = split_days(ds)
        tr_days = sorted(train_days) if train_days is not None else d_train
        te_days = sorted(test_days) if test_days is not None else d_test
        full = build_training_set(
            ds, cfg, days=set(tr_days) | set(te_days), extra_negatives=extra_negatives, seed=seed
        )
        # The test windows follow the paper's protocol whatever the training used: each
        # preamble and the 2 s before it, so the classifier figures stay comparable.
        tr, te = full.select(tr_days), full.select(te_days, extra=False)
        trains.append(tr)
        tests.append(te)
        skipped += full.skipped
        posed, rows = head_pose_rows(ds, [e for e in ds.episodes if e.day in set(tr_days)])
        posed_rows += posed
        keypoint_rows += rows
        rates.update(body_rates(ds, [e for e in ds.episodes if e.day in set(tr_days)]))
        trained_on.append(
            {
                "path": str(ds.root),
                "episodes": sum(1 for e in ds.episodes if e.day in set(tr_days)),
                "days": tr_days,
                "test_days": te_days,
                "windows": len(tr),
                "positives": int(tr.y.sum()),
                "head_pose_rows": posed,
                "keypoint_rows": rows,
            }
        )
    train, test = TrainingSet.concat(trains), TrainingSet.concat(tests)
    # a detector trained on ear yaw scores face-mesh turns differently (and the reverse):
    # recorded so detect and run can say when the keypoints they make differ
    head_pose_fraction = posed_rows / keypoint_rows if keypoint_rows else 0.0
    roots = ", ".join(str(d.root) for d in datasets)
    if len(np.unique(train.y)) < 2 or min(np.bincount(train.y)) < folds:
        raise StageOneError(
            f"{roots}: the training days give {len(train)} window(s) "
            f"({int(train.y.sum())} positive); need at least {folds} of each class"
        )
    base = GazeShiftDetector(
        fps=cfg.fps, window_s=cfg.window_s, random_state=seed, paper_features=paper_features
    )
    search = GridSearchCV(
        base,
        {k: list(v) for k, v in grid.items()},
        scoring="f1",
        cv=StratifiedKFold(folds, shuffle=True, random_state=seed),
        n_jobs=n_jobs,
        refit=True,
    )
    search.fit(train.X, train.y)
    det: GazeShiftDetector = search.best_estimator_
    metrics: dict[str, Any] = {
        "val_f1": float(search.best_score_),
        **classifier_metrics(det, test),
        "best_params": {k: search.best_params_[k] for k in sorted(search.best_params_)},
        "grid_size": len(search.cv_results_["params"]),
        "folds": folds,
        "n_train": len(train),
        "train_positives": int(train.y.sum()),
        "extra_negatives": extra_negatives,
        "test_positives": int(test.y.sum()),
        "skipped_intervals": skipped,
        "train_days": trained_on[0]["days"],
        "test_days": trained_on[0]["test_days"],
        "trained_on": trained_on,
        "head_pose_fraction": head_pose_fraction,
        # the body rates its keypoints were made at (run and detect warn at another one)
        "body_fps": sorted(rates),
        "fit_seconds": round(time.perf_counter() - t0, 2),
    }
    # kept with the model (saved in its file's metadata; describe() prints it)
    det.metadata_ = {
        **det.metadata(),
        "trained_on": trained_on,
        "extra_negatives": extra_negatives,
        "head_pose_fraction": head_pose_fraction,
        "body_fps": sorted(rates),
    }
    log.info("trained gaze-shift detector: %s", metrics)
    return TrainResult(det, metrics)
