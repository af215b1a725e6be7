"""Keypoint layouts -> COCO-17, and boxes from keypoints.

Every backend stores keypoints in COCO-17 order (``readtheroom.records.COCO17``); this
module holds the index maps from the layouts the backends produce.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from readtheroom.records import COCO17, FloatArray

N_COCO = len(COCO17)

# BlazePose (33 landmarks) index of each COCO-17 keypoint, in COCO order.
BLAZEPOSE_TO_COCO: tuple[int, ...] = (
    0,  # nose
    2,  # left eye (BlazePose 1-3 are inner/centre/outer; 2 is the centre)
    5,  # right eye
    7,  # left ear
    8,  # right ear
    11,  # left shoulder
    12,  # right shoulder
    13,  # left elbow
    14,  # right elbow
    15,  # left wrist
    16,  # right wrist
    23,  # left hip
    24,  # right hip
    25,  # left knee
    26,  # right knee
    27,  # left ankle
    28,  # right ankle
)


def from_layout(
    xy_px: npt.ArrayLike,
    conf: npt.ArrayLike,
    index_map: tuple[int, ...],
    *,
    min_conf: float = 0.0,
) -> tuple[FloatArray, FloatArray]:
    """Pick the COCO-17 keypoints out of another layout.

    ``xy_px`` is ``K x 2`` pixels and ``conf`` is ``K`` in [0, 1]; ``index_map[i]`` is the
    source index of COCO keypoint ``i`` (``-1`` when the layout lacks it). Keypoints below
    ``min_conf`` or non-finite become missing: NaN position, confidence 0.
    """
    src_xy = np.asarray(xy_px, dtype=np.float32).reshape(-1, 2)
    src_conf = np.asarray(conf, dtype=np.float32).reshape(-1)
    out_xy = np.full((N_COCO, 2), np.nan, dtype=np.float32)
    out_conf = np.zeros(N_COCO, dtype=np.float32)
    for i, j in enumerate(index_map):
        if j < 0 or j >= len(src_xy):
            continue
        c = float(src_conf[j]) if j < len(src_conf) else 0.0
        p = src_xy[j]
        if np.isfinite(p).all() and np.isfinite(c) and c > min_conf:
            out_xy[i] = p
            out_conf[i] = min(max(c, 0.0), 1.0)
    return out_xy, out_conf


def blazepose_to_coco(
    xy_px: npt.ArrayLike, visibility: npt.ArrayLike, *, min_conf: float = 0.0
) -> tuple[FloatArray, FloatArray]:
    """BlazePose 33 landmarks (pixels, visibility) -> COCO-17 (pixels, confidence)."""
    return from_layout(xy_px, visibility, BLAZEPOSE_TO_COCO, min_conf=min_conf)


def bbox_from_keypoints(
    xy_px: FloatArray,
    conf: FloatArray,
    *,
    min_conf: float = 0.0,
    margin: float = 0.1,
    image_size: tuple[int, int] | None = None,
) -> tuple[float, float, float, float] | None:
    """The box around the confident keypoints, grown by ``margin`` of its size per side.

    Clipped to ``image_size`` (``(w, h)``) when given; ``None`` with no usable keypoint.
    """
    ok = (conf > min_conf) & np.isfinite(xy_px).all(axis=1)
    if not ok.any():
        return None
    pts = xy_px[ok]
    x1, y1 = pts.min(axis=0)
    x2, y2 = pts.max(axis=0)
    # A person seen as one keypoint still gets a box of some size.
    pad = max(float(x2 - x1), float(y2 - y1), 8.0) * margin
    box = [float(x1) - pad, float(y1) - pad, float(x2) + pad, float(y2) + pad]
    if image_size is not None:
        w, h = image_size
        box = [
            min(max(box[0], 0.0), w),
            min(max(box[1], 0.0), h),
            min(max(box[2], 0.0), w),
            min(max(box[3], 0.0), h),
        ]
    return (box[0], box[1], box[2], box[3])
