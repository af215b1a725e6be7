"""ROS4HRI bodies (REP-155) as a pose backend: a body tracker's skeletons, not pose again.

A ROS4HRI body tracker lists its bodies on ``/humans/bodies/tracked``
(``hri_msgs/IdsList``) and publishes each one's ``/humans/bodies/<id>/skeleton2d``
(``hri_msgs/Skeleton2D``): 18 points in the OpenPose COCO-18 layout, each
``NormalizedPointOfInterest2D`` (x, y normalised by the image's width and height, so
(0, 0) is the top-left corner and (1, 1) the bottom-right; c the confidence, 0 to 1),
stamped with the acquisition time of the image they were found in.

:func:`coco_from_skeleton2d` is the one conversion to our COCO-17 keypoints: pixels of
the frame the node pairs the skeleton with (x times its width, y times its height: the
tracker must work on that camera's images, or on a scaled copy of them), confidence
unchanged; a point with c <= 0 or a non-finite coordinate is missing (NaN, 0). A point
a little outside [0, 1] is kept: pose estimators place a hidden wrist off the image too.
The skeleton has no box and no distance: the box is the one around its keypoints, the
distance the depth at the shoulders (NaN without a depth topic, as for any pose backend).

Body ids are strings and our tracks are numbers (:class:`BodyIds`). :class:`LiveHriBodies`
is what the engine calls for a frame's people; the node's rclpy side
(:mod:`readtheroom.engine.ros2.sources`) feeds it. No rclpy here.
"""

from __future__ import annotations

import logging
import re
from collections import deque
from collections.abc import Sequence
from typing import Any

import numpy as np

from readtheroom.perception.coco import bbox_from_keypoints, from_layout
from readtheroom.perception.distance import DEFAULT_RADIUS_PX
from readtheroom.perception.people import build_people
from readtheroom.perception.zed_backend import nearest_index
from readtheroom.records import FloatArray, Frame, FramePeople

logger = logging.getLogger(__name__)

SKELETON2D_POINTS = 18
#: hri_msgs/Skeleton2D index (its constants) of each COCO-17 keypoint, in COCO order.
#: hri_msgs names 14..17 left eye, right eye, left ear, right ear (OpenPose's own table
#: has right before left there); the message's constants are what a publisher follows.
SKELETON2D_TO_COCO: tuple[int, ...] = (0, 14, 15, 16, 17, 5, 2, 6, 3, 7, 4, 11, 8, 12, 9, 13, 10)

#: A body with no skeleton for this long (frame time) is forgotten.
FORGET_BODY_S = 10.0


def coco_from_skeleton2d(
    points: Sequence[Any], width_px: int, height_px: int
) -> tuple[FloatArray, FloatArray]:
    """An ``hri_msgs/Skeleton2D``'s points (objects with ``x``, ``y``, ``c``) -> COCO-17
    keypoints in pixels of a ``width_px`` x ``height_px`` image, and their confidences."""
    xyc = np.array([(p.x, p.y, p.c) for p in points], dtype=np.float64).reshape(-1, 3)
    xy_px = xyc[:, :2] * np.array([width_px, height_px], dtype=np.float64)
    return from_layout(xy_px, xyc[:, 2], SKELETON2D_TO_COCO)


class BodyIds:
    """ROS4HRI body id -> track id. An id ending in a number (``b12``, ``body_12``) keeps
    it, so a tracker that numbers its bodies lines up with our ``p<k>`` persons and
    logs; any other id (``xbmnq``), or a number already taken, gets the lowest free one."""

    _NUMBER = re.compile(r"(?<!\d)(\d{1,9})$")

    def __init__(self) -> None:
        self._tracks: dict[str, int] = {}
        self._taken: set[int] = set()

    def track_id(self, body_id: str) -> int:
        known = self._tracks.get(body_id)
        if known is not None:
            return known
        match = self._NUMBER.search(body_id)
        k = int(match.group(1)) if match else -1
        if k < 0 or k in self._taken:
            k = next(n for n in range(1, len(self._taken) + 2) if n not in self._taken)
        self._taken.add(k)
        self._tracks[body_id] = k
        logger.info("ROS4HRI body %s is track %d", body_id, k)
        return k


class LiveHriBodies:
    """Pose backend over received Skeleton2D messages: a frame's people are the bodies
    whose skeleton nearest the frame's stamp is within ``max_dt_s``. ``t0_s`` is the
    node's frame clock origin (the first frame's stamp): frames' ``t_s`` count from it."""

    name = "hri"

    def __init__(
        self, *, max_dt_s: float, keep: int = 32, depth_radius_px: float = DEFAULT_RADIUS_PX
    ) -> None:
        self.max_dt_s = max_dt_s
        self.depth_radius_px = depth_radius_px
        self.t0_s: float | None = None
        self.ids = BodyIds()
        self._keep = keep
        self._msgs: dict[str, deque[tuple[float, Any]]] = {}  # body -> (stamp_s, message)
        self.received = 0

    def add(self, body_id: str, stamp_s: float, msg: Any) -> None:
        self.received += 1
        msgs = self._msgs.setdefault(body_id, deque(maxlen=self._keep))
        if msgs and stamp_s < msgs[-1][0]:
            return  # out of order: a tracker publishes in stamp order, a replay may not
        msgs.append((stamp_s, msg))

    def process(self, frame: Frame) -> FramePeople:
        if self.t0_s is None:
            return FramePeople(frame_index=frame.index, t_s=frame.t_s)
        want = self.t0_s + frame.t_s
        size = (frame.width_px, frame.height_px)
        boxes, kps, confs, tracks = [], [], [], []
        for body_id, msgs in list(self._msgs.items()):
            if want - msgs[-1][0] > FORGET_BODY_S:
                del self._msgs[body_id]
                continue
            i = nearest_index([t for t, _ in msgs], want, self.max_dt_s + 1e-6)
            if i is None:
                continue
            xy, conf = coco_from_skeleton2d(msgs[i][1].skeleton, *size)
            box = bbox_from_keypoints(xy, conf)
            if box is None:
                continue  # no point seen
            boxes.append(box)
            kps.append(xy)
            confs.append(conf)
            tracks.append(self.ids.track_id(body_id))
        people = build_people(
            np.reshape(boxes, (-1, 4)),
            np.reshape(kps, (-1, 17, 2)),
            np.reshape(confs, (-1, 17)),
            tracks,
            depth_m=frame.depth_m,
            image_size=size,
            radius_px=self.depth_radius_px,
        )
        return FramePeople(frame_index=frame.index, t_s=frame.t_s, people=people)

    def reset(self) -> None:
        """The tracker fixed the ids; nothing to forget."""

    def close(self) -> None:
        self._msgs.clear()
