"""``zed`` backend: the ZED SDK's own body tracking, recorded in the bag.

The paper's ZED camera publishes ``zed_msgs/msg/ObjectsStamped``: per person a tracking
id (``label_id``), a 2D box, and a 2D skeleton in the BODY_18, BODY_34 or BODY_38 layout
(``body_format`` 0, 1, 2), in image pixels. This backend reads that topic from the bag
once, and for each frame serves the message nearest in time (within half a frame),
converted to COCO-17. Distance: the shoulder-depth mean when the frame has depth, else
the norm of the ZED's own 3D position of the person.

The message definitions are registered in the recordings typestore
(:mod:`readtheroom.recordings.typestore`), including the older layout without
``skeleton_keypoint_confidence``.
"""

from __future__ import annotations

import bisect
import math
import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from readtheroom.errors import ConfigError, PerceptionError
from readtheroom.options import PluginOptions, option
from readtheroom.records import Frame, FramePeople, PersonObservation

from .base import POSE_BACKENDS
from .coco import N_COCO
from .distance import DEFAULT_RADIUS_PX
from .people import build_people

ZED_OBJECTS = "zed_msgs/msg/ObjectsStamped"

# Source index of each COCO-17 keypoint, per ZED body format.
ZED_TO_COCO: dict[str, tuple[int, ...]] = {
    # BODY_18 is OpenPose's order: nose, neck, R arm, L arm, R leg, L leg, eyes, ears.
    "BODY_18": (0, 15, 14, 17, 16, 5, 2, 6, 3, 7, 4, 11, 8, 12, 9, 13, 10),
    "BODY_34": (27, 28, 30, 29, 31, 5, 12, 6, 13, 7, 14, 18, 22, 19, 23, 20, 24),
    "BODY_38": (5, 6, 7, 8, 9, 12, 13, 14, 15, 16, 17, 18, 19, 20, 21, 22, 23),
}
BODY_FORMATS = ("BODY_18", "BODY_34", "BODY_38")  # the value of Object.body_format
_OFF = 3  # sl::OBJECT_TRACKING_STATE::TERMINATE; OFF(0) and SEARCHING(2) are still shown


def _xy(points: Any) -> np.ndarray:
    return np.array([np.asarray(p.kp, dtype=np.float64)[:2] for p in points], dtype=np.float64)


def people_from_zed(
    msg: Any,
    *,
    depth_m: np.ndarray | None = None,
    image_size: tuple[int, int] | None = None,
    body_format: str | None = None,
    radius_px: float = DEFAULT_RADIUS_PX,
    min_keypoint_conf: float = 0.0,
) -> tuple[PersonObservation, ...]:
    """One ``ObjectsStamped`` -> COCO-17 people. Non-person objects and objects without a
    skeleton are skipped. ``body_format`` overrides each object's own field."""
    boxes, kps, confs, ids, dists = [], [], [], [], []
    for obj in msg.objects:
        label = str(getattr(obj, "label", "Person"))
        if label.lower() not in ("person", "body", "") or not obj.skeleton_available:
            continue
        if int(getattr(obj, "tracking_state", 1)) == _OFF:
            continue
        fmt = body_format or _format_name(int(obj.body_format))
        index = ZED_TO_COCO[fmt]
        points = _xy(obj.skeleton_2d.keypoints)
        raw_conf = getattr(obj, "skeleton_keypoint_confidence", None)
        if raw_conf is not None and len(raw_conf):
            # ZED confidences are 0-100, NaN for a keypoint it did not see.
            c_all = np.nan_to_num(np.asarray(raw_conf, dtype=np.float64), nan=0.0) / 100.0
        else:
            c_all = np.full(len(points), float(obj.confidence) / 100.0)
        xy = np.full((N_COCO, 2), np.nan)
        conf = np.zeros(N_COCO)
        for i, j in enumerate(index):
            p = points[j]
            # The SDK writes unseen 2D keypoints as negative (-1, -1) or NaN.
            if np.isfinite(p).all() and (p >= 0).all():
                xy[i], conf[i] = p, c_all[j]
        corners = _xy(obj.bounding_box_2d.corners)
        box = [*corners.min(axis=0), *corners.max(axis=0)]
        pos = np.asarray(getattr(obj, "position", [np.nan] * 3), dtype=np.float64)
        boxes.append(box)
        kps.append(xy)
        confs.append(conf)
        ids.append(int(obj.label_id))
        dists.append(float(np.linalg.norm(pos)) if np.isfinite(pos).all() else math.nan)
    if not ids:
        return ()
    return build_people(
        boxes,
        kps,
        confs,
        ids,
        depth_m=depth_m,
        image_size=image_size,
        radius_px=radius_px,
        min_conf=min_keypoint_conf,
        fallback_distance_m=dists,
    )


