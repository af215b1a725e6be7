"""The head at every pose frame, the whole body less often.

Stage I reads the head: the geometric detector measures the face mesh's angle from the
camera, the trained one head-keypoint velocities. The body (shoulders, hips) gives the
person's box, scale and distance, which change slowly. Yet whole-body BlazePose is most
of perception's cost: 54 ms of CPU per person per frame on a 2 GHz core, against 14.4 ms
for the face mesh (bench/RESULTS.md, issue 17 session 7).

:class:`HeadLedPose` runs the body backend at ``body_fps`` and the face mesh on every
frame it is given. Between body frames each person is the last body seen, moved by the
displacement of their face (the mean of the mesh's landmarks) since the previous frame.
The body is moved rather than its head keypoints replaced from the mesh: the keypoints
stay BlazePose's geometry throughout (a detector trained on BlazePose heads sees
BlazePose heads), and the head crop the mesh needs next follows the face. A person whose
face is not found keeps their last body until the next body frame.

The face mesh is the head-pose stream's own (static mode: its tracking mode saves 4 ms a
face but lost the right girl's turn toward the camera in two_girls_turns.mp4), on the
frame's own pixels: apply this outside the working size, as
:class:`~.head_pose.WithHeadPose`. With the body at every frame the people and their
head poses are exactly :class:`~.head_pose.WithHeadPose`'s.
"""

from __future__ import annotations

import dataclasses
import logging
from typing import Protocol

import numpy as np

from readtheroom.records import Frame, FramePeople, ImageArray, PersonObservation

from .base import PoseBackend
from .head_pose import FaceFound

log = logging.getLogger(__name__)

# a body frame is due once this share of its period has passed (frame times jitter)
_DUE_SHARE = 0.99

#: The whole body's rate, Hz, wherever the head-pose stream can carry it between
#: (``--body-fps`` of run, keypoints, detect and eval realdata; the ROS node's
#: ``body_fps``): chosen on real footage and the frame loop's CPU (bench/RESULTS.md,
#: "Issue 17, session 8"). 0 is the body on every pose frame.
DEFAULT_BODY_FPS = 3.0


class FaceFinder(Protocol):
    """What :class:`HeadLedPose` needs of a head-pose estimator
    (:class:`~.head_pose.FaceMeshHeadPose` has it)."""

    def find_faces(
        self, rgb: ImageArray, people: tuple[PersonObservation, ...]
    ) -> list[FaceFound | None]: ...

    def close(self) -> None: ...


class HeadLedPose:
    """``body`` at about ``body_fps``, ``faces`` on every frame; people carry ``head_pose``."""

    def __init__(self, body: PoseBackend, faces: FaceFinder, body_fps: float) -> None:
        if body_fps <= 0:
            raise ValueError(f"body at {body_fps:g} fps: use a rate above 0 Hz")
        self.inner = body
        self.estimator = faces
        self.body_fps = body_fps
        self.name = body.name
        self._last: tuple[PersonObservation, ...] | None = None
        self._body_t_s = 0.0
        self._centres: dict[int, tuple[float, float]] = {}  # track id -> face on last frame

    def process(self, frame: Frame) -> FramePeople:
        body_due = (
            self._last is None
            or frame.t_s < self._body_t_s  # a rewound source
            or frame.t_s - self._body_t_s >= _DUE_SHARE / self.body_fps
        )
        if body_due or self._last is None:
            people = self.inner.process(frame).people
            self._body_t_s = frame.t_s
        else:
            people = self._last
        found = self.estimator.find_faces(frame.rgb, people) if people else []
        out: list[PersonObservation] = []
        centres: dict[int, tuple[float, float]] = {}
        for person, face in zip(people, found, strict=True):
            if face is None:
                out.append(dataclasses.replace(person, head_pose=None))
                continue
            before = self._centres.get(person.track_id)
            if not body_due and before is not None:
                dx, dy = face.centre_xy_px[0] - before[0], face.centre_xy_px[1] - before[1]
                person = _moved(person, dx, dy, frame.rgb.shape[1], frame.rgb.shape[0])
            centres[person.track_id] = face.centre_xy_px
            out.append(dataclasses.replace(person, head_pose=face.pose))
        self._centres = centres
        self._last = tuple(out)
        return FramePeople(frame_index=frame.index, t_s=frame.t_s, people=self._last)

    def reset(self) -> None:
        self._last, self._body_t_s, self._centres = None, 0.0, {}
        self.inner.reset()

    def close(self) -> None:
        self.inner.close()
        self.estimator.close()


def _moved(person: PersonObservation, dx: float, dy: float, w: int, h: int) -> PersonObservation:
    """``person`` shifted by ``(dx, dy)`` pixels, the box kept inside the ``w x h`` frame.
    Keypoints keep their confidences: BlazePose saw them, a moment ago, where they are
    now carried to."""
    x1, y1, x2, y2 = person.bbox_xyxy_px
    xy = person.keypoints_xy_px + np.array([dx, dy], dtype=person.keypoints_xy_px.dtype)
    box = (
        min(max(x1 + dx, 0.0), float(w)),
        min(max(y1 + dy, 0.0), float(h)),
        min(max(x2 + dx, 0.0), float(w)),
        min(max(y2 + dy, 0.0), float(h)),
    )
    return dataclasses.replace(person, bbox_xyxy_px=box, keypoints_xy_px=xy)


__all__ = ["DEFAULT_BODY_FPS", "FaceFinder", "HeadLedPose"]
