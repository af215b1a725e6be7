"""The node's settings as ROS parameters, without importing rclpy.

Every setting of the node (topics, timing) and of the engine behind it (the detector,
the backends and their options, Stage I's thresholds, the reasoner's sampling) is a
:class:`ParamSpec`: name, type, default, description, range or choices, and whether it
may change while the node runs. :mod:`readtheroom.engine.ros2.node` declares them with
rclpy (``ParameterDescriptor`` with ``IntegerRange`` / ``FloatingPointRange``), and
docs/ros2.md's parameter table is generated from the same list
(``python -m readtheroom.engine.ros2.settings``), so the three cannot drift apart.

Names with a dot are namespaces (``trigger.threshold``; ``vlm_options.gemini.model``),
nested in a YAML params file as usual. An empty string is "none" for a topic or a path;
options whose default is "not set" are declared by type without a value.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from readtheroom.engine.config import EngineConfig
from readtheroom.errors import ConfigError
from readtheroom.options import option_specs
from readtheroom.recordings.writer import (
    DEFAULT_DEPTH_TOPIC,
    DEFAULT_RGB_TOPIC,
    DEFAULT_TWIST_TOPIC,
)

DEFAULT_DECISION_TOPIC = "/readtheroom/decision"
DEFAULT_IMAGE_TOPIC = "/readtheroom/annotated"
DEFAULT_TYPED_DECISION_TOPIC = "/readtheroom/decisions"
DEFAULT_CALL_STATUS_TOPIC = "/readtheroom/call_status"
DEFAULT_TRIGGER_TOPIC = "/readtheroom/triggers"
#: The ZED wrapper's body tracking topic (zed_msgs/ObjectsStamped), for zed_topic.
ZED_SKELETONS_TOPIC = "/zed/zed_node/body_trk/skeletons"
NODE_NAME = "readtheroom"

Scalar = bool | int | float | str


@dataclass(frozen=True)
class NodeConfig:
    """Topics and timing of the node. An empty topic name switches that stream off.

    ``rgb_compressed=None`` takes CompressedImage when the topic ends in ``/compressed``
    (the image_transport convention). ``fps=None`` measures the rate from the first
    ``fps_probe_frames`` stamps; depth pairs with RGB within half a frame period, as in
    the bag reader (:class:`~readtheroom.engine.ros2.convert.StampPairer`). ``reliable``
    subscribes RELIABLE with ``queue_depth`` (replays that must not drop a frame); the
    default is the sensor-data profile (best effort, shallow queue: under load the node
    drops frames instead of falling behind).
    """

    rgb_topic: str = DEFAULT_RGB_TOPIC + "/compressed"
    rgb_compressed: bool | None = None
    depth_topic: str = DEFAULT_DEPTH_TOPIC
    twist_topic: str = DEFAULT_TWIST_TOPIC
    decision_topic: str = DEFAULT_DECISION_TOPIC
    image_topic: str = DEFAULT_IMAGE_TOPIC
    typed_decision_topic: str = DEFAULT_TYPED_DECISION_TOPIC
    call_status_topic: str = DEFAULT_CALL_STATUS_TOPIC
    trigger_topic: str = DEFAULT_TRIGGER_TOPIC
    hri_topics: bool = True
    zed_topic: str = ""
    fps: float | None = None
    fps_probe_frames: int = 8
    max_wait_s: float = 0.3
    reliable: bool = False
    queue_depth: int = 5
    close_timeout_s: float = 120.0
    poll_hz: float = 10.0
    diagnostics_hz: float = 1.0
    node_name: str = NODE_NAME

    @property
    def compressed(self) -> bool:
        if self.rgb_compressed is not None:
            return self.rgb_compressed
        return self.rgb_topic.rstrip("/").endswith("/compressed")


@dataclass(frozen=True)
class ParamSpec:
    """One ROS parameter. ``kind`` is bool, int, float or str; ``default=None`` declares
    it by type only (unset until given). ``reconfigurable`` ones may be set while the node
    runs (``ros2 param set``); the others are read-only once the node has started."""

    name: str
    kind: type
    default: Scalar | None
    description: str
    min: float | None = None
    max: float | None = None
    choices: tuple[str, ...] = ()
    reconfigurable: bool = False
    unit: str = ""

    def accepts(self) -> str:
        if self.choices:
            return " | ".join(self.choices)
        if self.min is not None and self.max is not None:
            return f"{self.min:g} .. {self.max:g}"
        if self.min is not None:
            return f">= {self.min:g}"
        if self.max is not None:
            return f"<= {self.max:g}"
        return ""


def _spec(name: str, default: Scalar, description: str, **kw: Any) -> ParamSpec:
    return ParamSpec(name, type(default), default, description, **kw)


# -- the node's own ---------------------------------------------------------------------
_NODE = NodeConfig()
RGB_FORMATS = ("auto", "compressed", "raw")

NODE_PARAMS: tuple[ParamSpec, ...] = (
    _spec("rgb_topic", _NODE.rgb_topic, "camera topic (remappable with -r as well)"),
    _spec(
        "rgb_format",
        "auto",
        "auto: CompressedImage if rgb_topic ends in /compressed, else Image",
        choices=RGB_FORMATS,
    ),
    _spec("depth_topic", _NODE.depth_topic, "depth Image, 32FC1 m or 16UC1 mm; '' for none"),
    _spec("twist_topic", _NODE.twist_topic, "geometry_msgs/Twist velocity commands; '' for none"),
    _spec("decision_topic", _NODE.decision_topic, "decisions as std_msgs/String JSON"),
    _spec("image_topic", _NODE.image_topic, "annotated rgb8 Image; '' for none"),
    _spec(
        "typed_decision_topic",
        _NODE.typed_decision_topic,
        "decisions as readtheroom_msgs/Decision; '' for none",
    ),
    _spec(
        "call_status_topic",
        _NODE.call_status_topic,
        "Stage II outcomes as readtheroom_msgs/CallStatus; '' for none",
    ),
    _spec(
        "trigger_topic",
        _NODE.trigger_topic,
        "Stage I events as readtheroom_msgs/Trigger; '' for none",
    ),
    _spec("hri_topics", True, "publish ROS4HRI /humans/persons/... (hri_msgs)"),
    _spec(
        "zed_topic",
        "",
        f"zed_msgs/ObjectsStamped skeletons to use instead of pose on the images "
        f"(the ZED wrapper's: {ZED_SKELETONS_TOPIC}); '' for none",
    ),
    _spec("fps", 0.0, "camera rate; 0 measures it from the first 8 stamps", min=0.0, max=240.0),
    _spec("reliable", False, "subscribe RELIABLE, queue 100, instead of best effort, 5"),
    _spec("max_wait_s", _NODE.max_wait_s, "how long an RGB waits for its depth", min=0.0, max=5.0),
    _spec(
        "close_timeout_s",
        _NODE.close_timeout_s,
        "how long the drain waits for Stage II",
        min=0.0,
        max=3600.0,
    ),
    _spec("poll_hz", _NODE.poll_hz, "how often ready answers are collected", min=0.0, max=100.0),
    _spec(
        "diagnostics_hz", _NODE.diagnostics_hz, "/diagnostics rate; 0 for none", min=0.0, max=10.0
    ),
)


def node_config_from(values: Mapping[str, Any], base: NodeConfig | None = None) -> NodeConfig:
    """The node's parameters (by name) -> :class:`NodeConfig`; what no parameter sets
    (the queue depth while ``reliable`` is unchanged, the node name) comes from ``base``."""
    base = base or NodeConfig()
    fmt = values["rgb_format"]
    reliable = bool(values["reliable"])
    depth = base.queue_depth if reliable == base.reliable else 100 if reliable else 5
    return dataclasses.replace(
        base,
        rgb_topic=values["rgb_topic"],
        rgb_compressed=None if fmt == "auto" else fmt == "compressed",
        depth_topic=values["depth_topic"],
        twist_topic=values["twist_topic"],
        decision_topic=values["decision_topic"],
        image_topic=values["image_topic"],
        typed_decision_topic=values["typed_decision_topic"],
        call_status_topic=values["call_status_topic"],
        trigger_topic=values["trigger_topic"],
        hri_topics=bool(values["hri_topics"]),
        zed_topic=values["zed_topic"],
        fps=values["fps"] or None,
        reliable=reliable,
        queue_depth=depth,
        max_wait_s=values["max_wait_s"],
        close_timeout_s=values["close_timeout_s"],
        poll_hz=values["poll_hz"],
        diagnostics_hz=values["diagnostics_hz"],
    )


def node_values(config: NodeConfig) -> dict[str, Scalar]:
    """:class:`NodeConfig` -> the node's parameter values (the declared defaults)."""
    fmt = (
        "auto"
        if config.rgb_compressed is None
        else "compressed"
        if config.rgb_compressed
        else "raw"
    )
    return {
        "rgb_topic": config.rgb_topic,
        "rgb_format": fmt,
        "depth_topic": config.depth_topic,
        "twist_topic": config.twist_topic,
        "decision_topic": config.decision_topic,
        "image_topic": config.image_topic,
        "typed_decision_topic": config.typed_decision_topic,
        "call_status_topic": config.call_status_topic,
        "trigger_topic": config.trigger_topic,
        "hri_topics": config.hri_topics,
        "zed_topic": config.zed_topic,
        "fps": config.fps or 0.0,
        "reliable": config.reliable,
        "max_wait_s": config.max_wait_s,
        "close_timeout_s": config.close_timeout_s,
        "poll_hz": config.poll_hz,
        "diagnostics_hz": config.diagnostics_hz,
    }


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


