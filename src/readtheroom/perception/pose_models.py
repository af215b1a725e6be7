"""BlazePose's two models run through LiteRT, without MediaPipe's graph around them.

:class:`LitePoseTracker` does what one Tasks ``PoseLandmarker`` does in VIDEO mode with
``num_poses=1`` on one image (a follower's square crop), step by step as
``mediapipe/tasks/cc/vision/pose_landmarker`` and ``pose_detector`` (0.10.14) build it:

- no tracked ROI: the pose detector (letterbox to 224 x 224, SSD anchors, sigmoid scores,
  weighted NMS) and the ROI from its two alignment keypoints (hip centre and a point on
  the body's circle: rotation to vertical, side doubled, squared, x 1.25);
- the ROI warped (rotated) to 256 x 256; the landmark model; the presence gate; the 39
  landmarks decoded (sigmoid visibility) and refined from the heatmap; projected back;
- the next frame's ROI from auxiliary landmarks 33-34, the same way as from a detection;
- the smoothing VIDEO mode applies to one pose: a low-pass on visibility (alpha 0.1) and
  a one-euro filter on the coordinates, scaled by the ROI's size.

The graph's own calls cost 51-53 ms of CPU on a crop; the two models alone 33 + 22 ms
(bench/RESULTS.md, issue 17 session 9). The trackers hold only their state between
frames; :class:`PoseModels` lends them the interpreters.
"""

from __future__ import annotations

import math
import queue
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import numpy.typing as npt

from readtheroom.errors import PerceptionError
from readtheroom.records import FloatArray, ImageArray

from .litert import interpreter_class, new_interpreter, sigmoid, ssd_anchor_centres

_DETECTOR_SIZE = 224
_ANCHOR_STRIDES = (8, 16, 32, 32, 32)  # SsdAnchorsCalculator: 5 layers
_FEATURE = "the mediapipe pose backend's litert runtime"
_LANDMARKS_SIZE = 256
_NUM_LANDMARKS = 39  # 33 pose + 2 auxiliary (ROI) + 4 unused
_POSE_LANDMARKS = 33
_USED_LANDMARKS = 35  # and the 2 auxiliary ones the next ROI comes from
_HEATMAP_KERNEL = 7  # RefineLandmarksFromHeatmapCalculator kernel_size
_HEATMAP_MIN_CONF = 0.5  # its min_confidence_to_refine (proto default)
_NMS_IOU = 0.5  # PoseDetectorGraphOptions.min_suppression_threshold default
_ROI_SCALE = 1.25  # RectTransformationCalculator scale_x / scale_y, square_long
_VISIBILITY_ALPHA = 0.1  # VisibilitySmoothingCalculator low_pass_filter_alpha
# One-euro filter of the pose landmarks (pose_landmarks_detector_graph.cc, smooth_landmarks).
_MIN_CUTOFF, _BETA, _DERIVATE_CUTOFF = 0.05, 80.0, 1.0
_FILTER_START_HZ = 30.0  # OneEuroFilterConfig.frequency default, until two stamps are seen


@dataclass(frozen=True)
class Roi:
    """A rotated rectangle in normalized image coordinates (MediaPipe's NormalizedRect)."""

    cx: float
    cy: float
    width: float
    height: float
    rotation_rad: float


@dataclass(frozen=True)
class PoseLandmarks:
    """One pose in the image the tracker was given: normalized x, y (33 x 2), visibility."""

    xy: FloatArray
    visibility: FloatArray


