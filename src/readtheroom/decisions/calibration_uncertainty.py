"""How far an ECE on a few dozen people can be trusted, and ECE on every day held out.

Clips of one person share that person's label, so an ECE over N clips of P people is
about as noisy as one over P draws, not N. With the simulator's 74 test people, a
predictor that is calibrated on the population still shows ECE 0.02-0.12 (5th-95th
percentile, docs/decisions.md). Two figures make a measured ECE readable:

- :func:`ece_floor`: what a predictor that is calibrated *by construction* on reference
  data scores on samples of ``n_groups`` of its people: the measurement's resolution.
- :func:`leave_one_group_out`: every answer calibrated by a calibrator chosen and fitted
  without its group (its recording day), so all days count as held-out clips.

(A bootstrap interval of the test ECE itself is not reported: ECE is biased upwards on
small samples, so resampled ECEs sit above the estimate and their percentile interval
can miss it altogether.)
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from readtheroom.decisions.calibration import (
    FloatArray,
    as_probabilities,
    brier_score,
    choose_calibrator,
    expected_calibration_error,
)
from readtheroom.errors import ConfigError


def _grouped(
    p: npt.ArrayLike, y: npt.ArrayLike, groups: npt.ArrayLike, who: str
) -> tuple[FloatArray, FloatArray, list[npt.NDArray[np.int64]]]:
    """Arrays, and the answer indices of each group (in first-seen order)."""
    probs = as_probabilities(p, "p")
    labels = np.asarray(y, dtype=float).ravel()
    group_of = np.asarray(groups, dtype=object).ravel()
    if not (probs.size == labels.size == group_of.size) or probs.size == 0:
        raise ConfigError(
            f"{who}: need one label and one group per prediction "
            f"(got {probs.size} predictions, {labels.size} labels, {group_of.size} groups)"
        )
    order: dict[object, list[int]] = {}
    for i, g in enumerate(group_of.tolist()):
        order.setdefault(g, []).append(i)
    return probs, labels, [np.asarray(ix, dtype=np.int64) for ix in order.values()]


@dataclass(frozen=True, slots=True)
class EceFloor:
    """ECE of a calibrated-by-construction predictor on samples of ``n_groups`` people."""

    n_groups: int
    median: float
    p05: float
    p95: float


def ece_floor(
    p: npt.ArrayLike,
    y: npt.ArrayLike,
    groups: npt.ArrayLike,
    n_groups: int,
    n_boot: int = 1000,
    seed: int = 0,
    n_bins: int = 10,
) -> EceFloor:
    """The ECE a perfectly calibrated predictor shows at a sample size of ``n_groups``.

    The predictor maps each answer to the observed Interact rate of its bin in the
    reference ``(p, y)``, so its ECE on the reference itself is 0; samples of
    ``n_groups`` of the reference's people (with replacement) then show what sampling
    alone adds.
    """
    probs, labels, members = _grouped(p, y, groups, "ece_floor")
    if n_groups < 1:
        raise ConfigError(f"ece_floor: n_groups must be at least 1, got {n_groups}")
    idx = np.minimum((probs * n_bins).astype(int), n_bins - 1)
    rate = np.zeros(n_bins)
    for b in np.unique(idx):
        rate[b] = labels[idx == b].mean()
    q = rate[idx]
    rng = np.random.default_rng(seed)
    eces = np.empty(n_boot)
    for b in range(n_boot):
        ix = np.concatenate([members[g] for g in rng.integers(0, len(members), n_groups)])
        eces[b] = expected_calibration_error(q[ix], labels[ix], n_bins)
    return EceFloor(
        n_groups,
        float(np.median(eces)),
        float(np.quantile(eces, 0.05)),
        float(np.quantile(eces, 0.95)),
    )


@dataclass(frozen=True, slots=True)
class HeldOutCalibration:
    """Out-of-group calibrated predictions and their scores."""

    q: FloatArray  # each answer calibrated without its group
    chosen: tuple[str, ...]  # the calibrator chosen for each held-out group
    ece_raw: float
    ece: float
    brier_raw: float
    brier: float


def leave_one_group_out(
    p_raw: npt.ArrayLike, y: npt.ArrayLike, groups: npt.ArrayLike
) -> HeldOutCalibration:
    """Hold each group out in turn; choose (by :func:`choose_calibrator`, folds by the
    remaining groups) and fit a calibrator on the rest; calibrate the held-out answers."""
    probs, labels, members = _grouped(p_raw, y, groups, "leave_one_group_out")
    if len(members) < 2:
        raise ConfigError("leave_one_group_out: need at least two groups (recording days)")
    group_of = np.asarray(groups, dtype=object).ravel()
    q = np.empty_like(probs)
    chosen = []
    for held in members:
        rest = np.ones(probs.size, dtype=bool)
        rest[held] = False
        if len(set(labels[rest].tolist())) < 2:
            raise ConfigError("leave_one_group_out: a training fold has one class only")
        choice = choose_calibrator(probs[rest], labels[rest], groups=group_of[rest])
        q[held] = choice.calibrator.calibrate(probs[held])
        chosen.append(choice.name)
    return HeldOutCalibration(
        q,
        tuple(chosen),
        expected_calibration_error(probs, labels),
        expected_calibration_error(q, labels),
        brier_score(probs, labels),
        brier_score(q, labels),
    )