def nearest_index(times_s: Sequence[float], t_s: float, max_dt_s: float) -> int | None:
    """Index of the time in ``times_s`` (ascending) nearest ``t_s``; None when there is
    none within ``max_dt_s``. Pairs a frame with a skeleton message by stamp."""
    i = bisect.bisect_left(times_s, t_s)
    best = min(
        (j for j in (i - 1, i) if 0 <= j < len(times_s)),
        key=lambda j: abs(times_s[j] - t_s),
        default=None,
    )
    if best is None or abs(times_s[best] - t_s) > max_dt_s:
        return None
    return best


def frame_people_from_zed(
    msg: Any, frame: Frame, body_format: str | None, radius_px: float
) -> FramePeople:
    """A frame's people from the ``ObjectsStamped`` paired with it (None: nobody), the
    frame's depth giving distances; the offline backend and the live node both use it."""
    if msg is None:
        return FramePeople(frame_index=frame.index, t_s=frame.t_s)
    people = people_from_zed(
        msg,
        depth_m=frame.depth_m,
        image_size=(frame.width_px, frame.height_px),
        body_format=body_format,
        radius_px=radius_px,
    )
    return FramePeople(frame_index=frame.index, t_s=frame.t_s, people=people)


def _format_name(value: int) -> str:
    if 0 <= value < len(BODY_FORMATS):
        return BODY_FORMATS[value]
    raise PerceptionError(
        f"zed_msgs Object.body_format {value} unknown (expected 0, 1, 2 for BODY_18/34/38); "
        "pass --option body_format=BODY_34 to force one"
    )


@dataclass(frozen=True)
class ZedOptions(PluginOptions):
    recording: Any = option(None, "the bag: a path or an open bag recording (required)")
    topic: str | None = option(None, "ObjectsStamped topic (default: the bag's only one)")
    body_format: str | None = option(
        None, "skeleton layout, overriding the message's", choices=BODY_FORMATS
    )
    max_dt_s: float | None = option(
        None, "farthest message from a frame (default half a frame)", unit="s", min=0.0
    )
    depth_radius_px: float = option(DEFAULT_RADIUS_PX, "depth sampling radius", unit="px", min=0.0)


@POSE_BACKENDS.register("zed", options=ZedOptions)
class ZedBackend:
    """Options: ``recording`` (a bag path or an open bag recording, required),
    ``topic`` (default: the bag's only ObjectsStamped topic), ``body_format``
    (override), ``max_dt_s`` (default half a frame), ``depth_radius_px``."""

    name = "zed"
    needs_recording = True  # extract_keypoints passes the open recording
    reads_pixels = False  # the skeletons are in the bag (no working size applies)

    def __init__(self, options: ZedOptions | None = None) -> None:
        o = options or ZedOptions()
        recording = o.recording
        if recording is None:
            raise ConfigError("zed backend: needs the bag; pass --option recording=PATH")
        self._owned = isinstance(recording, (str, os.PathLike))
        if self._owned:
            from readtheroom.recordings import open_recording

            recording = open_recording(Path(recording))
        self._rec = recording
        if not hasattr(recording, "messages"):
            raise ConfigError(
                f"zed backend: {getattr(recording, 'path', recording)} is not a bag; "
                "the ZED's skeletons are only in bags (topic of type zed_msgs/msg/ObjectsStamped)"
            )
        self.topic = o.topic or self._find_topic()
        self.body_format = o.body_format
        self.depth_radius_px = o.depth_radius_px
        fps = float(getattr(recording, "fps", 15.0) or 15.0)
        self.max_dt_s = o.max_dt_s if o.max_dt_s is not None else 0.5 / fps
        self._msgs = list(recording.messages(self.topic))
        self._times = [t for t, _ in self._msgs]

    def _find_topic(self) -> str:
        topics = [t.name for t in self._rec.info().topics if t.msgtype == ZED_OBJECTS]
        if len(topics) != 1:
            raise ConfigError(
                f"zed backend: {self._rec.path} has {len(topics)} topics of type {ZED_OBJECTS}"
                f"{' (' + ', '.join(topics) + ')' if topics else ''}; pass --option topic=NAME"
            )
        return str(topics[0])

    def process(self, frame: Frame) -> FramePeople:
        i = nearest_index(self._times, frame.t_s, self.max_dt_s)
        msg = None if i is None else self._msgs[i][1]
        return frame_people_from_zed(msg, frame, self.body_format, self.depth_radius_px)

    def reset(self) -> None:
        """The SDK fixed the ids; nothing to forget."""

    def close(self) -> None:
        if self._owned:
            self._rec.close()
        self._msgs, self._times = [], []