def _warp(rgb: ImageArray, roi: Roi, size: int, border: int) -> ImageArray:
    """ImageToTensorCalculator's OpenCV crop: the ROI's corners onto the tensor's (0 and
    ``size``), by a perspective warp (bilinear) as MediaPipe does; an affine warp of the
    same map rounds differently, which moves a detection near its threshold."""
    h, w = rgb.shape[:2]
    cos, sin = math.cos(roi.rotation_rad), math.sin(roi.rotation_rad)
    half = np.array([roi.width * w, roi.height * h]) / 2
    # Corners in cv2.boxPoints order (bottom-left, top-left, top-right, bottom-right).
    local = np.array([[-1, 1], [-1, -1], [1, -1], [1, 1]], dtype=np.float64) * half
    rot = np.array([[cos, -sin], [sin, cos]])
    src = (local @ rot.T + [roi.cx * w, roi.cy * h]).astype(np.float32)
    dst = np.array([[0, size], [0, 0], [size, 0], [size, size]], dtype=np.float32)
    m = cv2.getPerspectiveTransform(src, dst)
    out = cv2.warpPerspective(
        rgb, m, (size, size), flags=cv2.INTER_LINEAR, borderMode=border, borderValue=(0, 0, 0)
    )
    return np.asarray(out, np.uint8)


def _roi_from_points(
    centre: npt.NDArray[np.float64], edge: npt.NDArray[np.float64], w: int, h: int
) -> Roi:
    """AlignmentPointsRectsCalculator (start 0, end 1, target 90 deg) followed by
    RectTransformationCalculator (x 1.25, square_long), in pixels of a w x h image."""
    x0, y0 = centre[0] * w, centre[1] * h
    x1, y1 = edge[0] * w, edge[1] * h
    side = 2.0 * math.hypot(x1 - x0, y1 - y0)
    angle = math.pi / 2 - math.atan2(-(y1 - y0), x1 - x0)
    angle = angle - 2 * math.pi * math.floor((angle + math.pi) / (2 * math.pi))
    return Roi(x0 / w, y0 / h, side * _ROI_SCALE / w, side * _ROI_SCALE / h, angle)


class PoseDetector:
    """``pose_detection.tflite``: the best pose ROI in an image, or None."""

    def __init__(self, model: bytes, min_score: float) -> None:
        self._it = new_interpreter(model, _FEATURE)
        self._input = self._it.get_input_details()[0]["index"]
        outs = sorted(self._it.get_output_details(), key=lambda d: d["shape"][-1])
        self._scores, self._boxes = outs[0]["index"], outs[1]["index"]  # 1 and 12 wide
        self._anchors = ssd_anchor_centres(_ANCHOR_STRIDES, _DETECTOR_SIZE).astype(np.float32)
        self.min_score = min_score

    def detect(self, rgb: ImageArray) -> Roi | None:
        h, w = rgb.shape[:2]
        # keep_aspect_ratio: the whole image, padded (zeros) to a square, centred.
        side = max(w, h)
        pad_x, pad_y = (side - w) / 2 / side, (side - h) / 2 / side
        whole = Roi(0.5, 0.5, side / w, side / h, 0.0)
        x = _warp(rgb, whole, _DETECTOR_SIZE, cv2.BORDER_CONSTANT)
        self._it.set_tensor(self._input, (x.astype(np.float32) / 127.5 - 1.0)[None])
        self._it.invoke()
        raw = self._it.get_tensor(self._boxes)[0]
        scores = sigmoid(np.clip(self._it.get_tensor(self._scores)[0, :, 0], -100.0, 100.0))
        keep = np.flatnonzero(scores >= self.min_score)
        if keep.size == 0:
            return None
        # TensorsToDetectionsCalculator (reverse_output_order: x before y; scale 224).
        a = self._anchors[keep]
        r = raw[keep] / _DETECTOR_SIZE
        centre = r[:, 0:2] + a
        half = r[:, 2:4] / 2
        boxes = np.concatenate([centre - half, centre + half], axis=1)
        points = r[:, 4:12].reshape(-1, 4, 2) + a[:, None, :]
        best = _weighted_nms_first(boxes, points, scores[keep])
        # DetectionLetterboxRemovalCalculator, then the ROI from keypoints 0 and 1.
        unpad = (best - [pad_x, pad_y]) / [1 - 2 * pad_x, 1 - 2 * pad_y]
        return _roi_from_points(unpad[0], unpad[1], w, h)