def _plugin_option_specs(prefix: str, registry: Iterable[Any]) -> list[ParamSpec]:
    """``<prefix>.<plug-in>.<option>`` for every option a flag could give."""
    out = []
    for plugin in registry:
        if plugin.options is None:
            continue
        for o in option_specs(plugin.options):
            if not (o.cli and o.kind):
                continue
            unit = f" ({o.unit})" if o.unit else ""
            out.append(
                ParamSpec(
                    f"{prefix}.{plugin.name}.{o.name}",
                    o.kind,
                    o.default,
                    f"{plugin.name}: {o.help}{unit}",
                    min=o.min,
                    max=o.max,
                    choices=tuple(map(str, o.choices)),
                    unit=o.unit,
                )
            )
    return out


def engine_param_specs() -> tuple[ParamSpec, ...]:
    """Every engine option as a parameter, the plug-ins' options from their registries."""
    from readtheroom.decisions import GATES, POLICIES
    from readtheroom.engine.config import CACHE_MODES
    from readtheroom.perception import DEFAULT_BACKEND, POSE_BACKENDS
    from readtheroom.stage1 import DEFAULT_DETECTOR, TriggerConfig
    from readtheroom.stage2 import STRATEGIES, VLM_BACKENDS

    base = EngineConfig(model_path=Path())
    specs = [
        _spec("out", "", "folder for clips/ and decisions.jsonl; '' for none"),
        _spec(
            "detector",
            DEFAULT_DETECTOR,
            "gaze-shift detector: a registered name or a .skops file",
        ),
        _spec("pose", DEFAULT_BACKEND, "pose backend", choices=_registry_names(POSE_BACKENDS)),
        _spec("keypoints", "", "precomputed keypoints Parquet (replaces pose); '' for none"),
        _spec(
            "pose_width",
            base.pose_width_px or 0,
            "width pose runs at, px, aspect kept (0: the frame's own size)",
            min=0,
            max=8192,
        ),
        _spec(
            "pose_fps",
            -1.0,
            "rate pose runs at, Hz (-1: the detector's grid, trigger.fps; 0: every frame)",
            min=-1.0,
            max=240.0,
        ),
        _spec("vlm", base.vlm, "VLM backend", choices=_registry_names(VLM_BACKENDS)),
        _spec("strategy", base.strategy, "prompting strategy", choices=_registry_names(STRATEGIES)),
        _spec("prompts", base.prompts, "prompt set name (paper, explicit) or folder"),
        _spec("k", base.k, "samples per analysis (the paper's K)", min=1, max=50),
        _spec(
            "temperature",
            base.temperature,
            "VLM sampling temperature",
            min=0.0,
            max=2.0,
            reconfigurable=True,
        ),
        _spec(
            "eta",
            base.eta,
            "defer (Probe) when u_SC > eta (0.3: the paper's 4+/5 rule)",
            min=0.0,
            max=1.0,
            reconfigurable=True,
        ),
        _spec("seed", base.seed, "sampling seed", min=0, max=2**31 - 1),
        _spec("cache", "", "response cache file; '' for OUT/cache.sqlite or none"),
        _spec("cache_mode", base.cache_mode, "response cache mode", choices=CACHE_MODES),
        _spec("blur_bystanders", False, "blur faces of non-focal people in clips"),
        _spec("policy", base.policy, "decision policy", choices=_registry_names(POLICIES)),
        _spec(
            "gate", base.gate, "the decision layer's VLM call gate", choices=_registry_names(GATES)
        ),
        _spec("decision_model", "", "decision_model.json from `eval policies`; '' for none"),
        _spec("pad_s", base.pad_s, "clip padding before and after the window", min=0.0, max=10.0),
        _spec(
            "proxemic_s", base.proxemic_s, "clip length after a proxemic entry", min=0.0, max=10.0
        ),
    ]
    trigger = TriggerConfig()
    for field in dataclasses.fields(TriggerConfig):
        text, lo, hi = _TRIGGER_HELP[field.name]
        specs.append(
            _spec(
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


def with_defaults(specs: Iterable[ParamSpec], defaults: Mapping[str, Any]) -> tuple[ParamSpec, ...]:
    """``specs`` with the defaults given (a command line's flags) in place of their own."""
    known = {s.name for s in specs}
    unknown = sorted(set(defaults) - known)
    if unknown:
        raise ConfigError(f"no parameter {unknown[0]!r}; see docs/ros2.md for the list")
    return tuple(
        dataclasses.replace(s, default=defaults[s.name]) if s.name in defaults else s for s in specs
    )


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


def _pose_width(px: int) -> int | None:
    if 0 < px < 16:
        raise ConfigError(f"parameter pose_width {px}: use at least 16 px, or 0 for the frame's")
    return px or None


def _path(text: str) -> Path | None:
    return Path(text) if text else None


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
        model_path=Path(values["detector"]),
        pose=values["pose"],
        pose_options=pose_options,
        keypoints_path=_path(values["keypoints"]),
        pose_width_px=_pose_width(values["pose_width"]),
        pose_fps=None if values["pose_fps"] < 0 else float(values["pose_fps"]),
        vlm=values["vlm"],
        vlm_options=vlm_options,
        strategy=values["strategy"],
        prompts=values["prompts"],
        k=values["k"],
        temperature=values["temperature"],
        eta=values["eta"],
        seed=values["seed"],
        trigger=trigger,
        pad_s=values["pad_s"],
        proxemic_s=values["proxemic_s"],
        cache_path=_path(values["cache"]),
        cache_mode=values["cache_mode"],
        blur_bystanders=values["blur_bystanders"],
        policy=values["policy"],
        gate=values["gate"],
        decision_model_path=_path(values["decision_model"]),
        **fixed,
    )


def check_choices(specs: Iterable[ParamSpec], values: Mapping[str, Any]) -> None:
    """ROS ranges cover numbers only: a string parameter with choices is checked here."""
    for spec in specs:
        value = values.get(spec.name)
        if spec.choices and value is not None and value not in spec.choices:
            raise ConfigError(
                f"parameter {spec.name}={value!r}: choose one of {', '.join(spec.choices)}"
            )
