"""The node's settings as ROS parameters, without importing rclpy.

Every setting of the node (topics, timing, where the people come from) and of the
engine behind it (:mod:`.engine_params`) is a :class:`ParamSpec`: name, type, default,
description, range or choices, and whether it may change while the node runs.
:mod:`.parameters` declares them with rclpy (``ParameterDescriptor`` with
``IntegerRange`` / ``FloatingPointRange``), and docs/ros2.md's parameter table and the
sample params file are generated from the same lists (``python -m
readtheroom.engine.ros2.reference``), so the three cannot drift apart.

Names with a dot are namespaces (``trigger.threshold``; ``vlm_options.gemini.model``),
nested in a YAML params file as usual. An empty string is "none" for a topic or a path;
options whose default is "not set" are declared by type without a value.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from typing import Any

from readtheroom.errors import ConfigError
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
    keypoint_source: str = "auto"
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

    @property
    def keypoints(self) -> str:
        """Where the people come from: ``pose`` (the engine's pose backend on the
        images), ``zed`` (ObjectsStamped on ``zed_topic``) or ``hri`` (ROS4HRI bodies);
        ``auto`` is ``zed`` when ``zed_topic`` is set, else ``pose``."""
        if self.keypoint_source == "auto":
            return "zed" if self.zed_topic else "pose"
        return self.keypoint_source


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


def scalar_param(name: str, default: Scalar, description: str, **kw: Any) -> ParamSpec:
    """A parameter whose type is its default's."""
    return ParamSpec(name, type(default), default, description, **kw)


# -- the node's own ---------------------------------------------------------------------
_NODE = NodeConfig()
RGB_FORMATS = ("auto", "compressed", "raw")
KEYPOINT_SOURCES = ("auto", "pose", "zed", "hri")
#: ROS4HRI (REP-155) body topics: the tracked list and, per body, <ns>/<id>/skeleton2d.
HRI_BODIES_NS = "/humans/bodies"

# The node's numeric settings: (name, default, description, min, max).
_TIMING: tuple[tuple[str, Scalar, str, float, float], ...] = (
    ("fps", 0.0, "camera rate; 0 measures it from the first 8 stamps", 0.0, 240.0),
    ("max_wait_s", _NODE.max_wait_s, "how long an RGB waits for its depth", 0.0, 5.0),
    ("close_timeout_s", _NODE.close_timeout_s, "how long the drain waits for Stage II", 0, 3600),
    ("poll_hz", _NODE.poll_hz, "how often ready answers are collected", 0.0, 100.0),
    ("diagnostics_hz", _NODE.diagnostics_hz, "/diagnostics rate; 0 for none", 0.0, 10.0),
)

NODE_PARAMS: tuple[ParamSpec, ...] = (
    scalar_param("rgb_topic", _NODE.rgb_topic, "camera topic (remappable with -r as well)"),
    scalar_param(
        "rgb_format",
        "auto",
        "auto: CompressedImage if rgb_topic ends in /compressed, else Image",
        choices=RGB_FORMATS,
    ),
    scalar_param("depth_topic", _NODE.depth_topic, "depth Image, 32FC1 m or 16UC1 mm; '' for none"),
    scalar_param(
        "twist_topic", _NODE.twist_topic, "geometry_msgs/Twist velocity commands; '' for none"
    ),
    scalar_param("decision_topic", _NODE.decision_topic, "decisions as std_msgs/String JSON"),
    scalar_param("image_topic", _NODE.image_topic, "annotated rgb8 Image; '' for none"),
    scalar_param(
        "typed_decision_topic",
        _NODE.typed_decision_topic,
        "decisions as readtheroom_msgs/Decision; '' for none",
    ),
    scalar_param(
        "call_status_topic",
        _NODE.call_status_topic,
        "Stage II outcomes as readtheroom_msgs/CallStatus; '' for none",
    ),
    scalar_param(
        "trigger_topic",
        _NODE.trigger_topic,
        "Stage I events as readtheroom_msgs/Trigger; '' for none",
    ),
    scalar_param("hri_topics", True, "publish ROS4HRI /humans/persons/... (hri_msgs)"),
    scalar_param(
        "zed_topic",
        "",
        f"zed_msgs/ObjectsStamped skeletons to use instead of pose on the images "
        f"(the ZED wrapper's: {ZED_SKELETONS_TOPIC}); '' for none",
    ),
    scalar_param("reliable", False, "subscribe RELIABLE, queue 100, instead of best effort, 5"),
    scalar_param(
        "keypoint_source",
        _NODE.keypoint_source,
        "people from: pose (on the images), zed (zed_topic), hri (ROS4HRI "
        f"{HRI_BODIES_NS}/<id>/skeleton2d); auto: zed if zed_topic is set, else pose",
        choices=KEYPOINT_SOURCES,
    ),
    *(scalar_param(name, default, text, min=lo, max=hi) for name, default, text, lo, hi in _TIMING),
)


#: The node's parameters that are NodeConfig fields of the same name and value.
_AS_IS = (
    "rgb_topic",
    "depth_topic",
    "twist_topic",
    "decision_topic",
    "image_topic",
    "typed_decision_topic",
    "call_status_topic",
    "trigger_topic",
    "hri_topics",
    "zed_topic",
    "keypoint_source",
    "reliable",
    "max_wait_s",
    "close_timeout_s",
    "poll_hz",
    "diagnostics_hz",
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
        **{name: values[name] for name in _AS_IS},
        rgb_compressed=None if fmt == "auto" else fmt == "compressed",
        fps=values["fps"] or None,
        queue_depth=depth,
    )


def node_values(config: NodeConfig) -> dict[str, Scalar]:
    """:class:`NodeConfig` -> the node's parameter values (the declared defaults)."""
    compressed = config.rgb_compressed
    fmt = "auto" if compressed is None else "compressed" if compressed else "raw"
    return {
        **{name: getattr(config, name) for name in _AS_IS},
        "rgb_format": fmt,
        "fps": config.fps or 0.0,
    }


def with_defaults(specs: Iterable[ParamSpec], defaults: Mapping[str, Any]) -> tuple[ParamSpec, ...]:
    """``specs`` with the defaults given (a command line's flags) in place of their own."""
    known = {s.name for s in specs}
    unknown = sorted(set(defaults) - known)
    if unknown:
        raise ConfigError(f"no parameter {unknown[0]!r}; see docs/ros2.md for the list")
    return tuple(
        dataclasses.replace(s, default=defaults[s.name]) if s.name in defaults else s for s in specs
    )


def check_choices(specs: Iterable[ParamSpec], values: Mapping[str, Any]) -> None:
    """ROS ranges cover numbers only: a string parameter with choices is checked here."""
    for spec in specs:
        value = values.get(spec.name)
        if spec.choices and value is not None and value not in spec.choices:
            raise ConfigError(
                f"parameter {spec.name}={value!r}: choose one of {', '.join(spec.choices)}"
            )