def _weighted_nms_first(
    boxes: npt.NDArray[np.float32],
    points: npt.NDArray[np.float32],
    scores: npt.NDArray[np.float64],
) -> npt.NDArray[np.float64]:
    """The keypoints of NonMaxSuppressionCalculator's first (best) WEIGHTED detection:
    the score-weighted mean over the detections overlapping the best one (IoU > 0.5)."""
    top = int(np.argmax(scores))
    b = boxes[top]
    ix = np.clip(np.minimum(boxes[:, 2], b[2]) - np.maximum(boxes[:, 0], b[0]), 0, None)
    iy = np.clip(np.minimum(boxes[:, 3], b[3]) - np.maximum(boxes[:, 1], b[1]), 0, None)
    inter = ix * iy
    area = (boxes[:, 2] - boxes[:, 0]) * (boxes[:, 3] - boxes[:, 1])
    union = area + area[top] - inter
    iou = np.where(union > 0, inter / np.where(union > 0, union, 1), 0.0)
    group = iou > _NMS_IOU
    group[top] = True
    weights = scores[group].astype(np.float64)
    return np.tensordot(weights, points[group].astype(np.float64), axes=1) / weights.sum()  # type: ignore[no-any-return]


@dataclass(frozen=True)
class _LandmarkOutput:
    xy: npt.NDArray[np.float64]  # 35 x 2, normalized in the image
    z: npt.NDArray[np.float64]  # 35
    visibility: FloatArray  # 35


class PoseLandmarkModel:
    """``pose_landmark_full.tflite`` on one ROI: the 39 landmarks, or None (no presence)."""

    def __init__(self, model: bytes, min_presence: float) -> None:
        self._it = new_interpreter(model, _FEATURE)
        self._input = self._it.get_input_details()[0]["index"]
        by_size = {int(np.prod(d["shape"])): d["index"] for d in self._it.get_output_details()}
        self._landmarks = by_size[_NUM_LANDMARKS * 5]
        self._presence = by_size[1]
        self._heatmap = by_size[64 * 64 * _NUM_LANDMARKS]
        self.min_presence = min_presence

    def run(self, rgb: ImageArray, roi: Roi) -> _LandmarkOutput | None:
        x = _warp(rgb, roi, _LANDMARKS_SIZE, cv2.BORDER_REPLICATE)
        self._it.set_tensor(self._input, (x.astype(np.float32) / 255.0)[None])
        self._it.invoke()
        # TensorsToFloatsCalculator (no activation: the model ends in a sigmoid), then
        # ThresholdingCalculator gates everything after it.
        if not float(self._it.get_tensor(self._presence).ravel()[0]) > self.min_presence:
            return None
        raw = self._it.get_tensor(self._landmarks).reshape(_NUM_LANDMARKS, 5)
        # The 4 landmarks after the auxiliary ones are unused: decoded, never refined.
        local = raw[:_USED_LANDMARKS, 0:2].astype(np.float64) / _LANDMARKS_SIZE
        local = _refine_from_heatmap(local, self._it.get_tensor(self._heatmap)[0])
        # LandmarkProjectionCalculator: tensor-normalized -> ROI -> image-normalized.
        cos, sin = math.cos(roi.rotation_rad), math.sin(roi.rotation_rad)
        d = local - 0.5
        xy = np.stack(
            [
                (cos * d[:, 0] - sin * d[:, 1]) * roi.width + roi.cx,
                (sin * d[:, 0] + cos * d[:, 1]) * roi.height + roi.cy,
            ],
            axis=1,
        )
        z = raw[:_USED_LANDMARKS, 2].astype(np.float64) / _LANDMARKS_SIZE * roi.width
        vis = sigmoid(raw[:_USED_LANDMARKS, 3]).astype(np.float32)
        return _LandmarkOutput(xy=xy, z=z, visibility=vis)


