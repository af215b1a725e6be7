"""The gaze-shift detector: a scikit-learn estimator around HistGradientBoostingClassifier.

Hyper-parameter defaults are the paper's best (learning rate 0.1, depth 7, 100
iterations, 8 samples per leaf). Early stopping is off so ``max_iter`` means what the
paper reports.

For binary problems the fitted trees are also packed into flat numpy arrays and walked
for all rows at once (:class:`PackedForest`): scikit-learn's predictor costs about a
millisecond per call whatever the batch size, which is the whole per-frame budget of the
streaming gate. The packed walk follows the same rule as scikit-learn's (``x <= threshold``
goes left, NaN follows ``missing_go_to_left``) and sums the trees in the same order.

Models are saved with skops (no pickle), with metadata: feature version, fps, window
length, scikit-learn version. :meth:`GazeShiftDetector.load` refuses a file written for
another feature version, naming the file and the fix.
"""

from __future__ import annotations

import logging
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
import sklearn
from scipy.special import expit
from sklearn.base import BaseEstimator, ClassifierMixin
from sklearn.ensemble import HistGradientBoostingClassifier
from sklearn.utils.multiclass import check_classification_targets
from sklearn.utils.validation import check_is_fitted, validate_data
from threadpoolctl import threadpool_limits

from readtheroom.atomic import atomic_open
from readtheroom.errors import NotFittedError, StageOneError
from readtheroom.stage1.features import FEATURE_NAMES, FEATURE_VERSION, N_PAPER

log = logging.getLogger(__name__)

# Types a detector file may contain beyond skops' defaults; anything else is refused.
_TRUSTED = frozenset({"sklearn.ensemble._hist_gradient_boosting.predictor.TreePredictor"})


def _check_payload(path: Path, payload: Any) -> None:
    """A skops file may hold any object skops trusts: make sure it is what ``save`` wrote
    (so a foreign file is one line naming what it holds, not a TypeError further on)."""
    layout = {"metadata": dict, "params": dict, "model": HistGradientBoostingClassifier}
    if isinstance(payload, dict):
        wrong = [k for k, t in layout.items() if not isinstance(payload.get(k), t)]
        if not wrong and "classes" in payload and hasattr(payload["model"], "n_iter_"):
            return
        what = (
            f"a dict whose 'model' is a {type(payload['model']).__name__}"
            if "model" in payload
            else f"a dict with {', '.join(map(repr, sorted(map(str, payload)))) or 'no keys'}"
        )
    else:
        what = f"a {type(payload).__name__}"
    raise StageOneError(
        f"{path}: not a readtheroom gaze-shift detector (the file holds {what}); "
        f"train one with `readtheroom train DATASET_DIR --out {path}`"
    )


class DetectorNotFittedError(NotFittedError, sklearn.exceptions.NotFittedError):  # type: ignore[misc]
    """Unfitted use: the project's NotFittedError that scikit-learn also recognises."""


