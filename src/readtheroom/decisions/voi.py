"""Gates: should this person's belief buy one more Stage II answer now?

- ``preamble``: the paper's Stage I gate alone. Call exactly when a preamble fired.
- ``voi``: value of information. Call when the expected gain in one-step decision value
  from one more answer, under the calibrated sensor model, exceeds ``c_vlm``:
  ``EVOI(b) = sum_k P(k | b) max_a U_a(b_k) - max_a U_a(b)`` (appendix "POMDP Soundness").
- ``both``: a preamble is evidence. At a preamble, the belief is first moved by the
  preamble's likelihood ratio ``P(preamble | I) / P(preamble | N)`` (by kind), and the VLM
  is called when the expected gain *there* exceeds ``c_vlm``; in the preamble's follow-up
  window (``FOLLOWUP_S``) a plain clip is called on the same test. A cold clip (no
  preamble, no recent one) is never called.

``should_call(p_interact, preamble, t_s, kind=None) -> bool`` is pure; ``t_s`` is for
gates that rate-limit and is unused by these three. ``kind`` is the clip's sensor kind
(:func:`clip_kind`: ``gaze``, ``proxemic``, ``followup`` or ``tick``; default: from the
preamble), and ``sensors`` (optional, by kind) lets the gain use the sensor of the clip a
call would send. Why kinds matter: on the simulator a cold 2 s clip says almost nothing
about intent (its calibrated answers sit in one bin whatever the state), while a clip
just after a gaze shift shows the sustained look or the look away (docs/decisions.md).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Protocol, runtime_checkable

import numpy as np

from readtheroom.decisions.costs import Costs
from readtheroom.decisions.sensor import SensorModel
from readtheroom.errors import ConfigError
from readtheroom.records import PreambleEvent, TriggerKind
from readtheroom.registry import Registry


@runtime_checkable
class Gate(Protocol):
    """``should_call`` decides; the two flags are what the decision layer needs to know
    about a gate without testing its name."""

    name: str
    #: May call without a preamble: the layer then offers every person a plain 2 s clip
    #: each step (the engine's ticks).
    calls_without_preamble: bool
    #: Still calls at the preambles of a person the robot has approached (the paper's
    #: pipeline sends every Stage I event; the cost-aware gates stop there).
    calls_after_approach: bool

    def should_call(
        self,
        p_interact: float,
        preamble: PreambleEvent | None,
        t_s: float,
        kind: str | None = None,
    ) -> bool: ...


GATES: Registry[Gate] = Registry("gate")


def expected_value_of_information(
    p_interact: float,
    costs: Costs,
    sensor: SensorModel,
    horizon: int = 1,
    later_sensor: SensorModel | None = None,
) -> float:
    """Expected decision value after one more answer minus the value now (>= 0).

    ``horizon = 1`` is the appendix's one-step EVOI. With ``horizon = H`` the answer is
    valued as the first of up to ``H`` (each further one bought at ``c_vlm`` only where it
    pays, from ``later_sensor``, default ``sensor``): one answer may be unable to change
    the decision while two or three can, and the one-step gain is then 0.
    """
    if horizon < 1:
        raise ConfigError(f"value of information horizon = {horizon}; need >= 1")
    later = later_sensor or sensor
    p_obs, post = sensor.posteriors(np.array([float(p_interact)]))
    after = float((p_obs[0] * _plan_value(post[0], horizon - 1, costs, later)).sum())
    now = float(costs.utilities(p_interact).max())
    return max(after - now, 0.0)


def _plan_value(
    beliefs: np.ndarray, answers_left: int, costs: Costs, sensor: SensorModel
) -> np.ndarray:
    """Value of acting now or buying up to ``answers_left`` more answers first."""
    now: np.ndarray = costs.utilities(beliefs).max(axis=1)
    if answers_left == 0:
        return now
    p_obs, post = sensor.posteriors(beliefs)
    later = _plan_value(post.ravel(), answers_left - 1, costs, sensor).reshape(post.shape)
    best: np.ndarray = np.maximum(now, -costs.c_vlm + (p_obs * later).sum(axis=1))
    return best


#: Defaults for ``both`` until fitted: a gaze shift is much more common among
#: interactants; a proxemic entry happens to everyone the robot drives up to.
DEFAULT_PREAMBLE_LR: Mapping[TriggerKind, float] = {
    TriggerKind.GAZE: 3.0,
    TriggerKind.PROXEMIC: 1.0,
}


#: The clip kind of a call without a preamble: the last 2 s of the person's track.
TICK = "tick"
#: A plain 2 s clip within ``FOLLOWUP_S`` after one of the person's preambles: what
#: follows a gaze shift (a sustained look, a wave, or a look away) is where intent shows,
#: so these clips are a far better sensor than a cold tick.
FOLLOWUP = "followup"
FOLLOWUP_S = 8.0
#: The sensor of a preamble's clip of either kind (what the regime-aware POMDP expects a
#: preamble to buy).
PREAMBLE = "preamble"


def clip_kind(
    preamble: PreambleEvent | None,
    t_s: float | None = None,
    t_last_preamble_s: float | None = None,
    followup_s: float = FOLLOWUP_S,
) -> str:
    """``gaze``/``proxemic`` for a preamble's clip; ``followup`` for a plain clip ending at
    ``t_s`` within ``followup_s`` after the person's last preamble; else ``tick``."""
    if preamble is not None:
        return preamble.kind.value
    if t_s is None or t_last_preamble_s is None:
        return TICK
    return FOLLOWUP if 0.0 <= t_s - t_last_preamble_s <= followup_s else TICK


