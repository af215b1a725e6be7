"""Everything the decision layer learns, in one record the engine can load.

``eval policies`` fits a :class:`DecisionModel` on the train split and writes it as
``DIR/decision_model.json``; ``DecisionModel.from_dict`` rebuilds it, and ``policy()``,
``gate()`` and ``new_filter()`` make the per-run objects. (Serialising is to and from plain
dicts; the caller reads and writes the file.)
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from readtheroom.decisions.belief import BayesBridge, BeliefFilter, TransitionModel
from readtheroom.decisions.calibration import (
    CALIBRATORS,
    IdentityCalibrator,
    IsotonicCalibrator,
    PlattCalibrator,
    TemperatureCalibrator,
    _Calibrator,
)
from readtheroom.decisions.costs import Costs
from readtheroom.decisions.policies import POLICIES, Policy
from readtheroom.decisions.sensor import SensorModel
from readtheroom.decisions.voi import DEFAULT_PREAMBLE_LR, FOLLOWUP_S, GATES, Gate, clip_kind
from readtheroom.errors import DecisionError
from readtheroom.records import Action, PreambleEvent, TriggerKind

VERSION = 1


def _default_calibrator() -> _Calibrator:
    return IdentityCalibrator().fit([0.0, 1.0], [0, 1])


@dataclass(frozen=True)
class DecisionModel:
    """Calibrator, priors, sensor and transition models, preamble ratios, departure rate."""

    calibrator: _Calibrator = field(default_factory=_default_calibrator)
    prior_interact: float = 0.5  # initial belief for a new person
    bridge_prior: float = 0.5  # Interact rate of the clips the calibrator was fitted on
    sensor: SensorModel = field(default_factory=SensorModel.symmetric)
    transitions: TransitionModel = field(default_factory=TransitionModel)
    preamble_lr: Mapping[TriggerKind, float] = field(
        default_factory=lambda: dict(DEFAULT_PREAMBLE_LR)
    )
    p_depart: float = 0.0  # chance per step that an undecided person walks away
    # Per clip kind (gaze, proxemic, tick): answers to a preamble's clip and to a plain 2 s
    # clip are different sensors. Each kind's calibrator was fitted under its own Interact
    # rate ``kind_priors[k]``; kinds not listed use the pooled ``calibrator``.
    kind_calibrators: Mapping[str, _Calibrator] = field(default_factory=dict)
    kind_priors: Mapping[str, float] = field(default_factory=dict)
    kind_sensors: Mapping[str, SensorModel] = field(default_factory=dict)
    # Per 2 s step, P(a preamble fires | I) and P(... | N): the regime-aware POMDP's chance
    # that waiting in the cold brings an informative moment. ``None``: not fitted.
    preamble_rate: tuple[float, float] | None = None
    followup_s: float = FOLLOWUP_S  # how long after a preamble a plain clip is a follow-up
    evidence_weight: float = 1.0  # BayesBridge's w: how much one answer counts (fitted)

    def calibrate(self, p_raw: float, kind: str | None = None) -> float:
        """Calibrated P(I | clip), expressed under ``bridge_prior`` for the belief filter.

        A kind-specific calibrator's output carries the likelihood ratio
        ``[q / pi_k] / [(1 - q) / (1 - pi_k)]``; it is re-expressed as the probability with
        the same ratio under ``bridge_prior``, so one :class:`BayesBridge` serves every kind.
        """
        if kind is None or kind not in self.kind_calibrators:
            return float(self.calibrator.calibrate([p_raw])[0])
        q = float(self.kind_calibrators[kind].calibrate([p_raw])[0])
        pi_k, pi = self.kind_priors.get(kind, self.bridge_prior), self.bridge_prior
        lr = (q / pi_k) / ((1.0 - q) / (1.0 - pi_k))
        return pi * lr / (pi * lr + 1.0 - pi)

    def new_filter(self) -> BeliefFilter:
        bridge = BayesBridge(self.bridge_prior, self.evidence_weight)
        return BeliefFilter(self.prior_interact, self.transitions, bridge)

    def policy(self, name: str, costs: Costs | None = None) -> Policy:
        return POLICIES.create(
            name, costs=costs or Costs(), sensor=self.sensor, transitions=self.transitions,
            p_depart=self.p_depart, sensors=self.kind_sensors, preamble_rate=self.preamble_rate,
            followup_s=self.followup_s,
        )  # fmt: skip

    def clip_kind(
        self, preamble: PreambleEvent | None, t_s: float, t_last_preamble_s: float | None
    ) -> str:
        """The sensor kind of a clip ending at ``t_s`` (``decisions.voi.clip_kind``)."""
        return clip_kind(preamble, t_s, t_last_preamble_s, self.followup_s)

    def gate(self, name: str, costs: Costs | None = None, horizon: int = 1) -> Gate:
        return GATES.create(
            name, costs=costs or Costs(), sensor=self.sensor, sensors=self.kind_sensors,
            preamble_lr=self.preamble_lr, horizon=horizon,
        )  # fmt: skip

    # -- plain-dict form ------------------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        return {
            "version": VERSION,
            "calibrator": calibrator_to_dict(self.calibrator),
            "prior_interact": self.prior_interact,
            "bridge_prior": self.bridge_prior,
            "sensor": _sensor_dict(self.sensor),
            "transitions": {
                "step_s": self.transitions.step_s,
                "lose": {_akey(a): v for a, v in self.transitions.lose.items()},
                "gain": {_akey(a): v for a, v in self.transitions.gain.items()},
            },
            "preamble_lr": {k.value: v for k, v in self.preamble_lr.items()},
            "p_depart": self.p_depart,
            "kind_calibrators": {
                k: calibrator_to_dict(c) for k, c in self.kind_calibrators.items()
            },
            "kind_priors": dict(self.kind_priors),
            "kind_sensors": {k: _sensor_dict(v) for k, v in self.kind_sensors.items()},
            "preamble_rate": None if self.preamble_rate is None else list(self.preamble_rate),
            "followup_s": self.followup_s,
            "evidence_weight": self.evidence_weight,
        }

    @classmethod
    def from_dict(cls, d: Mapping[str, Any], source: str = "decision model") -> DecisionModel:
        if d.get("version") != VERSION:
            raise DecisionError(
                f"{source}: decision model version {d.get('version')!r}, expected {VERSION}; "
                "rewrite it with `readtheroom eval policies`"
            )
        try:
            t = d["transitions"]
            return cls(
                calibrator=calibrator_from_dict(d["calibrator"]),
                prior_interact=float(d["prior_interact"]),
                bridge_prior=float(d["bridge_prior"]),
                sensor=_sensor(d["sensor"]),
                transitions=TransitionModel(
                    step_s=float(t["step_s"]),
                    lose={_action(k): float(v) for k, v in t["lose"].items()},
                    gain={_action(k): float(v) for k, v in t["gain"].items()},
                ),
                preamble_lr={TriggerKind(k): float(v) for k, v in d["preamble_lr"].items()},
                p_depart=float(d.get("p_depart", 0.0)),
                kind_calibrators={
                    str(k): calibrator_from_dict(c)
                    for k, c in d.get("kind_calibrators", {}).items()
                },
                kind_priors={str(k): float(v) for k, v in d.get("kind_priors", {}).items()},
                kind_sensors={str(k): _sensor(v) for k, v in d.get("kind_sensors", {}).items()},
                preamble_rate=_rate_pair(d.get("preamble_rate")),
                followup_s=float(d.get("followup_s", FOLLOWUP_S)),
                evidence_weight=float(d.get("evidence_weight", 1.0)),
            )
        except (KeyError, TypeError, ValueError) as err:
            raise DecisionError(
                f"{source}: malformed decision model ({err!r}); see docs/decisions.md"
            ) from err


def _rate_pair(v: Any) -> tuple[float, float] | None:
    if v is None:
        return None
    rho_i, rho_n = (float(x) for x in v)
    return rho_i, rho_n


def _sensor_dict(s: SensorModel) -> dict[str, Any]:
    return {
        "likelihood": s.likelihood.tolist(),
        "edges": s.edges.tolist(),
        "evidence_weight": s.evidence_weight,
    }


def _sensor(d: Mapping[str, Any]) -> SensorModel:
    return SensorModel(
        np.asarray(d["likelihood"], float),
        np.asarray(d["edges"], float),
        float(d.get("evidence_weight", 1.0)),
    )


def _akey(a: Action | None) -> str:
    return "none" if a is None else a.value


def _action(k: str) -> Action | None:
    return None if k == "none" else Action(k)


def calibrator_to_dict(cal: _Calibrator) -> dict[str, Any]:
    """Name, parameters and learned state of a fitted calibrator (plain JSON types)."""
    cal._check_fitted()
    name = next(n for n in CALIBRATORS.names() if type(cal) is CALIBRATORS.factory(n))
    state: dict[str, Any] = {}
    if isinstance(cal, TemperatureCalibrator):
        state = {"temperature_": cal.temperature_}
    elif isinstance(cal, PlattCalibrator):
        state = {"coef_": cal.coef_, "intercept_": cal.intercept_}
    elif isinstance(cal, IsotonicCalibrator):
        iso = cal.isotonic_
        state = {"x": iso.X_thresholds_.tolist(), "y": iso.y_thresholds_.tolist()}
    return {"name": name, "params": cal.get_params(), "state": state}


def calibrator_from_dict(d: Mapping[str, Any]) -> _Calibrator:
    cal: _Calibrator = CALIBRATORS.create(str(d["name"]), **dict(d.get("params", {})))
    state = dict(d.get("state", {}))
    cal.classes_ = np.array([0, 1])
    if isinstance(cal, TemperatureCalibrator):
        cal.temperature_ = float(state["temperature_"])
    elif isinstance(cal, PlattCalibrator):
        cal.coef_, cal.intercept_ = float(state["coef_"]), float(state["intercept_"])
    elif isinstance(cal, IsotonicCalibrator):
        # Refitting on the thresholds reproduces the same monotone step function.
        cal.fit_arrays(np.asarray(state["x"], float), np.asarray(state["y"], float))
    return cal
