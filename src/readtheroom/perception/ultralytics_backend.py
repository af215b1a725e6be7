"""``ultralytics`` backend (optional extra ``readtheroom[ultralytics]``): YOLO11-pose with
ultralytics' own ByteTrack, for users who already hold the weights (``weights=`` path).

The weights must be a local file: given a bare model name, ultralytics would download
it, which an offline robot cannot do, so that is refused up front.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from readtheroom.errors import ConfigError, MissingExtraError
from readtheroom.options import PluginOptions, option
from readtheroom.records import Frame, FramePeople, PersonObservation

from .base import POSE_BACKENDS
from .distance import DEFAULT_RADIUS_PX
from .people import build_people


def _numpy(x: Any) -> np.ndarray:
    """A torch tensor (on any device) or array-like -> numpy."""
    if x is None:
        return np.zeros(0)
    if hasattr(x, "cpu"):
        x = x.cpu()
    if hasattr(x, "numpy"):
        return np.asarray(x.numpy())
    return np.asarray(x)


def people_from_ultralytics(
    result: Any,
    *,
    depth_m: np.ndarray | None = None,
    image_size: tuple[int, int] | None = None,
    min_keypoint_conf: float = 0.3,
    radius_px: float = DEFAULT_RADIUS_PX,
) -> tuple[PersonObservation, ...]:
    """One ``ultralytics.engine.results.Results`` of a pose model -> tracked people.

    Reads ``result.boxes.xyxy`` (N x 4), ``result.boxes.id`` (N, or None before the
    tracker confirms anyone), ``result.keypoints.xy`` (N x 17 x 2, COCO order; 0,0 for
    unseen) and ``result.keypoints.conf`` (N x 17, or None for models without it).
    People without a track id yet are left out.
    """
    boxes = _numpy(result.boxes.xyxy).reshape(-1, 4)
    n = len(boxes)
    if n == 0:
        return ()
    ids = result.boxes.id
    track_ids = np.full(n, -1) if ids is None else _numpy(ids).astype(np.int64).reshape(n)
    kps = result.keypoints
    xy = _numpy(kps.xy).astype(np.float32).reshape(n, 17, 2)
    conf = (
        np.ones((n, 17), np.float32)
        if kps.conf is None
        else _numpy(kps.conf).astype(np.float32).reshape(n, 17)
    )
    # ultralytics writes unseen keypoints as (0, 0): not a position.
    conf = np.where((xy == 0).all(axis=2), 0.0, conf)
    return build_people(
        boxes,
        xy,
        conf,
        track_ids,
        depth_m=depth_m,
        image_size=image_size,
        radius_px=radius_px,
        min_conf=min_keypoint_conf,
    )


@dataclass(frozen=True)
class UltralyticsOptions(PluginOptions):
    weights: str | os.PathLike[str] | None = option(
        None, "local .pt / .onnx pose model (required; nothing is downloaded)"
    )
    tracker: str = option("bytetrack.yaml", "ultralytics tracker yaml")
    conf: float = option(0.25, "detection threshold", min=0.0, max=1.0)
    imgsz: int = option(640, "model input size", unit="px", min=32)
    device: str = option("cpu", "torch device")
    min_keypoint_conf: float = option(
        0.3, "confidence below which a keypoint is dropped", min=0.0, max=1.0
    )
    depth_radius_px: float = option(DEFAULT_RADIUS_PX, "depth sampling radius", unit="px", min=0.0)


@POSE_BACKENDS.register(
    "ultralytics", options=UltralyticsOptions, extra="ultralytics", requires=("ultralytics",)
)
class UltralyticsBackend:
    """Options: ``weights`` (local .pt/.onnx of a pose model, required), ``tracker``
    (ultralytics tracker yaml, default bytetrack.yaml), ``conf``, ``imgsz``, ``device``,
    ``min_keypoint_conf``, ``depth_radius_px``."""

    name = "ultralytics"

    def __init__(self, options: UltralyticsOptions | None = None) -> None:
        o = options or UltralyticsOptions()
        try:
            from ultralytics import YOLO
        except ImportError as err:
            raise MissingExtraError(
                "the ultralytics pose backend", "ultralytics", "ultralytics"
            ) from err
        if o.weights is None or not Path(o.weights).is_file():
            raise ConfigError(
                f"ultralytics backend: weights {o.weights!r} is not a local file; pass "
                "--option weights=PATH/yolo11n-pose.pt (nothing is downloaded)"
            )
        self._yolo_cls = YOLO
        self.weights = str(o.weights)
        self._model = YOLO(self.weights)
        self.tracker = o.tracker
        self.conf = o.conf
        self.imgsz = o.imgsz
        self.device = o.device
        self.min_keypoint_conf = o.min_keypoint_conf
        self.depth_radius_px = o.depth_radius_px

    def process(self, frame: Frame) -> FramePeople:
        bgr = np.ascontiguousarray(frame.rgb[:, :, ::-1])
        results = self._model.track(
            bgr,
            persist=True,
            tracker=self.tracker,
            conf=self.conf,
            imgsz=self.imgsz,
            device=self.device,
            classes=[0],
            verbose=False,
        )
        people = people_from_ultralytics(
            results[0],
            depth_m=frame.depth_m,
            image_size=(frame.width_px, frame.height_px),
            min_keypoint_conf=self.min_keypoint_conf,
            radius_px=self.depth_radius_px,
        )
        return FramePeople(frame_index=frame.index, t_s=frame.t_s, people=people)

    def reset(self) -> None:
        # ultralytics keeps its tracker on the predictor; a fresh model forgets the ids.
        self._model = self._yolo_cls(self.weights)

    def close(self) -> None:
        self._model = None
