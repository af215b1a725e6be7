"""Robot recordings in and out: ROS 2 / ROS 1 bags and videos streamed as Frames.

    with open_recording("episode_001/bag") as rec:
        for frame in rec.frames():
            frame.rgb, frame.depth_m, frame.twist, frame.audio

:class:`BagWriter` writes real bags (sqlite3, MCAP, ROS 1) for the simulator and tests.
"""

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
from readtheroom.recordings.typestore import default_typestore, deserialize_zed_objects
from readtheroom.recordings.writer import (
    DEFAULT_AUDIO_TOPIC,
    DEFAULT_DEPTH_TOPIC,
    DEFAULT_RGB_TOPIC,
    DEFAULT_TWIST_TOPIC,
    EPOCH_NS,
    BagWriter,
)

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
