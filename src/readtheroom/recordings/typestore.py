"""The default typestore: ROS 2 Humble plus the message types the paper's robot records.

ROS 2 Humble sqlite3 bags embed no message definitions, so ``rosbags.AnyReader`` can only
deserialize them with a default typestore. Ours is rosbags' ROS 2 Humble store plus
``audio_common_msgs`` (the ReSpeaker's audio) and ``zed_msgs`` (the ZED wrapper's body
tracking, ``ObjectsStamped``). Bags that do embed definitions (MCAP, ROS 1, Iron+ sqlite3)
are read with their own definitions; this store is only the fallback.

``zed_msgs/Object`` gained a trailing ``skeleton_keypoint_confidence`` field in zed_msgs
4.2.5 (2025). Without embedded definitions the two layouts cannot be told apart from the
topic type, so :func:`deserialize_zed_objects` tries the current layout and falls back to
the legacy one.
"""

from __future__ import annotations

import functools
from typing import Any

from rosbags.interfaces import Nodetype
from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from rosbags.typesys.store import Typestore

AUDIO_DATA = "audio_common_msgs/msg/AudioData"
AUDIO_DATA_STAMPED = "audio_common_msgs/msg/AudioDataStamped"
AUDIO_INFO = "audio_common_msgs/msg/AudioInfo"
ZED_OBJECTS = "zed_msgs/msg/ObjectsStamped"

_AUDIO_MSGS: dict[str, str] = {
    AUDIO_DATA: "uint8[] data\n",
    AUDIO_DATA_STAMPED: "std_msgs/Header header\naudio_common_msgs/AudioData audio\n",
    AUDIO_INFO: (
        "uint8 channels\nuint32 sample_rate\nstring sample_format\n"
        "uint32 bitrate\nstring coding_format\n"
    ),
}

# zed-ros2-interfaces msg/*.msg (the zed_msgs package).
_ZED_OBJECT_FIELDS = """\
string label
int16 label_id
string sublabel
float32 confidence
float32[3] position
float32[6] position_covariance
float32[3] velocity
bool tracking_available
int8 tracking_state
int8 action_state
zed_msgs/BoundingBox2Di bounding_box_2d
zed_msgs/BoundingBox3D bounding_box_3d
float32[3] dimensions_3d
bool skeleton_available
int8 body_format
zed_msgs/BoundingBox2Df head_bounding_box_2d
zed_msgs/BoundingBox3D head_bounding_box_3d
float32[3] head_position
zed_msgs/Skeleton2D skeleton_2d
zed_msgs/Skeleton3D skeleton_3d
"""
_ZED_MSGS_COMMON: dict[str, str] = {
    "zed_msgs/msg/Keypoint2Di": "uint32[2] kp\n",
    "zed_msgs/msg/Keypoint2Df": "float32[2] kp\n",
    "zed_msgs/msg/Keypoint3D": "float32[3] kp\n",
    "zed_msgs/msg/BoundingBox2Di": "zed_msgs/Keypoint2Di[4] corners\n",
    "zed_msgs/msg/BoundingBox2Df": "zed_msgs/Keypoint2Df[4] corners\n",
    "zed_msgs/msg/BoundingBox3D": "zed_msgs/Keypoint3D[8] corners\n",
    "zed_msgs/msg/Skeleton2D": "zed_msgs/Keypoint2Df[70] keypoints\n",
    "zed_msgs/msg/Skeleton3D": "zed_msgs/Keypoint3D[70] keypoints\n",
    ZED_OBJECTS: "std_msgs/Header header\nzed_msgs/Object[] objects\n",
}
_ZED_OBJECT_CURRENT = _ZED_OBJECT_FIELDS + "float32[70] skeleton_keypoint_confidence\n"
_ZED_OBJECT_LEGACY = _ZED_OBJECT_FIELDS


def _register(store: Typestore, msgs: dict[str, str]) -> None:
    types: dict[str, Any] = {}
    for name, text in msgs.items():
        types.update(get_types_from_msg(text, name))
    store.register(types)


def _build(object_def: str) -> Typestore:
    store = get_typestore(Stores.ROS2_HUMBLE)
    _register(store, _AUDIO_MSGS)
    _register(store, {**_ZED_MSGS_COMMON, "zed_msgs/msg/Object": object_def})
    return store


@functools.cache
def default_typestore() -> Typestore:
    """ROS 2 Humble + audio_common_msgs + zed_msgs (current layout). Cached, shared."""
    return _build(_ZED_OBJECT_CURRENT)


# What the frame pipeline deserializes. AnyReader registers every type of its default
# typestore on each open (about 0.5 s for all of Humble); a store of just these and
# their nested types opens a bag several times faster. Other topics of a bag without
# definitions fall back to the full store (see BagRecording.messages).
PIPELINE_TYPES: tuple[str, ...] = (
    "sensor_msgs/msg/Image",
    "sensor_msgs/msg/CompressedImage",
    "sensor_msgs/msg/CameraInfo",
    "geometry_msgs/msg/Twist",
    "geometry_msgs/msg/TwistStamped",
    AUDIO_DATA,
    AUDIO_DATA_STAMPED,
    AUDIO_INFO,
    ZED_OBJECTS,
)


def _closure(store: Typestore, roots: tuple[str, ...]) -> dict[str, Any]:
    """``roots`` and every type nested in them, as fielddefs."""
    out: dict[str, Any] = {}
    todo = list(roots)
    while todo:
        name = todo.pop()
        if name in out:
            continue
        out[name] = store.fielddefs[name]
        for _, (node, spec) in out[name][1]:
            while node in (Nodetype.ARRAY, Nodetype.SEQUENCE):  # peel [T] / T[n]
                (node, spec), _n = spec
            if node == Nodetype.NAME:
                todo.append(spec)
    return out


@functools.cache
def pipeline_typestore() -> Typestore:
    """The pipeline's message types only (see PIPELINE_TYPES). Cached, shared."""
    store = get_typestore(Stores.EMPTY)
    store.register(_closure(default_typestore(), PIPELINE_TYPES))
    return store


@functools.cache
def _legacy_zed_typestore() -> Typestore:
    return _build(_ZED_OBJECT_LEGACY)


def deserialize_zed_objects(raw: bytes, *, ros1: bool = False) -> Any:
    """Deserialize a ``zed_msgs/msg/ObjectsStamped`` from a bag without definitions."""
    last: Exception | None = None
    for store in (default_typestore(), _legacy_zed_typestore()):
        try:
            if ros1:
                return store.deserialize_ros1(raw, ZED_OBJECTS)
            return store.deserialize_cdr(raw, ZED_OBJECTS)
        except Exception as err:  # rosbags raises several types on a layout mismatch
            last = err
    assert last is not None
    raise last
