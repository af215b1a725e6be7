"""The engine behind the node, configured by ROS parameters and retuned while it runs.

:class:`EngineFromParameters` is the node's engine factory when the engine's options are
parameters (``readtheroom ros2 run``): it lists the parameters to declare, builds the
:class:`~readtheroom.engine.config.EngineConfig` from their values once the node has
read them (a YAML file, ``-p`` overrides, the command line's flags as defaults), and
applies a change of the safe ones (Stage I's thresholds, eta, the VLM's temperature) to
the running engine. No rclpy here.
"""

from __future__ import annotations

import dataclasses
import logging
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

from readtheroom.engine.config import EngineConfig
from readtheroom.engine.ros2.engine_params import (
    TRIGGER_RETUNABLE,
    engine_config_from,
    engine_param_specs,
)
from readtheroom.engine.ros2.settings import ParamSpec, with_defaults
from readtheroom.errors import ConfigError

logger = logging.getLogger(__name__)

#: Events, outcomes and decisions the live engine keeps (its report is the topic): a
#: robot runs for hours, so the engine keeps only the recent past.
LIVE_HISTORY = 1000

#: The engine parameters that may change while the node runs.
RETUNABLE = frozenset({"temperature", "eta", *(f"trigger.{n}" for n in TRIGGER_RETUNABLE)})


def _check_detector(text: str) -> None:
    from readtheroom.stage1 import DETECTORS

    if not text:
        raise ConfigError("no detector: pass --detector FILE or -p detector:=FILE (or a name)")
    if Path(text).is_file() or text in DETECTORS.names():
        return
    raise ConfigError(
        f"detector {text}: no such file nor a registered detector "
        f"({', '.join(DETECTORS.names())}); check the path"
    )


def retuned(config: EngineConfig, changes: Mapping[str, Any]) -> EngineConfig:
    """``config`` with the run-time ``changes`` (parameter names) applied, checked as a
    fresh config would be (``near_m`` below ``far_m``, ...)."""
    bad = sorted(set(changes) - RETUNABLE)
    if bad:
        raise ConfigError(f"{bad[0]} is read at start-up only; restart the node to change it")
    trigger = {
        k.removeprefix("trigger."): v for k, v in changes.items() if k.startswith("trigger.")
    }
    top = {k: v for k, v in changes.items() if not k.startswith("trigger.")}
    return dataclasses.replace(
        config, trigger=dataclasses.replace(config.trigger, **trigger), **top
    )


def apply_to_engine(engine: Any, config: EngineConfig) -> None:
    """Hand a retuned config to a running :class:`~readtheroom.engine.Engine`: the
    trigger reads its thresholds every frame, the reasoner its sampling every call (a
    call already in flight keeps the values it started with)."""
    engine.config = config
    engine.trigger.config = config.trigger
    engine.decider.far_m = config.trigger.far_m
    engine.reasoner.temperature = config.temperature
    engine.reasoner.eta = config.eta


class EngineFromParameters:
    """An engine factory whose configuration is the node's parameters.

    ``defaults`` (parameter name -> value) replace the declared defaults: a command
    line's flags, so ``-p`` and a params file override them. ``build`` makes the engine
    (the real :class:`~readtheroom.engine.Engine` unless a test injects one).
    """

    def __init__(
        self,
        defaults: Mapping[str, Any] | None = None,
        *,
        history: int | None = LIVE_HISTORY,
        build: Callable[[EngineConfig, float], Any] | None = None,
    ) -> None:
        self.parameters: tuple[ParamSpec, ...] = with_defaults(engine_param_specs(), defaults or {})
        self.config: EngineConfig | None = None
        self._history = history
        self._build = build
        self._pose: Any = None

    def use_pose(self, pose: Any) -> None:
        """Give the engine this pose backend (the node's live ZED skeletons) instead of
        the one its ``pose`` parameter names."""
        self._pose = pose

    def configure(self, values: Mapping[str, Any]) -> None:
        """Read the parameter values; a bad one is a ConfigError naming it."""
        _check_detector(values["detector"])
        if values["keypoints"] and not Path(values["keypoints"]).is_file():
            raise ConfigError(f"keypoints {values['keypoints']}: no such file; check the path")
        self.config = engine_config_from(
            values,
            recording="ros2",
            clip_dir=Path(values["out"]) / "clips" if values["out"] else None,
            history=self._history,
        )

    def __call__(self, fps: float) -> Any:
        if self.config is None:
            raise ConfigError("the engine's parameters were not read: call configure() first")
        extra = {} if self._pose is None else {"pose": self._pose}
        if self._build is not None:
            return self._build(self.config, fps, **extra)
        from readtheroom.engine.engine import Engine

        return Engine(self.config, fps, **extra)

    def retune(self, engine: Any, changes: Mapping[str, Any]) -> None:
        """Apply run-time parameter changes to the config (and the engine, once it runs)."""
        if self.config is None:
            raise ConfigError("the engine's parameters were not read: call configure() first")
        config = retuned(self.config, changes)
        if engine is not None:
            apply_to_engine(engine, config)
        self.config = config
        logger.info("retuned: %s", ", ".join(f"{k}={v}" for k, v in sorted(changes.items())))
