"""The engine's settings as ROS parameters (the node's own are in :mod:`.settings`).

Every option of the engine behind the node (the detector, the backends and their
options, Stage I's thresholds, the reasoner's sampling) is a
:class:`~readtheroom.engine.ros2.settings.ParamSpec`, the plug-ins' options read from
their registries; :func:`engine_config_from` turns the values back into an
:class:`~readtheroom.engine.config.EngineConfig`. No rclpy here.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any, cast

from readtheroom.engine.config import EngineConfig
from readtheroom.engine.ros2.settings import ParamSpec, scalar_param
from readtheroom.errors import ConfigError
from readtheroom.options import option_specs
from readtheroom.registry import Registry

# -- the engine's -----------------------------------------------------------------------
#: Stage I thresholds that may change at run time; the window length and rate may not
#: (the detector was trained on them and the frame ring is sized by them).
TRIGGER_RETUNABLE = ("threshold", "near_m", "far_m", "merge_s", "hysteresis_m")
_TRIGGER_HELP = {
    "window_s": ("scored window length (the detector's)", 0.5, 10.0),
    "near_m": ("proxemic entry distance (Hall's personal zone)", 0.1, 10.0),
    "far_m": ("people beyond this for a whole window are not scored", 0.2, 20.0),
    "merge_s": ("triggers of one person closer than this are one event", 0.0, 10.0),
    "threshold": ("detector probability that makes a gaze trigger", 0.0, 1.0),
    "fps": ("the detector's time grid", 1.0, 240.0),
    "min_conf": ("keypoints under this confidence count as missing", 0.0, 1.0),
    "min_valid_frac": ("valid fraction a feature needs in a window", 0.01, 1.0),
    "max_gap_s": ("samples further apart are not interpolated", 0.01, 5.0),
    "hysteresis_m": ("a proxemic entry re-arms beyond near_m + this", 0.0, 2.0),
    "settle_s": ("head features of a track's first seconds count as missing", 0.0, 10.0),
}


def _registry_names(registry: Iterable[Any]) -> tuple[str, ...]:
    return tuple(plugin.name for plugin in registry)


def _plugin_option_specs(prefix: str, registry: Registry[Any]) -> list[ParamSpec]:
    """``<prefix>.<plug-in>.<option>`` for every option a flag could give."""
    return [
        ParamSpec(
            f"{prefix}.{plugin_name}.{o.name}",
            cast(type, o.kind),  # flag_options gives the scalar ones only
            o.default,
            f"{plugin_name}: {o.help}" + (f" ({o.unit})" if o.unit else ""),
            min=o.min,
            max=o.max,
            choices=tuple(map(str, o.choices)),
            unit=o.unit,
        )
        for plugin_name, o in registry.flag_options()
    ]


def engine_param_specs() -> tuple[ParamSpec, ...]:
    """Every engine option as a parameter, the plug-ins' options from their registries."""
    from readtheroom.decisions import GATES, POLICIES
    from readtheroom.engine.config import CACHE_MODES
    from readtheroom.perception import DEFAULT_BACKEND, POSE_BACKENDS
    from readtheroom.stage1 import DEFAULT_DETECTOR, TriggerConfig
    from readtheroom.stage2 import STRATEGIES, VLM_BACKENDS

    base = EngineConfig(model_path=Path())
    specs = [
        scalar_param("out", "", "folder for clips/ and decisions.jsonl; '' for none"),
        scalar_param(
            "detector",
            DEFAULT_DETECTOR,
            "gaze-shift detector: a registered name or a .skops file",
        ),
        scalar_param(
            "pose", DEFAULT_BACKEND, "pose backend", choices=_registry_names(POSE_BACKENDS)
        ),
        scalar_param("keypoints", "", "precomputed keypoints Parquet (replaces pose); '' for none"),
        scalar_param(
            "pose_width",
            base.pose_width_px or 0,
            "width pose runs at, px, aspect kept (0: the frame's own size)",
            min=0,
            max=8192,
        ),
        scalar_param(
            "pose_fps",
            -1.0,
            "rate pose runs at, Hz (-1: the detector's grid, trigger.fps; 0: every frame)",
            min=-1.0,
            max=240.0,
        ),
        scalar_param(
            "body_fps",
            -1.0,
            "rate the whole body runs at, Hz, carried by the face mesh between (-1: the "
            f"default, {_default_body()}; 0: every pose frame)",
            min=-1.0,
            max=240.0,
        ),
        scalar_param("vlm", base.vlm, "VLM backend", choices=_registry_names(VLM_BACKENDS)),
        scalar_param(
            "strategy", base.strategy, "prompting strategy", choices=_registry_names(STRATEGIES)
        ),
        scalar_param("prompts", base.prompts, "prompt set name (paper, explicit) or folder"),
        scalar_param("k", base.k, "samples per analysis (the paper's K)", min=1, max=50),
        scalar_param(
            "temperature",
            base.temperature,
            "VLM sampling temperature",
            min=0.0,
            max=2.0,
            reconfigurable=True,
        ),
        scalar_param(
            "eta",
            base.eta,
            "defer (Probe) when u_SC > eta (0.3: the paper's 4+/5 rule)",
            min=0.0,
            max=1.0,
            reconfigurable=True,
        ),
        scalar_param("seed", base.seed, "sampling seed", min=0, max=2**31 - 1),
        scalar_param("cache", "", "response cache file; '' for OUT/cache.sqlite or none"),
        scalar_param("cache_mode", base.cache_mode, "response cache mode", choices=CACHE_MODES),
        scalar_param("blur_bystanders", False, "blur faces of non-focal people in clips"),
        scalar_param("policy", base.policy, "decision policy", choices=_registry_names(POLICIES)),
        scalar_param(
            "gate", base.gate, "the decision layer's VLM call gate", choices=_registry_names(GATES)
        ),
        scalar_param("decision_model", "", "decision_model.json from `eval policies`; '' for none"),
        scalar_param(
            "pad_s", base.pad_s, "clip padding before and after the window", min=0.0, max=10.0
        ),
        scalar_param(
            "proxemic_s", base.proxemic_s, "clip length after a proxemic entry", min=0.0, max=10.0
        ),
    ]
    trigger = TriggerConfig()
    for field in dataclasses.fields(TriggerConfig):
        text, lo, hi = _TRIGGER_HELP[field.name]
        specs.append(
            scalar_param(
                f"trigger.{field.name}",
                float(getattr(trigger, field.name)),
                f"Stage I: {text}",
                min=lo,
                max=hi,
                reconfigurable=field.name in TRIGGER_RETUNABLE,
            )
        )
    specs += _plugin_option_specs("vlm_options", VLM_BACKENDS)
    specs += _plugin_option_specs("pose_options", POSE_BACKENDS)
    return tuple(specs)