@dataclass(frozen=True)
class PackedForest:
    """All trees of a binary HistGradientBoostingClassifier as flat arrays."""

    feature: npt.NDArray[np.intp]
    threshold: npt.NDArray[np.float64]
    missing_left: npt.NDArray[np.bool_]
    child: npt.NDArray[np.intp]  # child[2 * node] left, child[2 * node + 1] right
    value: npt.NDArray[np.float64]
    roots: npt.NDArray[np.intp]
    depth: int
    baseline: float

    @classmethod
    def from_model(cls, model: HistGradientBoostingClassifier) -> PackedForest:
        feats, thr, mleft, left, right, value, roots = [], [], [], [], [], [], []
        offset = 0
        depth = 0
        for (pred,) in model._predictors:
            nodes = pred.nodes
            n = len(nodes)
            leaf = nodes["is_leaf"].astype(bool)
            own = np.arange(offset, offset + n)
            # a leaf points at itself, so every row can take max-depth steps.
            left.append(np.where(leaf, own, nodes["left"].astype(np.intp) + offset))
            right.append(np.where(leaf, own, nodes["right"].astype(np.intp) + offset))
            feats.append(np.where(leaf, 0, nodes["feature_idx"]).astype(np.intp))
            thr.append(np.where(leaf, np.inf, nodes["num_threshold"]))
            mleft.append(nodes["missing_go_to_left"].astype(bool) | leaf)
            value.append(nodes["value"].astype(np.float64))
            roots.append(offset)
            depth = max(depth, int(nodes["depth"].max()))
            offset += n
        child = np.empty(2 * offset, dtype=np.intp)
        child[0::2] = np.concatenate(left)
        child[1::2] = np.concatenate(right)
        return cls(
            feature=np.concatenate(feats),
            threshold=np.concatenate(thr),
            missing_left=np.concatenate(mleft),
            child=child,
            value=np.concatenate(value),
            roots=np.asarray(roots, dtype=np.intp),
            depth=depth,
            baseline=float(np.ravel(model._baseline_prediction)[0]),
        )

    def raw(self, x: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
        n, n_feat = x.shape
        flat = np.ascontiguousarray(x).ravel()
        base = (np.arange(n) * n_feat)[None, :]
        node = np.repeat(self.roots[:, None], n, axis=1)  # (trees, rows)
        # Most scored windows hold no NaN; skip the missing-value branch when none does.
        has_nan = bool(np.isnan(flat).any())
        for _ in range(self.depth):
            x = flat.take(base + self.feature.take(node))
            go_right = ~(x <= self.threshold.take(node))
            if has_nan:
                go_right &= ~(np.isnan(x) & self.missing_left.take(node))
            node = self.child.take(2 * node + go_right)
        leaves = self.value.take(node)
        # Baseline first, then tree by tree: the order scikit-learn adds them in.
        out: npt.NDArray[np.float64] = np.vstack((np.full((1, n), self.baseline), leaves)).sum(
            axis=0
        )
        return out

    def proba(self, x: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
        # scikit-learn's logit link inverts with scipy's expit; 1 / (1 + exp(-x)) differs
        # from it in the last bit for some inputs
        p1 = expit(self.raw(x))
        return np.column_stack((1.0 - p1, p1))


class GazeShiftDetector(ClassifierMixin, BaseEstimator):  # type: ignore[misc]
    """Gaze-shift preamble classifier on the 21 window features.

    ``fps`` and ``window_s`` are not used by ``fit``; they record which time grid the
    features were computed on, and the gate checks them against its own.
    """

    def __init__(
        self,
        learning_rate: float = 0.1,
        max_depth: int | None = 7,
        max_iter: int = 100,
        min_samples_leaf: int = 8,
        l2_regularization: float = 0.0,
        random_state: int | None = 0,
        fps: float = 15.0,
        window_s: float = 2.0,
        paper_features: bool = False,
    ) -> None:
        self.learning_rate = learning_rate
        self.max_depth = max_depth
        self.max_iter = max_iter
        self.min_samples_leaf = min_samples_leaf
        self.l2_regularization = l2_regularization
        self.random_state = random_state
        self.fps = fps
        self.window_s = window_s
        self.paper_features = paper_features

    def fit(self, x: Any, y: Any) -> GazeShiftDetector:
        x, y = validate_data(self, x, y, ensure_all_finite="allow-nan", dtype=np.float64)
        check_classification_targets(y)
        self.classes_ = np.unique(y)
        if len(self.classes_) < 2:
            raise ValueError(
                f"GazeShiftDetector needs two classes to fit, got only one class: {self.classes_!r}"
            )
        # A few hundred windows: OpenMP threads cost more than they save (and thrash
        # when the machine is busy), so fit on one thread.
        with threadpool_limits(1, user_api="openmp"):
            self.model_ = self._estimator().fit(self._columns(x), y)
        self.n_iter_ = int(self.model_.n_iter_)
        self._pack()
        return self

    def __sklearn_tags__(self) -> Any:
        tags = super().__sklearn_tags__()
        tags.input_tags.allow_nan = True  # missing features are part of the design
        return tags

    def _estimator(self) -> HistGradientBoostingClassifier:
        return HistGradientBoostingClassifier(
            learning_rate=self.learning_rate,
            max_depth=self.max_depth,
            max_iter=self.max_iter,
            min_samples_leaf=self.min_samples_leaf,
            l2_regularization=self.l2_regularization,
            early_stopping=False,
            random_state=self.random_state,
        )

    def _pack(self) -> None:
        self.forest_ = PackedForest.from_model(self.model_) if len(self.classes_) == 2 else None

    def _columns(self, x: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
        """The paper's 21 velocity statistics only, with ``paper_features`` (the window
        rows carry the direction features after them; features.FEATURE_NAMES)."""
        if self.paper_features and x.shape[1] > N_PAPER:
            return np.ascontiguousarray(x[:, :N_PAPER])
        return x

    def _check(self, x: Any) -> npt.NDArray[np.float64]:
        try:
            check_is_fitted(self)
        except sklearn.exceptions.NotFittedError as err:
            raise DetectorNotFittedError(
                "GazeShiftDetector is not fitted; call fit(x, y) or GazeShiftDetector.load(path)"
            ) from err
        out: npt.NDArray[np.float64] = validate_data(
            self, x, reset=False, ensure_all_finite="allow-nan", dtype=np.float64
        )
        return self._columns(out)

    def predict_proba(self, x: Any) -> npt.NDArray[np.float64]:
        a = self._check(x)
        if self.forest_ is not None:
            return self.forest_.proba(a)
        with threadpool_limits(1, user_api="openmp"):
            out: npt.NDArray[np.float64] = self.model_.predict_proba(a)
        return out

    def predict(self, x: Any) -> npt.NDArray[Any]:
        proba = self.predict_proba(x)
        out: npt.NDArray[Any] = self.classes_[np.argmax(proba, axis=1)]
        return out

    def score_windows(self, x: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
        """Positive-class probability of already validated float64 rows (the gate's hot path)."""
        forest: PackedForest | None = getattr(self, "forest_", None)
        if forest is None:
            return self.predict_proba(x)[:, 1]
        if x.shape[0] == 0:
            return np.zeros(0)
        return forest.proba(self._columns(x))[:, 1]

    def decision_function(self, x: Any) -> npt.NDArray[np.float64]:
        a = self._check(x)
        if self.forest_ is not None:
            return self.forest_.raw(a)
        with threadpool_limits(1, user_api="openmp"):
            out: npt.NDArray[np.float64] = self.model_.decision_function(a)
        return out

    def describe(self) -> str:
        """One line: what this detector is and what it was trained on (from its file)."""
        meta: dict[str, Any] = getattr(self, "metadata_", {})
        sources = meta.get("trained_on") or []
        what = "; ".join(
            f"{s.get('path', '?')} ({s.get('episodes', '?')} episodes, days {s.get('days', '?')})"
            for s in sources
        )
        extra = meta.get("extra_negatives")
        paper = " (the paper's 21 features only)" if self.paper_features else ""
        share = meta.get("head_pose_fraction")
        return (
            f"gradient boosting, feature version {meta.get('feature_version', FEATURE_VERSION)}"
            f"{paper}, "
            f"trained on {what or 'unrecorded data'}"
            + (f", {extra} extra negatives per positive" if extra is not None else "")
            + ("" if share is None else f", head pose on {share:.0%} of its keypoint rows")
            + "".join(
                f", body {'on every frame' if not r else f'at {r:g} Hz'}"
                for r in meta.get("body_fps") or ()
            )
        )

    # -- persistence ---------------------------------------------------------------
    def metadata(self) -> dict[str, Any]:
        return {
            "feature_version": FEATURE_VERSION,
            "feature_names": list(FEATURE_NAMES),
            "fps": float(self.fps),
            "window_s": float(self.window_s),
            "sklearn_version": sklearn.__version__,
        }

    def save(self, path: str | os.PathLike[str], extra: dict[str, Any] | None = None) -> None:
        """Write the fitted detector as a skops file (atomically)."""
        import skops.io as sio

        self._check(np.zeros((1, self.n_features_in_)))
        # what it was trained on (set by train_detector), then the current code's facts
        trained = {
            k: v
            for k, v in getattr(self, "metadata_", {}).items()
            if k in ("trained_on", "extra_negatives", "head_pose_fraction", "body_fps")
        }
        payload = {
            "metadata": {**trained, **self.metadata(), **(extra or {})},
            "params": self.get_params(),
            "classes": self.classes_,
            "model": self.model_,
        }
        with atomic_open(path, "wb") as fh:
            fh.write(sio.dumps(payload))

    @classmethod
    def load(cls, path: str | os.PathLike[str]) -> GazeShiftDetector:
        """Read a detector written by :meth:`save`; refuses other feature versions."""
        import skops.io as sio

        p = Path(path)
        if not p.is_file():
            raise StageOneError(
                f"{p}: model file not found; train one with `readtheroom train DATASET_DIR --out {p}`"
            )
        data = p.read_bytes()
        try:
            untrusted = set(sio.get_untrusted_types(data=data))
        except Exception as err:  # skops raises several types for a corrupt zip
            raise StageOneError(f"{p}: not a skops model file ({err}); retrain it") from err
        if not untrusted <= _TRUSTED:
            raise StageOneError(
                f"{p}: model file holds unexpected types {sorted(untrusted - _TRUSTED)}; "
                "refusing to load it; retrain with `readtheroom train`"
            )
        payload = sio.loads(data, trusted=sorted(untrusted))
        raw_meta = payload.get("metadata") if isinstance(payload, dict) else None
        meta: dict[str, Any] = raw_meta if isinstance(raw_meta, dict) else {}
        version = meta.get("feature_version")
        if version is None:
            _check_payload(p, payload)  # not ours at all: say what it holds
        if version != FEATURE_VERSION:
            raise StageOneError(
                f"{p}: model was trained on feature version {version}, this code computes "
                f"version {FEATURE_VERSION}; retrain it with `readtheroom train DATASET_DIR --out {p}`"
            )
        if meta.get("sklearn_version") != sklearn.__version__:
            log.warning(
                "%s: saved with scikit-learn %s, running %s",
                p,
                meta.get("sklearn_version"),
                sklearn.__version__,
            )
        _check_payload(p, payload)
        det = cls(**payload["params"])
        det.model_ = payload["model"]
        det.classes_ = np.asarray(payload["classes"])
        det.n_features_in_ = int(det.model_.n_features_in_)
        det.n_iter_ = int(det.model_.n_iter_)
        det.metadata_ = meta
        det._pack()
        return det
