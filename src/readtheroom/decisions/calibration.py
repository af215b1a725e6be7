"""Calibrating Stage II's P(Interact | clip): temperature, Platt and isotonic scaling.

Stage II reports ``p_interact`` as a vote fraction among K analyses (or a stated
probability); neither is a calibrated probability (paper, "Uncertainty Quantification").
Each calibrator here follows the scikit-learn estimator contract: ``__init__`` only
stores parameters, ``fit(X, y)`` returns ``self``, learned attributes end in ``_``,
``predict_proba`` before ``fit`` raises :class:`~readtheroom.errors.NotFittedError`.
``X`` is the raw probability, shape ``(n,)`` or ``(n, 1)``; ``y`` is 1 for Interact.
They keep the contract by duck typing (``get_params``, so scikit-learn's ``clone``
works) rather than by subclassing, and import scikit-learn and scipy only to fit:
every ``run`` builds the identity calibrator, and importing scikit-learn costs ~4 s CPU.

:func:`choose_calibrator` picks one by cross-validated Brier score on validation data
(choosing by in-sample fit would always pick isotonic, which memorises the set).
"""

from __future__ import annotations

import inspect
import io
import logging
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

from readtheroom.atomic import write_bytes
from readtheroom.errors import ConfigError, DecisionError, NotFittedError
from readtheroom.registry import Registry

logger = logging.getLogger(__name__)

FloatArray = npt.NDArray[np.float64]

#: Calibrated outputs stay inside [EPS, 1 - EPS] so that the Bayes bridge stays finite.
EPS = 1e-3

CALIBRATORS: Registry[_Calibrator] = Registry("calibrator")


def as_probabilities(x: npt.ArrayLike, field: str = "X") -> FloatArray:
    arr = np.asarray(x, dtype=float)
    if arr.ndim == 2 and arr.shape[1] == 1:
        arr = arr[:, 0]
    if arr.ndim != 1:
        raise DecisionError(f"calibration {field}: expected shape (n,) or (n, 1), got {arr.shape}")
    if arr.size and (not np.all(np.isfinite(arr)) or arr.min() < 0 or arr.max() > 1):
        raise DecisionError(f"calibration {field}: probabilities must lie in [0, 1]")
    return arr


def _labels(y: npt.ArrayLike, n: int) -> FloatArray:
    arr = np.asarray(y, dtype=float).ravel()
    if arr.shape != (n,) or not np.all(np.isin(arr, (0.0, 1.0))):
        raise DecisionError(f"calibration y: expected {n} labels in {{0, 1}} (1 = Interact)")
    return arr


def logit(p: npt.ArrayLike, eps: float = 0.01) -> FloatArray:
    """Log-odds with the input clipped to [eps, 1 - eps] (a 5/5 vote is not certainty)."""
    q = np.clip(np.asarray(p, dtype=float), eps, 1.0 - eps)
    out: FloatArray = np.log(q) - np.log1p(-q)
    return out


def _sigmoid(z: FloatArray) -> FloatArray:
    out: FloatArray = 1.0 / (1.0 + np.exp(-z))
    return out


def _init_defaults(cls: type) -> dict[str, Any]:
    """A calibrator's parameters (its ``__init__`` arguments) and their defaults."""
    return {n: p.default for n, p in inspect.signature(cls).parameters.items()}


class _Calibrator:
    """Shared plumbing: ``predict_proba`` -> ``(n, 2)``, ``predict``, ``calibrate``, and
    ``get_params`` over the ``__init__`` arguments."""

    _fitted_attr = ""

    def get_params(self, deep: bool = True) -> dict[str, Any]:
        """The ``__init__`` arguments, as scikit-learn's ``clone`` reads them."""
        return {n: getattr(self, n) for n in _init_defaults(type(self))}

    def __repr__(self) -> str:
        defaults = _init_defaults(type(self))
        changed = [f"{n}={v!r}" for n, v in self.get_params().items() if v != defaults[n]]
        return f"{type(self).__name__}({', '.join(changed)})"

    def _check_fitted(self) -> None:
        if not hasattr(self, self._fitted_attr):
            raise NotFittedError(
                f"{type(self).__name__} is not fitted; call fit(p_raw, y) on validation clips first"
            )

    def _p1(self, p: FloatArray) -> FloatArray:
        raise NotImplementedError

    def fit_arrays(self, p: FloatArray, y: FloatArray) -> None:
        raise NotImplementedError

    def fit(self, X: npt.ArrayLike, y: npt.ArrayLike) -> _Calibrator:  # noqa: N803
        p = as_probabilities(X)
        labels = _labels(y, p.size)
        if p.size == 0:
            raise DecisionError("calibration: cannot fit on zero clips")
        self.classes_ = np.array([0, 1])
        self.fit_arrays(p, labels)
        return self

    def calibrate(self, X: npt.ArrayLike) -> FloatArray:  # noqa: N803
        """Calibrated P(Interact), shape ``(n,)``."""
        self._check_fitted()
        return np.clip(self._p1(as_probabilities(X)), EPS, 1.0 - EPS)

    def predict_proba(self, X: npt.ArrayLike) -> FloatArray:  # noqa: N803
        p1 = self.calibrate(X)
        return np.stack([1.0 - p1, p1], axis=1)

    def predict(self, X: npt.ArrayLike) -> npt.NDArray[np.int64]:  # noqa: N803
        return (self.calibrate(X) >= 0.5).astype(np.int64)


