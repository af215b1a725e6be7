"""ROS4HRI Skeleton2D -> COCO-17 and the body ids, without rclpy (hri_bodies)."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from readtheroom.engine.ros2.hri_bodies import (
    SKELETON2D_POINTS,
    SKELETON2D_TO_COCO,
    BodyIds,
    LiveHriBodies,
    coco_from_skeleton2d,
)
from readtheroom.records import COCO17, KP, Frame

W, H = 640, 480

# The Skeleton2D point names, in message order (ros4hri/hri_msgs' constants).
SKELETON2D_NAMES = [
    "nose",
    "neck",
    "right_shoulder",
    "right_elbow",
    "right_wrist",
    "left_shoulder",
    "left_elbow",
    "left_wrist",
    "right_hip",
    "right_knee",
    "right_ankle",
    "left_hip",
    "left_knee",
    "left_ankle",
    "left_eye",
    "right_eye",
    "left_ear",
    "right_ear",
]


def _points(xyc: np.ndarray) -> list[SimpleNamespace]:
    return [SimpleNamespace(x=float(x), y=float(y), c=float(c)) for x, y, c in xyc]


def _skeleton(seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    xyc = np.column_stack([rng.uniform(0, 1, (18, 2)), rng.uniform(0.2, 1.0, 18)])
    return xyc.astype(np.float32)


def test_the_map_follows_the_point_names() -> None:
    assert len(SKELETON2D_NAMES) == SKELETON2D_POINTS
    assert tuple(SKELETON2D_NAMES.index(name) for name in COCO17) == SKELETON2D_TO_COCO


def test_the_map_matches_the_generated_message_constants() -> None:
    msg = pytest.importorskip("hri_msgs.msg", reason="hri_msgs not built; run `make msgs`")
    if not hasattr(msg, "Skeleton2D"):
        pytest.skip("hri_msgs built without Skeleton2D; run `make msgs`")
    for coco, index in zip(COCO17, SKELETON2D_TO_COCO, strict=True):
        assert getattr(msg.Skeleton2D, coco.upper()) == index
    assert len(msg.Skeleton2D().skeleton) == SKELETON2D_POINTS


def test_normalised_points_become_pixels_of_the_frame() -> None:
    xyc = _skeleton()
    xy, conf = coco_from_skeleton2d(_points(xyc), W, H)
    assert xy.shape == (17, 2) and conf.shape == (17,)
    nose, left_eye, right_ear = xyc[0], xyc[14], xyc[17]
    np.testing.assert_allclose(xy[KP["nose"]], nose[:2] * (W, H), rtol=1e-6)
    np.testing.assert_allclose(xy[KP["left_eye"]], left_eye[:2] * (W, H), rtol=1e-6)
    np.testing.assert_allclose(xy[KP["right_ear"]], right_ear[:2] * (W, H), rtol=1e-6)
    assert conf[KP["left_shoulder"]] == pytest.approx(xyc[5, 2])
    assert conf[KP["right_hip"]] == pytest.approx(xyc[8, 2])


def test_unseen_points_are_missing_and_off_image_ones_kept() -> None:
    xyc = _skeleton()
    xyc[0, 2] = 0.0  # the nose not seen
    xyc[4] = (1.05, 0.5, 0.4)  # the right wrist just off the image's right edge
    xyc[5, 0] = np.nan
    xy, conf = coco_from_skeleton2d(_points(xyc), W, H)
    assert np.isnan(xy[KP["nose"]]).all() and conf[KP["nose"]] == 0.0
    assert np.isnan(xy[KP["left_shoulder"]]).all() and conf[KP["left_shoulder"]] == 0.0
    assert xy[KP["right_wrist"], 0] == pytest.approx(1.05 * W)
    assert conf[KP["right_wrist"]] == pytest.approx(0.4)


def test_body_ids_keep_their_number_or_get_a_free_one() -> None:
    ids = BodyIds()
    assert ids.track_id("b3") == 3
    assert ids.track_id("xbmnq") == 1
    assert ids.track_id("body_3") == 2  # 3 is taken: the lowest free number
    assert ids.track_id("abcde") == 4
    assert ids.track_id("b3") == 3 and ids.track_id("xbmnq") == 1  # stable


def _msg(xyc: np.ndarray) -> SimpleNamespace:
    return SimpleNamespace(skeleton=_points(xyc))


def test_a_frame_gets_each_bodys_nearest_skeleton() -> None:
    bodies = LiveHriBodies(max_dt_s=0.5 / 15)
    t0 = 1000.0
    for k in range(5):
        bodies.add("b1", t0 + k / 15, _msg(_skeleton(k)))
    bodies.add("b2", t0 + 2 / 15, _msg(_skeleton(9)))
    rgb = np.zeros((H, W, 3), np.uint8)
    depth = np.full((H // 2, W // 2), 2.5, np.float32)
    bodies.t0_s = t0

    people = bodies.process(Frame(2, 2 / 15, rgb, depth)).people
    assert [p.track_id for p in people] == [1, 2]
    xy, _ = coco_from_skeleton2d(_points(_skeleton(2)), W, H)
    np.testing.assert_array_equal(people[0].keypoints_xy_px, xy)
    assert people[0].distance_m == pytest.approx(2.5)  # the depth at the shoulders
    x1, y1, x2, y2 = people[0].bbox_xyxy_px
    seen = xy[~np.isnan(xy).any(axis=1)]
    assert x1 <= seen[:, 0].min() and x2 >= seen[:, 0].max()
    assert y1 <= seen[:, 1].min() and y2 >= seen[:, 1].max()

    later = bodies.process(Frame(4, 4 / 15, rgb, None)).people
    assert [p.track_id for p in later] == [1]  # b2's only skeleton is 2 frames away
    assert np.isnan(later[0].distance_m)  # no depth, no distance
