"""Robot recordings in and out: ROS 2 / ROS 1 bags and videos streamed as Frames.

    with open_recording("episode_001/bag") as rec:
        for frame in rec.frames():
            frame.rgb, frame.depth_m, frame.twist, frame.audio

:class:`BagWriter` writes real bags (sqlite3, MCAP, ROS 1) for the simulator and tests.
"""

import importlib
from typing import TYPE_CHECKING

from readtheroom.recordings.decode import (
    DEPTH_ENCODINGS,
    RGB_ENCODINGS,
    decode_audio,
    decode_depth,
    decode_image,
    decode_twist,
)
from readtheroom.recordings.reader import (
    Recording,
    RecordingInfo,
    TopicSummary,
    is_recording,
    open_recording,
    recording_name,
)

if TYPE_CHECKING:
    from readtheroom.recordings.typestore import default_typestore, deserialize_zed_objects
    from readtheroom.recordings.writer import (
        DEFAULT_AUDIO_TOPIC,
        DEFAULT_DEPTH_TOPIC,
        DEFAULT_RGB_TOPIC,
        DEFAULT_TWIST_TOPIC,
        EPOCH_NS,
        BagWriter,
    )

# A video's run reads no bag and writes none: the bag writers (rosbags' and yaml) and the
# message type store are imported at their first use, not with the package (0.1 s of
# every command's start-up).
_LAZY = {
    "DEFAULT_AUDIO_TOPIC": "writer",
    "DEFAULT_DEPTH_TOPIC": "writer",
    "DEFAULT_RGB_TOPIC": "writer",
    "DEFAULT_TWIST_TOPIC": "writer",
    "EPOCH_NS": "writer",
    "BagWriter": "writer",
    "default_typestore": "typestore",
    "deserialize_zed_objects": "typestore",
}


def __getattr__(name: str) -> object:
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    return getattr(importlib.import_module(f"{__name__}.{module}"), name)


__all__ = [
    "DEFAULT_AUDIO_TOPIC",
    "DEFAULT_DEPTH_TOPIC",
    "DEFAULT_RGB_TOPIC",
    "DEFAULT_TWIST_TOPIC",
    "DEPTH_ENCODINGS",
    "EPOCH_NS",
    "RGB_ENCODINGS",
    "BagWriter",
    "Recording",
    "RecordingInfo",
    "TopicSummary",
    "decode_audio",
    "decode_depth",
    "decode_image",
    "decode_twist",
    "default_typestore",
    "deserialize_zed_objects",
    "is_recording",
    "open_recording",
    "recording_name",
]
