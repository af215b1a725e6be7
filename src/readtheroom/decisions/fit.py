"""Fitting the production :class:`DecisionModel` on the train split's person streams:
the calibrator (chosen by day-grouped cross-validation) and per clip kind its own
calibrator, Interact rate and sensor model; the person prior, the bridge prior, the
transition model (from the annotations), the departure hazard, the preamble likelihood
ratios and rates. ``readtheroom train decisions`` writes the result as
decision_model.json; ``eval policies`` fits the same way before it replays the test split.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field, replace
from typing import Any, Literal

import numpy as np

from readtheroom.decisions.belief import TransitionModel
from readtheroom.decisions.calibration import IdentityCalibrator, choose_calibrator
from readtheroom.decisions.model import DecisionModel
from readtheroom.decisions.sensor import SensorModel
from readtheroom.decisions.streams import PersonStream
from readtheroom.decisions.voi import FOLLOWUP, PREAMBLE, TICK
from readtheroom.errors import EvaluationError
from readtheroom.records import Action, TriggerKind


@dataclass(frozen=True)
class Fitted:
    """What was learned on the train split, and how the calibrator was chosen."""

    model: DecisionModel
    calibration: dict[str, Any] = field(default_factory=dict)


def fit_decision_model(
    streams: Sequence[PersonStream],
    annotation_sequences: Iterable[Sequence[tuple[bool, Action | None]]] = (),
    calibrate: bool = True,
    sensor_bins: int = 5,
    min_per_kind: int = 20,
) -> Fitted:
    """Calibrator, priors, sensor model, transitions and preamble ratios from train people."""
    p_raw, y, kinds = answers_of(streams, with_kinds=True)
    groups = answer_groups(streams)
    if p_raw.size == 0 or len(set(y.tolist())) < 2:
        raise EvaluationError(
            "the train split gave no Stage II answers of both classes; "
            "simulate more episodes (readtheroom simulate --episodes ...)"
        )
    if calibrate:
        choice = choose_calibrator(p_raw, y, groups=groups)
        cal, cal_name = choice.calibrator, choice.name
        cv = {
            "cv_brier": dict(choice.cv_brier),
            "cv_ece": dict(choice.cv_ece),
            "cv_folds": f"by recording day ({len(set(groups.tolist()))} groups)",
        }
    else:
        cal, cal_name, cv = IdentityCalibrator().fit(p_raw, y), "identity", {}
    clip_rate = float(np.clip(y.mean(), 0.01, 0.99))
    pooled = DecisionModel(calibrator=cal, bridge_prior=clip_rate)
    kind_cals, kind_priors = {}, {}
    for kind in (TICK, FOLLOWUP, *(k.value for k in TriggerKind)):
        m = kinds == kind
        n_min = int(min(y[m].sum(), (1 - y[m]).sum())) if m.any() else 0
        if calibrate and n_min >= min_per_kind:
            kind_cals[kind] = choose_calibrator(p_raw[m], y[m], groups=groups[m]).calibrator
            kind_priors[kind] = float(y[m].mean())
    pooled = replace(pooled, kind_calibrators=kind_cals, kind_priors=kind_priors)
    q = np.array([pooled.calibrate(float(v), str(k)) for v, k in zip(p_raw, kinds, strict=True)])
    kind_sensors = {
        k: SensorModel.fit(q[kinds == k], y[kinds == k], n_bins=sensor_bins) for k in kind_cals
    }
    at_preamble = np.isin(kinds, [k.value for k in TriggerKind])
    if at_preamble.any():
        kind_sensors[PREAMBLE] = SensorModel.fit(q[at_preamble], y[at_preamble], n_bins=sensor_bins)
    person_rate = float(np.clip(np.mean([s.interact for s in streams]), 0.01, 0.99))
    transitions = TransitionModel.fit(annotation_sequences)
    model = DecisionModel(
        calibrator=cal,
        prior_interact=person_rate,
        bridge_prior=clip_rate,
        sensor=SensorModel.fit(q, y, n_bins=sensor_bins),
        transitions=transitions,
        preamble_lr=preamble_ratios(streams),
        p_depart=1.0 / max(1.0, float(np.mean([len(s.ticks) for s in streams]))),
        kind_calibrators=kind_cals,
        kind_priors=kind_priors,
        kind_sensors=kind_sensors,
        preamble_rate=preamble_rate(streams),
    )
    # Diagnostic only: the evidence weight the belief's log loss would pick. Fitted weights
    # (0.4-0.7 on the simulator) calibrate the belief better but leave the one-step gate
    # nothing to buy, so the model keeps w = 1 (docs/decisions.md has the measurements).
    weight, losses = fit_evidence_weight(streams, model)
    info = {
        "calibrator": cal_name,
        "kind_calibrators": {k: type(c).__name__ for k, c in kind_cals.items()},
        **cv,
        "evidence_weight_by_log_loss": weight,
        "belief_log_loss_by_evidence_weight": losses,
        "train_clips": int(p_raw.size),
        "train_interact_rate": float(y.mean()),
    }
    return Fitted(model, info)


#: Evidence weights tried by :func:`fit_evidence_weight`.
EVIDENCE_WEIGHTS: tuple[float, ...] = (0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 1.0)


def belief_log_loss(streams: Iterable[PersonStream], model: DecisionModel) -> float:
    """Mean log loss of the person's belief just after each answer (prequential: each
    belief sees only the answers before it), every answer of every tick folded in."""
    losses = []
    for s in streams:
        filt = model.new_filter()
        filt.reset(s.t_first_s)
        for t in s.ticks:
            if t.answer is None or t.answer.p_interact is None:
                continue
            t_s = max(t.answer_t_s, filt.t_s if filt.t_s is not None else t.answer_t_s)
            filt.predict(t_s, Action.PROBE)
            b = filt.update(model.calibrate(float(t.answer.p_interact), t.kind), t_s)
            losses.append(-np.log(b if s.interact else 1.0 - b))
    return float(np.mean(losses)) if losses else float("nan")


def fit_evidence_weight(
    streams: Sequence[PersonStream],
    model: DecisionModel,
    weights: Sequence[float] = EVIDENCE_WEIGHTS,
) -> tuple[float, dict[str, float]]:
    """The ``BayesBridge`` evidence weight with the lowest belief log loss on ``streams``."""
    losses = {w: belief_log_loss(streams, replace(model, evidence_weight=w)) for w in weights}
    best = min(losses, key=lambda w: (losses[w], -w))  # ties: the larger weight
    return float(best), {f"{w:g}": v for w, v in losses.items()}


def answer_groups(
    streams: Iterable[PersonStream], by: Literal["day", "person"] = "day"
) -> np.ndarray:
    """Per answer (as :func:`answers_of` orders them), its recording day (or its episode
    where the day is unknown: the folds a calibrator is chosen on), or with
    ``by="person"`` its person (the unit whose answers share a label)."""
    out = []
    for s in streams:
        if by == "person":
            group = f"{s.episode_id}/{s.person_id}"
        else:
            group = f"day {s.day}" if s.day is not None else s.episode_id
        out += [group for t in s.ticks if t.answer is not None and t.answer.p_interact is not None]
    return np.asarray(out, dtype=object)


def answers_of(streams: Iterable[PersonStream], with_kinds: bool = False) -> Any:
    """Raw answers and labels (and the clip kind of each) of every tick with an answer."""
    p, y, k = [], [], []
    for s in streams:
        for t in s.ticks:
            if t.answer is not None and t.answer.p_interact is not None:
                p.append(float(t.answer.p_interact))
                y.append(float(s.interact))
                k.append(t.kind)
    arrays = np.asarray(p, dtype=float), np.asarray(y, dtype=float)
    return (*arrays, np.asarray(k, dtype=object)) if with_kinds else arrays


def preamble_ratios(
    streams: Sequence[PersonStream], alpha: float = 1.0
) -> dict[TriggerKind, float]:
    """Per-tick ``P(preamble of kind | I) / P(preamble of kind | N)``, Laplace-smoothed."""
    out = {}
    for kind in TriggerKind:
        hits = {True: alpha, False: alpha}
        n = {True: 2 * alpha, False: 2 * alpha}
        for s in streams:
            for t in s.ticks:
                n[s.interact] += 1
                hits[s.interact] += t.preamble is not None and t.preamble.kind is kind
        out[kind] = float((hits[True] / n[True]) / (hits[False] / n[False]))
    return out


def preamble_rate(streams: Sequence[PersonStream], alpha: float = 1.0) -> tuple[float, float]:
    """Per tick, ``P(a preamble of any kind | I)`` and ``P(... | N)``, Laplace-smoothed."""
    hits = {True: alpha, False: alpha}
    n = {True: 2 * alpha, False: 2 * alpha}
    for s in streams:
        for t in s.ticks:
            n[s.interact] += 1
            hits[s.interact] += t.preamble is not None
    return hits[True] / n[True], hits[False] / n[False]


#: The name this function had in ``evaluation.policies`` (kept for one release).
fit_on_train = fit_decision_model
