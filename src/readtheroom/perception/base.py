"""The pose backend contract and the registry that picks a backend by name.

A backend turns one :class:`~readtheroom.records.Frame` into a
:class:`~readtheroom.records.FramePeople`: every person in view with a stable track id,
a box, COCO-17 keypoints in pixels with confidences, and a distance from the depth image.
Backends are streaming objects: ``process`` once per frame in time order, ``reset``
between recordings, ``close`` to free models.
"""

from __future__ import annotations

import inspect
from typing import Protocol, runtime_checkable

from readtheroom.errors import ConfigError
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


POSE_BACKENDS: Registry[PoseBackend] = Registry("pose backend")
POSE_BACKENDS.register_lazy(
    "mediapipe", "readtheroom.perception.mediapipe_backend:MediaPipeBackend"
)
POSE_BACKENDS.register_lazy("rtmlib", "readtheroom.perception.rtmlib_backend:RtmlibBackend")
POSE_BACKENDS.register_lazy(
    "ultralytics", "readtheroom.perception.ultralytics_backend:UltralyticsBackend"
)
POSE_BACKENDS.register_lazy("zed", "readtheroom.perception.zed_backend:ZedBackend")
POSE_BACKENDS.register_lazy("precomputed", "readtheroom.perception.precomputed:PrecomputedBackend")

DEFAULT_BACKEND = "mediapipe"


def create_backend(name: str = DEFAULT_BACKEND, /, **options: object) -> PoseBackend:
    """Build the backend registered as ``name`` with its options.

    Unknown names raise :class:`~readtheroom.errors.ConfigError` listing the known ones;
    a backend whose optional dependency is missing raises
    :class:`~readtheroom.errors.MissingExtraError` naming the pip extra.
    """
    factory = POSE_BACKENDS.factory(name)
    try:
        inspect.signature(factory).bind(**options)
    except TypeError as err:
        accepted = [
            p.name
            for p in inspect.signature(factory).parameters.values()
            if p.kind in (p.KEYWORD_ONLY, p.POSITIONAL_OR_KEYWORD)
        ]
        raise ConfigError(
            f"pose backend {name!r}: {err}; its options are: {', '.join(accepted) or 'none'}"
        ) from None
    return factory(**options)