def apply_likelihood_ratio(p_interact: float, ratio: float) -> float:
    if ratio <= 0 or not np.isfinite(ratio):
        raise ConfigError(f"preamble likelihood ratio {ratio}; must be finite and > 0")
    return p_interact * ratio / (p_interact * ratio + (1.0 - p_interact))


@GATES.register("preamble")
class PreambleGate:
    """Stage I alone (the paper)."""

    name = "preamble"
    calls_without_preamble = False
    calls_after_approach = True

    def __init__(self, **_: object) -> None:
        pass

    def should_call(
        self,
        p_interact: float,
        preamble: PreambleEvent | None,
        t_s: float,
        kind: str | None = None,
    ) -> bool:
        return preamble is not None


@GATES.register("voi")
class VoiGate:
    """Call when EVOI(b) > c_vlm, whether or not a preamble fired. ``horizon`` > 1 values
    the answer as the first of several (:func:`expected_value_of_information`); the ones
    after a preamble's or a follow-up clip come from the follow-up sensor."""

    name = "voi"
    calls_without_preamble = True
    calls_after_approach = False

    def __init__(
        self,
        costs: Costs | None = None,
        sensor: SensorModel | None = None,
        sensors: Mapping[str, SensorModel] | None = None,
        horizon: int = 1,
        **_: object,
    ) -> None:
        self.costs = costs or Costs()
        self.sensor = sensor or SensorModel.symmetric()
        self.sensors = dict(sensors or {})
        if horizon < 1:
            raise ConfigError(f"{self.name} gate horizon = {horizon}; need >= 1")
        self.horizon = horizon

    def sensor_for(self, kind: str) -> SensorModel:
        return self.sensors.get(kind, self.sensor)

    def expected_gain(
        self, p_interact: float, preamble: PreambleEvent | None = None, kind: str | None = None
    ) -> float:
        k = kind or clip_kind(preamble)
        later = self.sensor_for(TICK if k == TICK else FOLLOWUP)
        return expected_value_of_information(
            p_interact, self.costs, self.sensor_for(k), self.horizon, later
        )

    def should_call(
        self,
        p_interact: float,
        preamble: PreambleEvent | None,
        t_s: float,
        kind: str | None = None,
    ) -> bool:
        return self.expected_gain(p_interact, preamble, kind) > self.costs.c_vlm


@GATES.register("both")
class BothGate(VoiGate):
    """At a preamble when the preamble-informed EVOI exceeds c_vlm; on a follow-up clip
    on the plain EVOI test (so it needs the layer's plain clips too)."""

    name = "both"

    def __init__(
        self,
        costs: Costs | None = None,
        sensor: SensorModel | None = None,
        sensors: Mapping[str, SensorModel] | None = None,
        preamble_lr: Mapping[TriggerKind, float] | None = None,
        horizon: int = 1,
        **_: object,
    ) -> None:
        super().__init__(costs=costs, sensor=sensor, sensors=sensors, horizon=horizon)
        self.preamble_lr = dict(DEFAULT_PREAMBLE_LR if preamble_lr is None else preamble_lr)

    def expected_gain(
        self, p_interact: float, preamble: PreambleEvent | None = None, kind: str | None = None
    ) -> float:
        if preamble is None:
            if kind == FOLLOWUP:
                return super().expected_gain(p_interact, None, kind)
            return 0.0
        ratio = self.preamble_lr.get(preamble.kind, 1.0)
        return super().expected_gain(apply_likelihood_ratio(p_interact, ratio), preamble, kind)
