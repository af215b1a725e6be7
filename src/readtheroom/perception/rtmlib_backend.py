"""``rtmlib`` backend (optional extra ``readtheroom[rtmlib]``): YOLOX person boxes, then
RTMPose (or any rtmlib top-down ONNX pose model) per box. True multi-person COCO-17,
onnxruntime only, no torch. Ids come from :class:`.tracking.ByteTracker`.

rtmlib fetches its ONNX weights on first use unless ``det`` and ``pose`` name local
files; on an offline robot pass the local paths.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from readtheroom.errors import ConfigError, MissingExtraError
from readtheroom.options import PluginOptions, option
from readtheroom.records import Frame, FramePeople, PersonObservation

from .base import POSE_BACKENDS
from .distance import DEFAULT_RADIUS_PX
from .people import build_people
from .tracking import ByteTracker


def people_from_rtmlib(
    bboxes: npt.ArrayLike,
    keypoints: npt.ArrayLike,
    scores: npt.ArrayLike,
    tracker: ByteTracker,
    *,
    depth_m: npt.NDArray[np.float32] | None = None,
    image_size: tuple[int, int] | None = None,
    min_keypoint_conf: float = 0.3,
    radius_px: float = DEFAULT_RADIUS_PX,
) -> tuple[PersonObservation, ...]:
    """rtmlib's raw output for one frame -> tracked people.

    ``bboxes`` is YOLOX's ``N x 4`` xyxy pixels; ``keypoints`` RTMPose's ``N x 17 x 2``
    (COCO-17 order already) and ``scores`` its ``N x 17`` SimCC peak values, which are
    not probabilities and may exceed 1: they are clipped to [0, 1].
    """
    boxes = np.asarray(bboxes, dtype=np.float64).reshape(-1, 4)
    kps = np.asarray(keypoints, dtype=np.float32).reshape(len(boxes), 17, 2)
    conf = np.clip(np.asarray(scores, dtype=np.float32).reshape(len(boxes), 17), 0.0, 1.0)
    # The detector's box scores are not returned by rtmlib; rank by keypoint confidence.
    box_scores = conf.mean(axis=1) if len(boxes) else np.zeros(0)
    ids = tracker.update(boxes, 0.5 + 0.5 * box_scores)
    return build_people(
        boxes,
        kps,
        conf,
        ids,
        depth_m=depth_m,
        image_size=image_size,
        radius_px=radius_px,
        min_conf=min_keypoint_conf,
    )


@dataclass(frozen=True)
class RtmlibOptions(PluginOptions):
    det: str | os.PathLike[str] | None = option(
        None, "detector ONNX file (with pose; else rtmlib fetches its mode's models)"
    )
    pose: str | os.PathLike[str] | None = option(None, "pose ONNX file (with det)")
    mode: str = option(
        "balanced", "rtmlib model size", choices=("lightweight", "balanced", "performance")
    )
    det_input_size: tuple[int, int] = option((640, 640), "detector input (w, h)", unit="px")
    pose_input_size: tuple[int, int] = option((192, 256), "pose input (w, h)", unit="px")
    device: str = option("cpu", "onnxruntime device")
    min_keypoint_conf: float = option(
        0.3, "confidence below which a keypoint is dropped", min=0.0, max=1.0
    )
    max_lost_frames: int = option(30, "frames a hidden person keeps their track id", min=0)
    depth_radius_px: float = option(DEFAULT_RADIUS_PX, "depth sampling radius", unit="px", min=0.0)


@POSE_BACKENDS.register("rtmlib", options=RtmlibOptions, extra="rtmlib", requires=("rtmlib",))
class RtmlibBackend:
    """Options: ``det``/``pose`` (ONNX paths; None lets rtmlib fetch its ``mode``'s
    models), ``mode`` (lightweight, balanced, performance), ``device``, ``min_keypoint_conf``,
    ``max_lost_frames``, ``depth_radius_px``."""

    name = "rtmlib"

    def __init__(self, options: RtmlibOptions | None = None) -> None:
        o = options or RtmlibOptions()
        try:
            import rtmlib
        except ImportError as err:
            raise MissingExtraError(
                "the rtmlib pose backend", "rtmlib", "rtmlib, onnxruntime"
            ) from err
        for label, path in (("det", o.det), ("pose", o.pose)):
            if path is not None and not Path(path).is_file():
                raise ConfigError(
                    f"rtmlib backend: {label} model {path} not found; pass an ONNX file"
                )
        kwargs: dict[str, Any] = {"mode": o.mode, "backend": "onnxruntime", "device": o.device}
        if o.det is not None and o.pose is not None:
            kwargs.update(
                det=str(o.det),
                det_input_size=o.det_input_size,
                pose=str(o.pose),
                pose_input_size=o.pose_input_size,
            )
        self._body = rtmlib.Body(**kwargs)
        self.min_keypoint_conf = o.min_keypoint_conf
        self.depth_radius_px = o.depth_radius_px
        self._tracker = ByteTracker(max_lost_frames=o.max_lost_frames)

    def process(self, frame: Frame) -> FramePeople:
        bgr = np.ascontiguousarray(frame.rgb[:, :, ::-1])  # rtmlib expects OpenCV's BGR
        bboxes = np.asarray(self._body.det_model(bgr)).reshape(-1, 4)
        if len(bboxes):
            keypoints, scores = self._body.pose_model(bgr, bboxes=bboxes)
        else:
            keypoints, scores = np.zeros((0, 17, 2)), np.zeros((0, 17))
        people = people_from_rtmlib(
            bboxes,
            keypoints,
            scores,
            self._tracker,
            depth_m=frame.depth_m,
            image_size=(frame.width_px, frame.height_px),
            min_keypoint_conf=self.min_keypoint_conf,
            radius_px=self.depth_radius_px,
        )
        return FramePeople(frame_index=frame.index, t_s=frame.t_s, people=people)

    def reset(self) -> None:
        self._tracker.reset()

    def close(self) -> None:
        self._body = None
