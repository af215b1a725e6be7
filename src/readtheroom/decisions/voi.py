"""Gates: should this person's belief buy one more Stage II answer now?

- ``preamble``: the paper's Stage I gate alone. Call exactly when a preamble fired.
- ``voi``: value of information. Call when the expected gain in one-step decision value
  from one more answer, under the calibrated sensor model, exceeds ``c_vlm``:
  ``EVOI(b) = sum_k P(k | b) max_a U_a(b_k) - max_a U_a(b)`` (appendix "POMDP Soundness").
- ``both``: a preamble is evidence. At a preamble, the belief is first moved by the
  preamble's likelihood ratio ``P(preamble | I) / P(preamble | N)`` (by kind), which pushes
  it towards the region where one answer can change the decision; the VLM is called when
  the expected gain *there* exceeds ``c_vlm``. Without a preamble there is no call, so
  ``both`` never calls more than ``preamble``.

``should_call(p_interact, preamble, t_s) -> bool`` is pure; ``t_s`` is for gates that
rate-limit and is unused by these three. ``sensors`` (optional, by clip kind: ``gaze``,
``proxemic``, ``tick``) lets the gain use the sensor of the clip a call would send: the
preamble's clip, or a plain 2 s ``tick`` without one.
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
    name: str

    def should_call(
        self, p_interact: float, preamble: PreambleEvent | None, t_s: float
    ) -> bool: ...


GATES: Registry[Gate] = Registry("gate")


def expected_value_of_information(p_interact: float, costs: Costs, sensor: SensorModel) -> float:
    """Expected one-step decision value after one more answer minus the value now (>= 0)."""
    p_obs, post = sensor.posteriors(np.array([float(p_interact)]))
    after = float((p_obs[0] * costs.utilities(post[0]).max(axis=1)).sum())
    now = float(costs.utilities(p_interact).max())
    return max(after - now, 0.0)


#: Defaults for ``both`` until fitted: a gaze shift is much more common among
#: interactants; a proxemic entry happens to everyone the robot drives up to.
DEFAULT_PREAMBLE_LR: Mapping[TriggerKind, float] = {
    TriggerKind.GAZE: 3.0,
    TriggerKind.PROXEMIC: 1.0,
}


#: The clip kind of a call without a preamble: the last 2 s of the person's track.
TICK = "tick"


def clip_kind(preamble: PreambleEvent | None) -> str:
    return TICK if preamble is None else preamble.kind.value


def apply_likelihood_ratio(p_interact: float, ratio: float) -> float:
    if ratio <= 0 or not np.isfinite(ratio):
        raise ConfigError(f"preamble likelihood ratio {ratio}; must be finite and > 0")
    return p_interact * ratio / (p_interact * ratio + (1.0 - p_interact))


@GATES.register("preamble")
class PreambleGate:
    """Stage I alone (the paper)."""

    name = "preamble"

    def __init__(self, **_: object) -> None:
        pass

    def should_call(self, p_interact: float, preamble: PreambleEvent | None, t_s: float) -> bool:
        return preamble is not None


@GATES.register("voi")
class VoiGate:
    """Call when EVOI(b) > c_vlm, whether or not a preamble fired."""

    name = "voi"

    def __init__(
        self,
        costs: Costs | None = None,
        sensor: SensorModel | None = None,
        sensors: Mapping[str, SensorModel] | None = None,
        **_: object,
    ) -> None:
        self.costs = costs or Costs()
        self.sensor = sensor or SensorModel.symmetric()
        self.sensors = dict(sensors or {})

    def sensor_for(self, preamble: PreambleEvent | None) -> SensorModel:
        return self.sensors.get(clip_kind(preamble), self.sensor)

    def expected_gain(self, p_interact: float, preamble: PreambleEvent | None = None) -> float:
        return expected_value_of_information(p_interact, self.costs, self.sensor_for(preamble))

    def should_call(self, p_interact: float, preamble: PreambleEvent | None, t_s: float) -> bool:
        return self.expected_gain(p_interact, preamble) > self.costs.c_vlm


@GATES.register("both")
class BothGate(VoiGate):
    """Only at a preamble, and only when the preamble-informed EVOI exceeds c_vlm."""

    name = "both"

    def __init__(
        self,
        costs: Costs | None = None,
        sensor: SensorModel | None = None,
        sensors: Mapping[str, SensorModel] | None = None,
        preamble_lr: Mapping[TriggerKind, float] | None = None,
        **_: object,
    ) -> None:
        super().__init__(costs=costs, sensor=sensor, sensors=sensors)
        self.preamble_lr = dict(DEFAULT_PREAMBLE_LR if preamble_lr is None else preamble_lr)

    def expected_gain(self, p_interact: float, preamble: PreambleEvent | None = None) -> float:
        if preamble is None:
            return 0.0
        ratio = self.preamble_lr.get(preamble.kind, 1.0)
        return super().expected_gain(apply_likelihood_ratio(p_interact, ratio), preamble)
