"""The ROS 2 ``foxglove_msgs`` image annotation types, as message definitions for rosbags.

Foxglove draws ``foxglove_msgs/msg/ImageAnnotations`` over an image panel; the
definitions below follow the published foxglove_msgs package (ros-foxglove-msgs), so
the MCAP embeds them and any ROS 2 tool can decode the topic without the package.
"""

from __future__ import annotations

from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from rosbags.typesys.store import Typestore

IMAGE_ANNOTATIONS = "foxglove_msgs/msg/ImageAnnotations"
POINTS_ANNOTATION = "foxglove_msgs/msg/PointsAnnotation"
CIRCLE_ANNOTATION = "foxglove_msgs/msg/CircleAnnotation"
TEXT_ANNOTATION = "foxglove_msgs/msg/TextAnnotation"
POINT2 = "foxglove_msgs/msg/Point2"
COLOR = "foxglove_msgs/msg/Color"

# PointsAnnotation.type
POINTS, LINE_LOOP, LINE_STRIP, LINE_LIST = 1, 2, 3, 4

_MSGS: dict[str, str] = {
    COLOR: "float64 r\nfloat64 g\nfloat64 b\nfloat64 a\n",
    POINT2: "float64 x\nfloat64 y\n",
    CIRCLE_ANNOTATION: (
        "builtin_interfaces/Time timestamp\nfoxglove_msgs/Point2 position\n"
        "float64 diameter\nfloat64 thickness\n"
        "foxglove_msgs/Color fill_color\nfoxglove_msgs/Color outline_color\n"
    ),
    POINTS_ANNOTATION: (
        "uint8 UNKNOWN=0\nuint8 POINTS=1\nuint8 LINE_LOOP=2\nuint8 LINE_STRIP=3\n"
        "uint8 LINE_LIST=4\n"
        "builtin_interfaces/Time timestamp\nuint8 type\nfoxglove_msgs/Point2[] points\n"
        "foxglove_msgs/Color outline_color\nfoxglove_msgs/Color[] outline_colors\n"
        "foxglove_msgs/Color fill_color\nfloat64 thickness\n"
    ),
    TEXT_ANNOTATION: (
        "builtin_interfaces/Time timestamp\nfoxglove_msgs/Point2 position\nstring text\n"
        "float64 font_size\nfoxglove_msgs/Color text_color\n"
        "foxglove_msgs/Color background_color\n"
    ),
    IMAGE_ANNOTATIONS: (
        "foxglove_msgs/CircleAnnotation[] circles\nfoxglove_msgs/PointsAnnotation[] points\n"
        "foxglove_msgs/TextAnnotation[] texts\n"
    ),
}


def export_typestore() -> Typestore:
    """A fresh ROS 2 Humble typestore with the foxglove_msgs annotation types added."""
    store = get_typestore(Stores.ROS2_HUMBLE)
    types = {}
    for name, text in _MSGS.items():
        types.update(get_types_from_msg(text, name))
    store.register(types)
    return store