def _refine_from_heatmap(
    xy: npt.NDArray[np.float64], heatmap: npt.NDArray[np.float32]
) -> npt.NDArray[np.float64]:
    """RefineLandmarksFromHeatmapCalculator: each landmark inside the heatmap moves to the
    sigmoid-weighted mean cell of the 7 x 7 window around it (cut at the heatmap's edges),
    if that window's peak is at least 0.5; cell indices / size, no half-cell offset, as
    MediaPipe does. Only the landmarks ``xy`` holds are refined."""
    hm_h, hm_w, _ = heatmap.shape
    off = (_HEATMAP_KERNEL - 1) // 2
    n = xy.shape[0]
    # C++ float -> int conversion truncates toward zero.
    col = np.trunc(xy[:, 0] * hm_w).astype(np.int64)
    row = np.trunc(xy[:, 1] * hm_h).astype(np.int64)
    inside = (col >= 0) & (col < hm_w) & (row >= 0) & (row < hm_h)
    # Windows of every landmark at once: cells off the heatmap get weight 0 (sigmoid of
    # -inf), which is the calculator's cut window.
    padded = np.pad(heatmap[:, :, :n], ((off, off), (off, off), (0, 0)), constant_values=-np.inf)
    steps = np.arange(-off, off + 1)
    rows = np.clip(row, 0, hm_h - 1)[:, None] + steps  # n x 7, heatmap rows
    cols = np.clip(col, 0, hm_w - 1)[:, None] + steps
    conf = sigmoid(
        padded[rows[:, :, None] + off, cols[:, None, :] + off, np.arange(n)[:, None, None]]
    )
    total = conf.sum(axis=(1, 2))
    refine = inside & (conf.max(axis=(1, 2)) >= _HEATMAP_MIN_CONF) & (total > 0)
    safe = np.where(total > 0, total, 1.0)
    out = xy.copy()
    out[refine, 0] = ((conf.sum(axis=1) * cols).sum(axis=1) / hm_w / safe)[refine]
    out[refine, 1] = ((conf.sum(axis=2) * rows).sum(axis=1) / hm_h / safe)[refine]
    return out


class _OneEuro:
    """mediapipe/util/filtering/one_euro_filter.cc, vectorized over values."""

    def __init__(self) -> None:
        self.hz = _FILTER_START_HZ
        self.last_ns = 0
        self.raw: npt.NDArray[np.float64] | None = None
        self.x: npt.NDArray[np.float64] | None = None
        self.dx: npt.NDArray[np.float64] | None = None

    def _alpha(self, cutoff: npt.NDArray[np.float64] | float) -> Any:
        tau = 1.0 / (2 * math.pi * np.asarray(cutoff))
        return 1.0 / (1.0 + tau * self.hz)

    def apply(
        self, t_ns: int, value_scale: float, value: npt.NDArray[np.float64]
    ) -> npt.NDArray[np.float64]:
        if self.last_ns >= t_ns and self.x is not None:
            return value  # MediaPipe returns the value as is for a stamp not rising
        # The graph's filter starts on the first frame even at stamp 0, and keeps its 30 Hz
        # for the next one after a 0 stamp: its output on a still crop, then a 30 px step,
        # matches this to 0.1-1 px at 30 and at 3 Hz, and not one_euro_filter.cc as read
        # (which skips a first stamp of 0).
        if self.last_ns > 0 and t_ns != 0:
            self.hz = 1e9 / (t_ns - self.last_ns)
        self.last_ns = t_ns
        dvalue = (
            np.zeros_like(value) if self.raw is None else (value - self.raw) * value_scale * self.hz
        )
        a_d = self._alpha(_DERIVATE_CUTOFF)
        self.dx = dvalue if self.dx is None else a_d * dvalue + (1 - a_d) * self.dx
        a = self._alpha(_MIN_CUTOFF + _BETA * np.abs(self.dx))
        self.x = value if self.x is None else a * value + (1 - a) * self.x
        self.raw = value
        return self.x


