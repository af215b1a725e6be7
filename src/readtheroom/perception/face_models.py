"""MediaPipe's static-mode face mesh without its graph: the two models through LiteRT.

``FaceMesh(static_image_mode=True, max_num_faces=1, refine_landmarks=False)`` runs two
small models on each image: the short-range face detector (128x128) and the 468-point
face landmarks (192x192). Invoked directly they cost 2.4-2.5 and 2.9-3.0 ms of CPU;
through the solution graph, in ``run`` on two_girls_turns.mp4, a face cost 13.8 ms, and
8.6 ms here (bench/RESULTS.md, issue 17 session 9). Here the graph's steps are written
out in numpy and OpenCV around ``ai_edge_litert``'s interpreter, with the same
constants: each step names the MediaPipe calculator it stands for, and the constants
come from the graphs the ``mediapipe==0.10.14`` wheel was built from (MediaPipe's
sources: ``modules/face_detection/face_detection_short_range.pbtxt``,
``face_detection.pbtxt``, ``modules/face_landmark/face_landmark_front_cpu.pbtxt``,
``face_detection_front_detection_to_roi.pbtxt``, ``face_landmark_cpu.pbtxt``, and the
calculators' own code for their defaults; ``python/solutions/face_mesh.py`` for the
two thresholds the solution sets).

A :class:`LiteFaceMesh` holds one interpreter per model and is used by one thread at a
time (LiteRT interpreters are not thread-safe).
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import cv2
import numpy as np
import numpy.typing as npt

from readtheroom.records import ImageArray

from .litert import mediapipe_model, new_interpreter, sigmoid, ssd_anchor_centres

FloatArray = npt.NDArray[np.float64]

LANDMARKS_MODEL = "face_landmark/face_landmark.tflite"


@dataclasses.dataclass(frozen=True)
class DetectorModel:
    """One of MediaPipe's face detectors, as its FaceDetectionOptions set it up: the
    model file, the square input side (also the x/y/w/h scale of its coordinates), the
    SsdAnchorsCalculator strides and whether each layer adds the interpolated anchor
    (``interpolated_scale_aspect_ratio`` 1.0: two anchors a cell and layer; 0.0: one)."""

    model: str
    input_px: int
    strides: tuple[int, ...]
    anchors_per_layer: int


#: FaceDetectionShortRange (face_detection_short_range.pbtxt): the face mesh's detector.
SHORT_RANGE = DetectorModel(
    "face_detection/face_detection_short_range.tflite", 128, (8, 16, 16, 16), 2
)
#: FaceDetectionFullRange (face_detection_full_range.pbtxt, the sparse model the
#: solution's model_selection=1 loads): faces up to ~5 m, the mediapipe backend's.
FULL_RANGE = DetectorModel("face_detection/face_detection_full_range_sparse.tflite", 192, (4,), 1)
# TensorsToDetectionsCalculator (face_detection.pbtxt): 16 coordinates a box (x, y, w,
# h, then 6 keypoints), in input pixels; the logit clipped to +-100, then the sigmoid.
_NUM_KEYPOINTS = 6
_SCORE_CLIP = 100.0
# NonMaxSuppressionCalculator (face_detection.pbtxt): weighted, IoU above 0.3.
_NMS_MIN_IOU = 0.3
# FaceDetectionFrontDetectionToRoi: DetectionsToRectsCalculator rotates the box so the
# eyes (keypoints 0 and 1) are level; RectTransformationCalculator squares it on its
# long side and scales it by 1.5.
_LEFT_EYE, _RIGHT_EYE = 0, 1
_ROI_SCALE = 1.5
# FaceLandmarkCpu: the 192x192 input in [0, 1], 468 landmarks, and the face-presence
# ThresholdingCalculator, whose threshold the solution sets to min_tracking_confidence
# (0.5 by default; it applies in static mode too).
_LANDMARKS_SIZE = 192
_NUM_LANDMARKS = 468
MIN_FACE_PRESENCE = 0.5


@dataclasses.dataclass(frozen=True)
class RotatedRect:
    """A rectangle in image pixels turned by ``rotation_rad`` about its centre
    (clockwise on screen, y pointing down: MediaPipe's ``NormalizedRect`` in pixels)."""

    centre_x_px: float
    centre_y_px: float
    width_px: float
    height_px: float
    rotation_rad: float = 0.0

    def corners(self) -> FloatArray:
        """Bottom-left, top-left, top-right and bottom-right corners ``(4, 2)``: the
        order of ``cv::boxPoints``, which ImageToTensorCalculator maps to the tensor's."""
        c, s = math.cos(self.rotation_rad), math.sin(self.rotation_rad)
        half = np.array([[-0.5, 0.5], [-0.5, -0.5], [0.5, -0.5], [0.5, 0.5]])
        u = half[:, 0] * self.width_px
        v = half[:, 1] * self.height_px
        return np.stack(
            [self.centre_x_px + c * u - s * v, self.centre_y_px + s * u + c * v], axis=1
        )

    def to_image(self, uv: FloatArray) -> FloatArray:
        """Points ``(n, 2)`` given in [0, 1] of the rectangle, in image pixels."""
        c, s = math.cos(self.rotation_rad), math.sin(self.rotation_rad)
        u = (uv[:, 0] - 0.5) * self.width_px
        v = (uv[:, 1] - 0.5) * self.height_px
        return np.stack(
            [self.centre_x_px + c * u - s * v, self.centre_y_px + s * u + c * v], axis=1
        )


def image_to_tensor(
    rgb: ImageArray, roi: RotatedRect, size: int, border: int, value_range: tuple[float, float]
) -> npt.NDArray[np.float32]:
    """ImageToTensorCalculator on CPU: the ROI's corners mapped onto the tensor's
    corners, bilinear on the 8-bit pixels, then scaled to ``value_range``."""
    src = roi.corners()[:3].astype(np.float32)
    dst = np.array([[0, size], [0, 0], [size, 0]], dtype=np.float32)
    matrix = cv2.getAffineTransform(src, dst)
    warped = cv2.warpAffine(rgb, matrix, (size, size), flags=cv2.INTER_LINEAR, borderMode=border)
    lo, hi = value_range
    out = warped.astype(np.float32) * np.float32((hi - lo) / 255.0) + np.float32(lo)
    return out[np.newaxis]


def letterboxed(width_px: int, height_px: int) -> RotatedRect:
    """The whole image padded to a square (``keep_aspect_ratio``, image_to_tensor_utils'
    PadRoi for a square tensor): the padding is the letterbox."""
    side = float(max(width_px, height_px))
    return RotatedRect(width_px / 2.0, height_px / 2.0, side, side)


@dataclasses.dataclass(frozen=True)
class FaceDetection:
    """The best face of an image: its box ``(xmin, ymin, xmax, ymax)`` and six keypoints
    ``(6, 2)`` (eyes, nose tip, mouth, ear tragions) in image pixels, and its score."""

    box_px: tuple[float, float, float, float]
    keypoints_px: FloatArray
    score: float


def _iou(box: FloatArray, boxes: FloatArray) -> FloatArray:
    """Intersection over union of ``box`` (4,) with each of ``boxes`` (n, 4), as xyxy."""
    lo = np.maximum(box[:2], boxes[:, :2])
    hi = np.minimum(box[2:], boxes[:, 2:])
    inter = np.prod(np.clip(hi - lo, 0.0, None), axis=1)
    area = np.prod(box[2:] - box[:2])
    areas = np.prod(boxes[:, 2:] - boxes[:, :2], axis=1)
    union = area + areas - inter
    return np.where(union > 0, inter / np.where(union > 0, union, 1.0), 0.0)


class FaceDetector:
    """FaceDetection (face_detection.pbtxt) with one of its models: the faces found in
    an image at ``min_score`` or above, best first."""

    def __init__(self, detector: DetectorModel, min_score: float, feature: str) -> None:
        self._it = new_interpreter(mediapipe_model(detector.model, feature), feature)
        self._input = self._it.get_input_details()[0]["index"]
        outputs = {d["shape"][-1]: d["index"] for d in self._it.get_output_details()}
        self._boxes, self._scores = outputs[4 + 2 * _NUM_KEYPOINTS], outputs[1]
        self._size = detector.input_px
        self._anchors = ssd_anchor_centres(
            detector.strides, detector.input_px, detector.anchors_per_layer
        )
        self.min_score = min_score

    def detect(self, rgb: ImageArray) -> FaceDetection | None:
        """The best face (the face mesh keeps one: ClipDetectionVectorSizeCalculator)."""
        faces = self.detect_all(rgb, most=1)
        return faces[0] if faces else None

    def detect_all(self, rgb: ImageArray, most: int | None = None) -> list[FaceDetection]:
        h, w = rgb.shape[:2]
        roi = letterboxed(w, h)
        # ImageToTensorCalculator: keep_aspect_ratio, BORDER_ZERO, values in [-1, 1]
        tensor = image_to_tensor(rgb, roi, self._size, cv2.BORDER_CONSTANT, (-1.0, 1.0))
        self._it.set_tensor(self._input, tensor)
        self._it.invoke()
        raw = self._it.get_tensor(self._boxes)[0].astype(np.float64)
        logits = self._it.get_tensor(self._scores)[0, :, 0].astype(np.float64)
        # TensorsToDetectionsCalculator: sigmoid of the clipped logit, kept at min_score
        scores = sigmoid(np.clip(logits, -_SCORE_CLIP, _SCORE_CLIP))
        keep = np.flatnonzero(scores >= self.min_score)
        if keep.size == 0:
            return []
        # ... boxes and keypoints decoded from the anchors (x before y: reverse order)
        anchors = self._anchors[keep]
        coords = raw[keep] / float(self._size)
        centre = coords[:, :2] + anchors
        half = coords[:, 2:4] / 2.0
        boxes = np.concatenate([centre - half, centre + half], axis=1)
        points = coords[:, 4:].reshape(-1, _NUM_KEYPOINTS, 2) + anchors[:, np.newaxis]
        valid = (half >= 0).all(axis=1)  # negative sizes are dropped (b/171391719)
        boxes, points, scores = boxes[valid], points[valid], scores[keep][valid]
        out: list[FaceDetection] = []
        # NonMaxSuppressionCalculator (WEIGHTED): the best box left takes every box left
        # overlapping it by more than the IoU threshold (itself included); its corners
        # and keypoints become their score-weighted mean, its score stays its own.
        left = np.argsort(-scores, kind="stable")
        while left.size and (most is None or len(out) < most):
            best = left[0]
            near = _iou(boxes[best], boxes[left]) > _NMS_MIN_IOU
            # an empty box overlaps nothing, itself neither: it is kept as it is, and
            # the calculator's loop stops there (nothing was removed)
            stop = not near.any()
            group = left[:1] if stop else left[near]
            weights = scores[group] / scores[group].sum()
            box = weights @ boxes[group]
            kps = np.einsum("n,nkd->kd", weights, points[group])
            # DetectionProjectionCalculator: from the letterboxed tensor back to the image
            (x0, y0), (x1, y1) = roi.to_image(box.reshape(2, 2))
            out.append(
                FaceDetection(
                    box_px=(float(x0), float(y0), float(x1), float(y1)),
                    keypoints_px=roi.to_image(kps),
                    score=float(scores[best]),
                )
            )
            left = left[:0] if stop else left[~near]
        return out


def landmarks_roi(face: FaceDetection) -> RotatedRect:
    """FaceDetectionFrontDetectionToRoi: the detection's box turned so the eyes are
    level (DetectionsToRectsCalculator, target angle 0), squared on its long side and
    scaled by 1.5 about its centre (RectTransformationCalculator)."""
    x0, y0, x1, y1 = face.box_px
    (lx, ly), (rx, ry) = face.keypoints_px[_LEFT_EYE], face.keypoints_px[_RIGHT_EYE]
    rotation = -math.atan2(-(ry - ly), rx - lx)
    rotation -= 2 * math.pi * math.floor((rotation + math.pi) / (2 * math.pi))  # NormalizeRadians
    side = _ROI_SCALE * max(x1 - x0, y1 - y0)
    return RotatedRect((x0 + x1) / 2.0, (y0 + y1) / 2.0, side, side, rotation)


class FaceLandmarks:
    """FaceLandmarkCpu: the 468 landmarks of the face in a ROI, in image pixels with z
    on the scale of x (None when the face-presence score is below ``min_presence``)."""

    def __init__(self, model: Path, feature: str, min_presence: float = MIN_FACE_PRESENCE) -> None:
        self._it = new_interpreter(model, feature)
        self._input = self._it.get_input_details()[0]["index"]
        outputs = {d["shape"][-1]: d["index"] for d in self._it.get_output_details()}
        self._points, self._flag = outputs[3 * _NUM_LANDMARKS], outputs[1]
        self.min_presence = min_presence

    def landmarks(self, rgb: ImageArray, roi: RotatedRect) -> FloatArray | None:
        if not roi.width_px > 0:  # the graph refuses an empty ROI (ValidateRoi)
            return None
        # ImageToTensorCalculator: the rotated ROI, border replicated, values in [0, 1]
        tensor = image_to_tensor(rgb, roi, _LANDMARKS_SIZE, cv2.BORDER_REPLICATE, (0.0, 1.0))
        self._it.set_tensor(self._input, tensor)
        self._it.invoke()
        # TensorsToFloatsCalculator (sigmoid) and ThresholdingCalculator
        logit = self._it.get_tensor(self._flag).reshape(-1)[:1]
        if float(sigmoid(logit)[0]) < self.min_presence:
            return None
        raw = self._it.get_tensor(self._points).reshape(_NUM_LANDMARKS, 3).astype(np.float64)
        # TensorsToLandmarksCalculator: [0, 1] of the ROI, z scaled as x (normalize_z 1);
        # LandmarkProjectionCalculator: rotated and scaled into the image, z by its width
        uvz = raw / _LANDMARKS_SIZE
        xy = roi.to_image(uvz[:, :2])
        return np.column_stack([xy, uvz[:, 2] * roi.width_px])


class LiteFaceMesh:
    """The static-mode face mesh on one image: the best face's 468 landmarks as the
    solution returns them, x and y over the image's width and height, z over its width
    (``(468, 3)``), or None where no face is found. One thread at a time."""

    def __init__(self, min_face_score: float, feature: str = "the facemesh head-pose estimator"):
        landmarks = mediapipe_model(LANDMARKS_MODEL, feature)
        self.detector = FaceDetector(SHORT_RANGE, min_face_score, feature)
        self.landmarker = FaceLandmarks(landmarks, feature)
        # the first invoke of each sets itself up: not on a frame's time
        blank = np.zeros((64, 64, 3), dtype=np.uint8)
        self.detector.detect(blank)
        self.landmarker.landmarks(blank, RotatedRect(32.0, 32.0, 64.0, 64.0))

    def process(self, rgb: ImageArray) -> FloatArray | None:
        face = self.detector.detect(rgb)
        if face is None:
            return None
        points = self.landmarker.landmarks(rgb, landmarks_roi(face))
        if points is None:
            return None
        h, w = rgb.shape[:2]
        return points / np.array([w, h, w], dtype=np.float64)


__all__ = [
    "FULL_RANGE",
    "MIN_FACE_PRESENCE",
    "SHORT_RANGE",
    "DetectorModel",
    "FaceDetection",
    "FaceDetector",
    "FaceLandmarks",
    "LiteFaceMesh",
    "RotatedRect",
    "image_to_tensor",
    "landmarks_roi",
    "letterboxed",
]
