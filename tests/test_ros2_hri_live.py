"""ROS4HRI bodies as the node's keypoint source, with real rclpy: a simulated recording's
keypoints published as ``/humans/bodies/tracked`` and ``/humans/bodies/<id>/skeleton2d``
(hri_msgs, built by ``make msgs``) while its bag replays give the decisions of the
offline engine reading the same keypoints from a file."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pytest
from tests.test_ros2_node import (  # noqa: F401  (the fixtures)
    ROS_ERROR,
    missing_messages,
    replay_into_node,
    ros_isolated,
    sim_episode,
)

from readtheroom.records import COCO17, Decision

MSGS_ERROR = missing_messages("hri_msgs/IdsList", "hri_msgs/Skeleton2D")
if not MSGS_ERROR:
    from hri_msgs.msg import IdsList, NormalizedPointOfInterest2D, Skeleton2D

pytestmark = [
    pytest.mark.ros2,
    pytest.mark.skipif(bool(ROS_ERROR or MSGS_ERROR), reason=ROS_ERROR or MSGS_ERROR or "ok"),
]

# hri_msgs/Skeleton2D point of each COCO-17 keypoint, by the message's own constants.
TO_SKELETON = [getattr(Skeleton2D, name.upper()) for name in COCO17] if not MSGS_ERROR else []


def as_sent(table: pd.DataFrame, width_px: int, height_px: int) -> pd.DataFrame:
    """The keypoints as a Skeleton2D carries them: normalised to float32 and back to
    pixels, no box (the one around the seen keypoints), no distance (depth fills it);
    a person with no keypoint seen is no body."""
    from readtheroom.perception.coco import bbox_from_keypoints

    out = table.copy()
    size = np.array([width_px, height_px], np.float64)
    keep = []
    for i in range(len(out)):
        xy = np.full((17, 2), np.nan, np.float32)
        conf = np.zeros(17, np.float32)
        for k, name in enumerate(COCO17):
            c = np.float32(out.at[i, f"{name}_conf"])
            p = np.array([out.at[i, f"{name}_x"], out.at[i, f"{name}_y"]], np.float64)
            if c > 0 and np.isfinite(p).all():
                xy[k] = (p / size).astype(np.float32).astype(np.float64) * size
                conf[k] = min(c, np.float32(1.0))
        for k, name in enumerate(COCO17):
            out.at[i, f"{name}_x"], out.at[i, f"{name}_y"] = xy[k]
            out.at[i, f"{name}_conf"] = conf[k]
        box = bbox_from_keypoints(xy, conf)
        keep.append(box is not None)
        if box is not None:
            out.loc[i, ["bbox_x1", "bbox_y1", "bbox_x2", "bbox_y2"]] = box
    out["distance_m"] = np.float32(np.nan)
    return out[keep].reset_index(drop=True)


class BodyTracker:
    """Publishes, before each camera frame, the frame's bodies on /humans/bodies/tracked
    (ids ``b<track>``) and each body's skeleton2d, stamped with the image's stamp, and
    waits until the node has them: the node subscribes to a body's topic when the list
    names it, so its skeleton goes out once that subscription is matched."""

    def __init__(self, table: pd.DataFrame, rgb_topic: str, size_px: tuple[int, int]) -> None:
        self.by_frame = {int(k): rows for k, rows in table.groupby("frame")}
        self.rgb_topic = rgb_topic
        self.size_px = size_px  # the camera image's (width, height)
        self.frames = 0

    def attach(self, player_node: Any, node: Any) -> None:
        self.player_node, self.node = player_node, node
        self.tracked = player_node.create_publisher(IdsList, "/humans/bodies/tracked", 100)
        self.skeletons: dict[str, Any] = {}

    def matched(self) -> bool:
        return bool(self.tracked.get_subscription_count())

    def _skeleton(self, row: Any, header: Any) -> Any:
        width_px, height_px = self.size_px
        points = [NormalizedPointOfInterest2D(x=0.0, y=0.0, c=0.0) for _ in range(18)]
        for name, j in zip(COCO17, TO_SKELETON, strict=True):
            c = float(getattr(row, f"{name}_conf"))
            x, y = float(getattr(row, f"{name}_x")), float(getattr(row, f"{name}_y"))
            if c > 0 and np.isfinite([x, y]).all():
                points[j] = NormalizedPointOfInterest2D(x=x / width_px, y=y / height_px, c=c)
        return Skeleton2D(header=header, skeleton=points)

    def before(self, message: Any, spin: Any) -> None:
        if message.topic != self.rgb_topic:
            return
        from rclpy.serialization import deserialize_message

        from readtheroom.engine.ros2.play import message_class

        header = deserialize_message(message.cdr, message_class(message.msgtype)).header
        rows = self.by_frame.get(self.frames, pd.DataFrame(columns=["track_id"]))
        self.frames += 1
        ids = [f"b{int(t)}" for t in rows["track_id"]]
        stats = self.node.stats
        lists = stats.bodies_received
        self.tracked.publish(IdsList(header=header, ids=ids))
        spin(lambda: stats.bodies_received > lists, "the tracked bodies")
        for body_id, row in zip(ids, rows.itertuples(), strict=True):
            if body_id not in self.skeletons:
                topic = f"/humans/bodies/{body_id}/skeleton2d"
                self.skeletons[body_id] = self.player_node.create_publisher(Skeleton2D, topic, 100)
            pub = self.skeletons[body_id]
            # The node subscribes when the list names the body; a sample sent before
            # that match is lost, so wait for it, and send again if a stale match (the
            # body's previous subscription) let one go astray.
            spin(lambda p=pub: p.get_subscription_count() > 0, f"{body_id}'s subscription")
            msg = self._skeleton(row, header)
            want = stats.skeletons_received + 1
            for attempt in range(10):
                pub.publish(msg)
                try:
                    spin(lambda n=want: stats.skeletons_received >= n, body_id, timeout_s=1.0)
                    break
                except AssertionError:
                    if attempt == 9:
                        raise


def test_ros4hri_skeletons_give_the_offline_decisions_on_the_same_keypoints(
    tmp_path: Path,
    ros_isolated: int,  # noqa: F811
    sim_episode: tuple[Path, Path],  # noqa: F811
    sim_model: Path,
) -> None:
    from readtheroom.engine import Engine, EngineConfig
    from readtheroom.engine.ros2.tuning import EngineFromParameters
    from readtheroom.formats import read_keypoints, write_keypoints
    from readtheroom.recordings import open_recording

    bag, keypoints = sim_episode
    with open_recording(bag) as rec:
        fps = rec.fps
        frames = list(rec.frames())
    sent = as_sent(read_keypoints(keypoints), frames[0].width_px, frames[0].height_px)
    write_keypoints(tmp_path / "sent.parquet", sent)

    offline_config = EngineConfig(
        model_path=sim_model,
        keypoints_path=tmp_path / "sent.parquet",
        vlm="heuristic",
        clip_dir=tmp_path / "offline",
        recording="ros2",
        history=1000,
    )
    engine = Engine(offline_config, fps)
    offline = [d for frame in frames for d in engine.process_frame(frame)]
    offline += engine.close()
    assert any(d.event_id for d in offline), "the episode should reach Stage II"

    with open_recording(bag) as rec:
        rgb_topic = rec.streams.rgb
    factory = EngineFromParameters(
        {"detector": str(sim_model), "vlm": "heuristic", "out": str(tmp_path / "node")}
    )
    tracker = BodyTracker(sent, rgb_topic, (frames[0].width_px, frames[0].height_px))
    got = replay_into_node(
        bag, ros_isolated, factory, feeder=tracker, fps=fps, keypoint_source="hri",
        image_topic="",
    )  # fmt: skip
    node = got["node"]
    assert node.stats.skeletons_received >= len(sent)
    assert node.stats.bodies_received == len(frames)

    def comparable(d: Decision) -> tuple[Any, ...]:
        row = {k: v for k, v in d.to_dict().items() if k != "latency_s"}  # wall time
        return (d.t_s, d.track_id, d.event_id or "", sorted(row.items()))

    # sorted: when a Stage II answer lands (which frame returns it) is wall-clock timing
    assert sorted(map(comparable, node.decisions)) == sorted(map(comparable, offline))