def _plugin_values(
    values: Mapping[str, Any], prefix: str, registry: Any, plugin: str
) -> dict[str, Any]:
    """The options of ``plugin`` that differ from its own defaults (as a command line
    passes only the flags given)."""
    options = registry.plugin(plugin).options
    defaults = {o.name: o.default for o in option_specs(options)} if options else {}
    head = f"{prefix}.{plugin}."
    out = {}
    for name, value in values.items():
        key = name.removeprefix(head)
        if name.startswith(head) and value is not None and value != defaults.get(key):
            out[key] = value
    return out


def _default_body() -> str:
    from readtheroom.perception.head_led import DEFAULT_BODY_FPS

    if not DEFAULT_BODY_FPS:
        return "every pose frame"
    return f"{DEFAULT_BODY_FPS:g} Hz with the face mesh (mediapipe), else every pose frame"


def _pose_width(px: int) -> int | None:
    if 0 < px < 16:
        raise ConfigError(f"parameter pose_width {px}: use at least 16 px, or 0 for the frame's")
    return px or None


def _path(text: str) -> Path | None:
    return Path(text) if text else None


#: The parameters named as the EngineConfig fields they set, their values taken as they are.
_AS_THEIR_FIELDS = (
    "pose",
    "vlm",
    "strategy",
    "prompts",
    "k",
    "temperature",
    "eta",
    "seed",
    "pad_s",
    "proxemic_s",
    "cache_mode",
    "blur_bystanders",
    "policy",
    "gate",
)


def engine_config_from(values: Mapping[str, Any], **fixed: Any) -> EngineConfig:
    """The engine's parameters (by name) -> an EngineConfig; ``fixed`` sets the fields a
    node decides itself (``clip_dir``, ``history``, ``recording``). Raises ConfigError
    naming the parameter on a bad value or an unknown plug-in name."""
    from readtheroom.perception import POSE_BACKENDS
    from readtheroom.stage1 import TriggerConfig
    from readtheroom.stage2 import VLM_BACKENDS

    if not values["detector"]:
        raise ConfigError("no detector: pass --detector or -p detector:=FILE (or a name)")
    vlm_options = _plugin_values(values, "vlm_options", VLM_BACKENDS, values["vlm"])
    VLM_BACKENDS.options(values["vlm"], **vlm_options)  # a bad value: one line naming it
    pose = "precomputed" if values["keypoints"] else values["pose"]
    pose_options = _plugin_values(values, "pose_options", POSE_BACKENDS, pose)
    pose_options.pop("path", None)  # the precomputed backend's path is `keypoints`
    POSE_BACKENDS.options(pose, **pose_options)
    trigger = TriggerConfig(
        **{f.name: values[f"trigger.{f.name}"] for f in dataclasses.fields(TriggerConfig)}
    )
    return EngineConfig(
        **{name: values[name] for name in _AS_THEIR_FIELDS},
        model_path=Path(values["detector"]),
        pose_options=pose_options,
        keypoints_path=_path(values["keypoints"]),
        pose_width_px=_pose_width(values["pose_width"]),
        pose_fps=None if values["pose_fps"] < 0 else float(values["pose_fps"]),
        body_fps=None if values["body_fps"] < 0 else float(values["body_fps"]),
        vlm_options=vlm_options,
        trigger=trigger,
        cache_path=_path(values["cache"]),
        decision_model_path=_path(values["decision_model"]),
        **fixed,
    )
