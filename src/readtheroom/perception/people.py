"""Per-frame arrays from any detector -> the records the rest of the pipeline uses."""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from readtheroom.records import FloatArray, PersonObservation

from .coco import N_COCO
from .distance import DEFAULT_RADIUS_PX, shoulder_distance_m


def clean_keypoints(
    xy_px: npt.ArrayLike, conf: npt.ArrayLike, *, min_conf: float = 0.0
) -> tuple[FloatArray, FloatArray]:
    """COCO-17 arrays with the schema's conventions: conf in [0, 1]; a keypoint below
    ``min_conf`` or non-finite is missing (NaN position, conf 0)."""
    xy = np.asarray(xy_px, dtype=np.float32).reshape(N_COCO, 2).copy()
    c = np.clip(np.nan_to_num(np.asarray(conf, dtype=np.float32).reshape(N_COCO)), 0.0, 1.0)
    bad = ~np.isfinite(xy).all(axis=1) | (c <= min_conf)
    xy[bad] = np.nan
    c[bad] = 0.0
    return xy, c.astype(np.float32)


def box_around(
    box_xyxy: npt.ArrayLike, xy_px: FloatArray, conf: FloatArray
) -> tuple[float, float, float, float]:
    """The detector's box, grown if needed so that it holds every kept keypoint."""
    x1, y1, x2, y2 = (float(v) for v in np.asarray(box_xyxy, dtype=np.float64).reshape(4))
    seen = conf > 0
    if seen.any():
        pts = xy_px[seen]
        x1, y1 = min(x1, float(pts[:, 0].min())), min(y1, float(pts[:, 1].min()))
        x2, y2 = max(x2, float(pts[:, 0].max())), max(y2, float(pts[:, 1].max()))
    return (x1, y1, x2, y2)


def build_people(
    boxes_xyxy: npt.ArrayLike,
    keypoints_xy_px: npt.ArrayLike,
    keypoint_conf: npt.ArrayLike,
    track_ids: npt.ArrayLike,
    *,
    depth_m: FloatArray | None = None,
    image_size: tuple[int, int] | None = None,
    radius_px: float = DEFAULT_RADIUS_PX,
    min_conf: float = 0.0,
    fallback_distance_m: npt.ArrayLike | None = None,
) -> tuple[PersonObservation, ...]:
    """Records for ``N`` people (boxes ``N x 4``, keypoints ``N x 17 x 2``, conf
    ``N x 17``, ids ``N``); ids below 0 (untracked) are left out. Distance from
    ``depth_m`` around the shoulders, else ``fallback_distance_m`` (e.g. the camera's own)."""
    boxes = np.asarray(boxes_xyxy, dtype=np.float64).reshape(-1, 4)
    xy_all = np.asarray(keypoints_xy_px, dtype=np.float32).reshape(-1, N_COCO, 2)
    conf_all = np.asarray(keypoint_conf, dtype=np.float32).reshape(-1, N_COCO)
    ids = np.asarray(track_ids, dtype=np.int64).reshape(-1)
    fallback = (
        np.full(len(ids), np.nan)
        if fallback_distance_m is None
        else np.asarray(fallback_distance_m, dtype=np.float64).reshape(-1)
    )
    if not (len(boxes) == len(xy_all) == len(conf_all) == len(ids) == len(fallback)):
        raise ValueError(
            f"build_people: {len(boxes)} boxes, {len(xy_all)} keypoint sets, "
            f"{len(conf_all)} confidence sets, {len(ids)} ids; they must match"
        )
    people = []
    for i in range(len(ids)):
        if ids[i] < 0:
            continue
        xy, conf = clean_keypoints(xy_all[i], conf_all[i], min_conf=min_conf)
        dist = shoulder_distance_m(depth_m, xy, conf, image_size, radius_px)
        if np.isnan(dist):
            dist = float(fallback[i])
        people.append(
            PersonObservation(
                track_id=int(ids[i]),
                bbox_xyxy_px=box_around(boxes[i], xy, conf),
                keypoints_xy_px=xy,
                keypoint_conf=conf,
                distance_m=dist,
            )
        )
    return tuple(sorted(people, key=lambda p: p.track_id))