class PoseModels:
    """``copies`` pairs of detector and landmark interpreters, lent to one call at a time:
    a LiteRT interpreter must not run in two threads at once, and building one (XNNPACK
    packs the weights) costs ~0.2 CPU-s, so the trackers share them and they are all
    built here, at start-up (quietly, while nothing else writes to stderr)."""

    def __init__(
        self, detector_model: bytes, landmark_model: bytes, min_score: float, copies: int = 1
    ) -> None:
        interpreter_class(_FEATURE)  # a missing extra fails here with its message
        self._free: queue.SimpleQueue[tuple[PoseDetector, PoseLandmarkModel]] = queue.SimpleQueue()
        for _ in range(copies):
            pair = (
                PoseDetector(detector_model, min_score),
                PoseLandmarkModel(landmark_model, min_score),
            )
            self._free.put(pair)

    @contextmanager
    def borrow(self) -> Iterator[tuple[PoseDetector, PoseLandmarkModel]]:
        pair = self._free.get()  # waits while every copy is in use
        try:
            yield pair
        finally:
            self._free.put(pair)


class LitePoseTracker:
    """One PoseLandmarker (VIDEO mode, one pose) on a stream of images, through LiteRT.

    ``detect_for_video(rgb, t_ms)`` mirrors the graph's call: landmarks normalized to the
    image given, or None when no pose is present. The tracker holds only the state that
    loops back between frames; the interpreters come from ``models``.
    """

    def __init__(self, models: PoseModels) -> None:
        self._models = models
        self._roi: Roi | None = None  # PreviousLoopbackCalculator's rect for this frame
        self.reset_smoothing()

    def close(self) -> None:
        """Nothing to free (the interpreters are PoseModels'); the graph's API has it."""

    def reset_smoothing(self) -> None:
        self._filter = _OneEuro()
        self._visibility: FloatArray | None = None

    def detect_for_video(self, rgb: ImageArray, t_ms: int) -> PoseLandmarks | None:
        if rgb.ndim != 3 or rgb.shape[2] != 3 or rgb.dtype != np.uint8:
            raise PerceptionError(f"pose tracker: need H x W x 3 uint8, got {rgb.shape}")
        h, w = rgb.shape[:2]
        with self._models.borrow() as (detector, landmarks):
            roi = self._roi if self._roi is not None else detector.detect(rgb)
            out = landmarks.run(rgb, roi) if roi is not None else None
        if out is None:
            # No rect loops back, so the next frame runs the detector; the smoothing
            # calculators reset on a frame without landmarks.
            self._roi = None
            self.reset_smoothing()
            return None
        self._roi = _roi_from_points(out.xy[33], out.xy[34], w, h)
        # VisibilitySmoothingCalculator, then LandmarksSmoothingCalculator (one-euro on
        # pixel coordinates, z scaled by the width; velocity scaled by the next ROI's size).
        vis = out.visibility[:_POSE_LANDMARKS]
        if self._visibility is not None:
            vis = (_VISIBILITY_ALPHA * vis + (1 - _VISIBILITY_ALPHA) * self._visibility).astype(
                np.float32
            )
        self._visibility = vis
        scale = (self._roi.width * w + self._roi.height * h) / 2.0
        px = np.concatenate(
            [out.xy[:_POSE_LANDMARKS] * [w, h], out.z[:_POSE_LANDMARKS, None] * w], axis=1
        )
        if scale >= 1e-6:  # OneEuroFilterConfig.min_allowed_object_scale
            px = self._filter.apply(t_ms * 1_000_000, 1.0 / scale, px)
        xy = (px[:, :2] / [w, h]).astype(np.float32)
        return PoseLandmarks(xy=xy, visibility=vis)


def read_models(modules: Path) -> tuple[bytes, bytes]:
    """The detector and full landmark models shipped in the mediapipe wheel."""
    paths = (
        modules / "pose_detection" / "pose_detection.tflite",
        modules / "pose_landmark" / "pose_landmark_full.tflite",
    )
    for p in paths:
        if not p.is_file():
            raise PerceptionError(
                f"{p}: model missing from the mediapipe wheel; install mediapipe==0.10.14 "
                "(later releases ship no models)"
            )
    return paths[0].read_bytes(), paths[1].read_bytes()
