"""The pose backend contract and the registry that picks a backend by name.

A backend turns one :class:`~readtheroom.records.Frame` into a
:class:`~readtheroom.records.FramePeople`: every person in view with a stable track id,
a box, COCO-17 keypoints in pixels with confidences, and a distance from the depth image.
Backends are streaming objects: ``process`` once per frame in time order, ``reset``
between recordings, ``close`` to free models.
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

from readtheroom.records import Frame, FramePeople
from readtheroom.registry import Registry


@runtime_checkable
class PoseBackend(Protocol):
    """What every pose backend provides."""

    name: str

    def process(self, frame: Frame) -> FramePeople:
        """Everyone in ``frame``; an empty ``people`` tuple when nobody is in view."""
        ...

    def reset(self) -> None:
        """Forget tracks (call between recordings)."""
        ...

    def close(self) -> None:
        """Release models and files; idempotent."""
        ...


# Every module of the perception package is imported on the first look-up, and the
# backends among them register themselves; third-party ones join through the
# entry-point group (docs/extending.md).
POSE_BACKENDS: Registry[PoseBackend] = Registry(
    "pose backend", discover="readtheroom.perception", entry_points="readtheroom.pose_backends"
)

DEFAULT_BACKEND = "mediapipe"


def create_backend(name: str = DEFAULT_BACKEND, /, **options: object) -> PoseBackend:
    """Build the backend registered as ``name`` with its options.

    Unknown names raise :class:`~readtheroom.errors.ConfigError` listing the known ones;
    a backend whose optional dependency is missing raises
    :class:`~readtheroom.errors.MissingExtraError` naming the pip extra.
    """
    return POSE_BACKENDS.create(name, **options)