@CALIBRATORS.register("identity")
class IdentityCalibrator(_Calibrator):
    """No calibration (the paper's use of the raw output); the baseline to beat."""

    _fitted_attr = "classes_"

    def fit_arrays(self, p: FloatArray, y: FloatArray) -> None:
        pass

    def _p1(self, p: FloatArray) -> FloatArray:
        return p


@CALIBRATORS.register("temperature")
class TemperatureCalibrator(_Calibrator):
    """``sigmoid(logit(p) / T)``: one parameter, keeps the ranking and p = 0.5 fixed."""

    _fitted_attr = "temperature_"

    def __init__(self, eps: float = 0.01) -> None:
        self.eps = eps

    def fit_arrays(self, p: FloatArray, y: FloatArray) -> None:
        from scipy.optimize import minimize_scalar

        z = logit(p, self.eps)

        def nll(log_t: float) -> float:
            q = np.clip(_sigmoid(z / np.exp(log_t)), 1e-12, 1 - 1e-12)
            return float(-np.mean(y * np.log(q) + (1 - y) * np.log1p(-q)))

        res = minimize_scalar(nll, bounds=(-4.0, 4.0), method="bounded")
        self.temperature_ = float(np.exp(res.x))

    def _p1(self, p: FloatArray) -> FloatArray:
        return _sigmoid(logit(p, self.eps) / self.temperature_)


@CALIBRATORS.register("platt")
class PlattCalibrator(_Calibrator):
    """``sigmoid(a * logit(p) + b)``, fitted by (lightly regularised) logistic regression."""

    _fitted_attr = "coef_"

    def __init__(self, eps: float = 0.01, C: float = 100.0) -> None:  # noqa: N803
        self.eps = eps
        self.C = C

    def fit_arrays(self, p: FloatArray, y: FloatArray) -> None:
        if len(np.unique(y)) < 2:
            # One class only: a constant at its smoothed rate is all the data supports.
            rate = (y.sum() + 1.0) / (y.size + 2.0)
            self.coef_, self.intercept_ = 0.0, float(logit(rate, 1e-6))
            return
        from sklearn.linear_model import LogisticRegression

        lr = LogisticRegression(C=self.C).fit(logit(p, self.eps)[:, None], y.astype(int))
        self.coef_ = float(lr.coef_[0, 0])
        self.intercept_ = float(lr.intercept_[0])

    def _p1(self, p: FloatArray) -> FloatArray:
        return _sigmoid(self.coef_ * logit(p, self.eps) + self.intercept_)


@CALIBRATORS.register("isotonic")
class IsotonicCalibrator(_Calibrator):
    """A monotone step function; the most flexible, needs the most data."""

    _fitted_attr = "isotonic_"

    def fit_arrays(self, p: FloatArray, y: FloatArray) -> None:
        from sklearn.isotonic import IsotonicRegression

        self.isotonic_ = IsotonicRegression(y_min=0.0, y_max=1.0, out_of_bounds="clip").fit(p, y)

    def _p1(self, p: FloatArray) -> FloatArray:
        out: FloatArray = np.asarray(self.isotonic_.predict(p), dtype=float)
        return out


def expected_calibration_error(p: npt.ArrayLike, y: npt.ArrayLike, n_bins: int = 10) -> float:
    """ECE with ``n_bins`` equal-width bins: ``sum_b (n_b / N) |mean(y_b) - mean(p_b)|``.

    Bin ``b`` holds ``b / n_bins <= p < (b + 1) / n_bins``; ``p = 1`` goes to the last bin.
    """
    probs = as_probabilities(p, "p")
    labels = _labels(y, probs.size)
    if probs.size == 0:
        raise DecisionError("expected_calibration_error: no predictions")
    idx = np.minimum((probs * n_bins).astype(int), n_bins - 1)
    ece = 0.0
    for b in range(n_bins):
        m = idx == b
        if m.any():
            ece += m.mean() * abs(labels[m].mean() - probs[m].mean())
    return float(ece)


def brier_score(p: npt.ArrayLike, y: npt.ArrayLike) -> float:
    """Mean squared error of P(Interact) against the 0/1 label."""
    probs = as_probabilities(p, "p")
    labels = _labels(y, probs.size)
    if probs.size == 0:
        raise DecisionError("brier_score: no predictions")
    return float(np.mean((probs - labels) ** 2))


