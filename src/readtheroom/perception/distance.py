"""A person's distance: the mean valid depth around the shoulder midpoint (as in the paper).

The depth image may have another resolution than the RGB image the keypoints live in
(the ZED's depth is often half size), so coordinates are scaled to the depth grid. The
reader has already turned 32FC1 metres and 16UC1 millimetres into float32 metres with NaN
holes; zeros and non-finite values count as "no reading" here too.
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

from readtheroom.records import KP

_LS, _RS = KP["left_shoulder"], KP["right_shoulder"]
DEFAULT_RADIUS_PX = 8.0


def shoulder_distance_m(
    depth_m: npt.NDArray[np.floating] | None,
    keypoints_xy_px: npt.NDArray[np.floating],
    keypoint_conf: npt.NDArray[np.floating],
    image_size: tuple[int, int] | None = None,
    radius_px: float = DEFAULT_RADIUS_PX,
    *,
    min_conf: float = 0.3,
) -> float:
    """Mean of the valid depth within ``radius_px`` (RGB pixels) of the shoulder midpoint.

    ``image_size`` is the RGB ``(width, height)`` the keypoints are in; ``None`` means the
    depth image's own size. With one shoulder visible its position is used; NaN when no
    shoulder is confident, the point is outside the image, or no depth in the
    neighbourhood is valid.
    """
    if depth_m is None:
        return math.nan
    xy = np.asarray(keypoints_xy_px, dtype=np.float64).reshape(-1, 2)
    conf = np.asarray(keypoint_conf, dtype=np.float64).reshape(-1)
    pts = [xy[i] for i in (_LS, _RS) if conf[i] >= min_conf and np.isfinite(xy[i]).all()]
    if not pts:
        return math.nan
    cx, cy = np.mean(pts, axis=0)
    dh, dw = depth_m.shape[:2]
    w, h = image_size if image_size is not None else (dw, dh)
    sx, sy = dw / float(w), dh / float(h)
    x, y = cx * sx, cy * sy
    if not (0.0 <= x < dw and 0.0 <= y < dh):
        return math.nan
    r = max(radius_px * max(sx, sy), 0.5)
    x0, x1 = max(math.floor(x - r), 0), min(math.ceil(x + r) + 1, dw)
    y0, y1 = max(math.floor(y - r), 0), min(math.ceil(y + r) + 1, dh)
    patch = np.asarray(depth_m[y0:y1, x0:x1], dtype=np.float64)
    yy, xx = np.mgrid[y0:y1, x0:x1]
    inside = (xx + 0.5 - x) ** 2 + (yy + 0.5 - y) ** 2 <= r * r
    valid = inside & np.isfinite(patch) & (patch > 0.0)
    if not valid.any():
        return math.nan
    return float(patch[valid].mean())