@dataclass(frozen=True, slots=True)
class CalibrationChoice:
    """The chosen, refitted calibrator and the cross-validated Brier score of each candidate."""

    name: str
    calibrator: _Calibrator
    cv_brier: Mapping[str, float]
    cv_ece: Mapping[str, float]  # ECE of the out-of-fold predictions (held-out clips)


def choose_calibrator(
    p_raw: npt.ArrayLike,
    y: npt.ArrayLike,
    candidates: Sequence[str] = ("temperature", "platt", "isotonic"),
    n_splits: int = 5,
    seed: int = 0,
    groups: npt.ArrayLike | None = None,
) -> CalibrationChoice:
    """Pick the candidate with the lowest K-fold Brier score, then refit it on all data.

    ``groups`` (one label per answer, e.g. the recording day) keeps each group within one
    fold: answers from one day or one person are not independent, and a calibrator that
    must carry over to new days should be chosen on days it has not seen.
    """
    from sklearn.base import clone
    from sklearn.model_selection import StratifiedGroupKFold, StratifiedKFold

    p = as_probabilities(p_raw, "p_raw")
    labels = _labels(y, p.size)
    group_of = None if groups is None else np.asarray(groups).ravel()
    if group_of is not None and group_of.shape != labels.shape:
        raise ConfigError(
            f"choose_calibrator: {group_of.size} groups for {labels.size} answers; one each"
        )
    if not candidates:
        raise ConfigError(f"choose_calibrator: no candidates; known: {CALIBRATORS.names()}")
    protos = {name: CALIBRATORS.create(name) for name in candidates}
    n_minor = int(min(labels.sum(), labels.size - labels.sum()))
    k = min(n_splits, n_minor)
    if group_of is not None:
        k = min(k, len(set(group_of.tolist())))
    scores: dict[str, float] = {}
    eces: dict[str, float] = {}
    for name, proto in protos.items():
        if k < 2:  # too few of one class to split: score in-sample
            oof = clone(proto).fit(p, labels).calibrate(p)
        else:
            folds = (
                StratifiedKFold(n_splits=k, shuffle=True, random_state=seed).split(p, labels)
                if group_of is None
                else StratifiedGroupKFold(n_splits=k, shuffle=True, random_state=seed).split(
                    p, labels, group_of
                )
            )
            oof = np.empty_like(p)
            for tr, te in folds:
                oof[te] = clone(proto).fit(p[tr], labels[tr]).calibrate(p[te])
        scores[name] = brier_score(oof, labels)
        eces[name] = expected_calibration_error(oof, labels)
    best = min(scores, key=lambda n: scores[n])
    logger.info("calibrator CV Brier %s -> %s", scores, best)
    return CalibrationChoice(best, clone(protos[best]).fit(p, labels), scores, eces)


def reliability_diagram(
    path: str | os.PathLike[str],
    curves: Mapping[str, tuple[npt.ArrayLike, npt.ArrayLike]],
    n_bins: int = 10,
    title: str = "Reliability of P(Interact)",
) -> None:
    """Write a PNG: observed Interact rate against mean predicted probability per bin,
    one line per named ``(p, y)`` pair, with ECE in the legend and the bin counts below."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax, ax_n) = plt.subplots(
        2, 1, figsize=(5, 6), gridspec_kw={"height_ratios": [3, 1]}, sharex=True
    )
    ax.plot([0, 1], [0, 1], ls="--", c="grey", lw=1, label="perfect")
    width = 1.0 / n_bins / (len(curves) + 1)
    for i, (name, (p_in, y_in)) in enumerate(curves.items()):
        p = as_probabilities(p_in, "p")
        yy = _labels(y_in, p.size)
        idx = np.minimum((p * n_bins).astype(int), n_bins - 1)
        xs, ys, ns = [], [], []
        for b in range(n_bins):
            m = idx == b
            ns.append(int(m.sum()))
            if m.any():
                xs.append(p[m].mean())
                ys.append(yy[m].mean())
        ece = expected_calibration_error(p, yy, n_bins)
        ax.plot(xs, ys, marker="o", label=f"{name} (ECE {ece:.3f}, Brier {brier_score(p, yy):.3f})")
        ax_n.bar(np.arange(n_bins) / n_bins + (i + 0.5) * width, ns, width=width, label=name)
    ax.set_ylabel("observed Interact rate")
    ax.set_title(title)
    ax.legend(fontsize=7, loc="upper left")
    ax.set_xlim(0, 1)
    ax.set_ylim(0, 1)
    ax_n.set_xlabel("predicted P(Interact)")
    ax_n.set_ylabel("clips")
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=100)
    plt.close(fig)
    write_bytes(path, buf.getvalue())
