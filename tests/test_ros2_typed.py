"""The typed topics, with real rclpy and the message packages built from msgs/
(``make msgs``): readtheroom_msgs/Decision and CallStatus, the ROS4HRI engagement and
tracked-persons topics, and ZED skeletons consumed live (the offline ``zed`` backend's
decisions)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest
from tests.test_ros2_node import (  # noqa: F401  (ros_isolated: the fixture)
    ROS_ERROR,
    missing_messages,
    replay_into_node,
    ros_isolated,
    spin_until,
)

from readtheroom.records import (
    Action,
    Decision,
    Frame,
    FramePeople,
    Intent,
    PersonObservation,
    PreambleEvent,
    TriggerKind,
)

MSGS_ERROR = missing_messages(
    "hri_msgs/EngagementLevel", "readtheroom_msgs/Decision", "zed_msgs/ObjectsStamped"
)

pytestmark = [
    pytest.mark.ros2,
    pytest.mark.skipif(bool(ROS_ERROR or MSGS_ERROR), reason=ROS_ERROR or MSGS_ERROR or "ok"),
]

FPS = 15.0
TOPIC = "/test_typed/image"


def _person(track_id: int) -> PersonObservation:
    return PersonObservation(track_id, (0, 0, 2, 2), np.zeros((17, 2)), np.ones(17), 2.0)


class PeopleEngine:
    """Tracks 1 and 2 in view; Approach for 1 (a Stage II answer) on frame 2, a failed
    call for 2 on frame 3 (Probe), Leave for 1 when drained."""

    def __init__(self, fps: float) -> None:
        self.n = 0
        self.latest_people: FramePeople | None = None
        self.events: list[PreambleEvent] = []  # the Engine's record of Stage I events

    def process_frame(self, frame: Frame) -> list[Decision]:
        self.n += 1
        self.latest_people = FramePeople(frame.index, frame.t_s, people=(_person(1), _person(2)))
        if self.n == 2:
            self.events.append(
                PreambleEvent(
                    "e1", 1, TriggerKind.GAZE, frame.t_s - 2.0, frame.t_s, frame.t_s, 0.9, 1.1
                )
            )
            return [
                Decision(frame.t_s, 1, Action.APPROACH, "waved", "e1", Intent.INTERACT, 0.2, 1.5)
            ]
        if self.n == 3:
            return [
                Decision(frame.t_s, 2, Action.PROBE, "fallback: Stage II failed (timeout)", "e2")
            ]
        return []

    def annotate(self, frame: Frame) -> np.ndarray:
        return frame.rgb

    def close(self, timeout_s: float = 0.0) -> list[Decision]:
        return [Decision(1.0, 1, Action.LEAVE, "turned away", "e3", Intent.NO_INTENT, 0.0, 2.0)]


def test_typed_decisions_and_ros4hri_engagement_reach_a_subscriber(
    tmp_path: Path,
    ros_isolated: int,  # noqa: F811
) -> None:
    from hri_msgs.msg import EngagementLevel, IdsList
    from readtheroom_msgs.msg import CallStatus, Trigger
    from readtheroom_msgs.msg import Decision as DecisionMsg
    from tests.test_ros2_node import make_bag

    bag = make_bag(tmp_path / "bag", "png")
    got: dict[str, list[Any]] = {}

    def listen(listener: Any) -> None:
        for key, msg_type, topic in (
            ("decisions", DecisionMsg, "/readtheroom/decisions"),
            ("status", CallStatus, "/readtheroom/call_status"),
            ("triggers", Trigger, "/readtheroom/triggers"),
            ("p1", EngagementLevel, "/humans/persons/p1/engagement_status"),
            ("p2", EngagementLevel, "/humans/persons/p2/engagement_status"),
            ("tracked", IdsList, "/humans/persons/tracked"),
        ):
            got[key] = []
            listener.create_subscription(msg_type, topic, got[key].append, 100)

    replay = replay_into_node(
        bag, ros_isolated, PeopleEngine, depth_topic="", image_topic="", fps=FPS,
        listen=listen, wait_for=lambda: len(got["status"]) >= 3 and len(got["decisions"]) >= 3
        and bool(got["p1"]) and got["p1"][-1].level == EngagementLevel.DISENGAGED
        and bool(got["triggers"]),
    )  # fmt: skip
    t0_s = replay["t0_s"]
    decisions = got["decisions"]
    assert [(d.track_id, d.action) for d in decisions] == [
        (1, DecisionMsg.APPROACH),
        (2, DecisionMsg.PROBE),
        (1, DecisionMsg.LEAVE),
    ]
    approach = decisions[0]
    assert approach.intent == DecisionMsg.INTENT_INTERACT and approach.event_id == "e1"
    assert approach.justification == "waved" and approach.uncertainty == pytest.approx(0.2)
    stamp = approach.header.stamp.sec + approach.header.stamp.nanosec * 1e-9
    assert stamp == pytest.approx(t0_s + 1 / FPS, abs=1e-6)  # the decision time, ROS clock
    assert np.isnan(decisions[1].uncertainty) and decisions[1].intent == DecisionMsg.INTENT_NONE
    assert [s.status for s in got["status"]] == [
        CallStatus.ANSWERED,
        CallStatus.FAILED,
        CallStatus.ANSWERED,
    ]
    assert got["status"][1].error.startswith("fallback: Stage II failed")
    (trigger,) = got["triggers"]  # sent once, though the engine keeps it
    assert (trigger.event_id, trigger.track_id, trigger.kind) == ("e1", 1, Trigger.KIND_GAZE)
    assert trigger.score == pytest.approx(0.9) and trigger.distance_m == pytest.approx(1.1)
    end = trigger.window_end.sec + trigger.window_end.nanosec * 1e-9
    assert end == pytest.approx(stamp, abs=1e-6)  # the window ends at the decision's frame

    # Approach -> ENGAGING, Leave -> DISENGAGED, Probe -> UNKNOWN (docs/ros2.md), sent on
    # each decision and again with every frame (the first ones may precede discovery).
    def changes(key: str) -> list[int]:
        levels = [m.level for m in got[key]]
        return [lv for i, lv in enumerate(levels) if i == 0 or levels[i - 1] != lv]

    unknown = EngagementLevel.UNKNOWN
    assert [lv for lv in changes("p1") if lv != unknown] == [
        EngagementLevel.ENGAGING,
        EngagementLevel.DISENGAGED,
    ]
    assert changes("p2") == [unknown] and len(got["p2"]) > 10
    assert got["tracked"] and all(list(m.ids) == ["p1", "p2"] for m in got["tracked"])


ZED_TOPIC = "/zed/zed_node/body_trk/skeletons"
ZED_FRAMES = 90  # 6 s at 15 fps: an approach to 0.8 m, then the proxemic clip's padding
ZW, ZH = 320, 240


def _zed_message(store: Any, header: Any, z_m: float) -> Any:
    """One person (ZED id 7) at ``z_m`` straight ahead, BODY_18 skeleton in the image."""
    from tests.test_perception_backends import _coco_person, _zed_skeleton

    types = store.types
    kp2f, kp2i, kp3 = (
        types[f"zed_msgs/msg/{n}"] for n in ("Keypoint2Df", "Keypoint2Di", "Keypoint3D")
    )
    skel = _zed_skeleton("BODY_18", _coco_person(160, 30, scale=0.5), 18)
    pts = np.full((70, 2), -1.0, np.float32)
    pts[:18] = skel
    lo, hi = skel[skel[:, 0] >= 0].min(axis=0), skel.max(axis=0)
    corners = [(lo[0], lo[1]), (hi[0], lo[1]), (hi[0], hi[1]), (lo[0], hi[1])]
    conf = np.full(70, np.nan, np.float32)
    conf[:18] = 90.0
    box3 = types["zed_msgs/msg/BoundingBox3D"](corners=[kp3(kp=np.zeros(3, np.float32))] * 8)
    obj = types["zed_msgs/msg/Object"](
        label="Person", label_id=7, sublabel="", confidence=90.0,
        position=np.array([0.0, 0.0, z_m], np.float32),
        position_covariance=np.zeros(6, np.float32), velocity=np.zeros(3, np.float32),
        tracking_available=True, tracking_state=1, action_state=0,
        bounding_box_2d=types["zed_msgs/msg/BoundingBox2Di"](
            corners=[kp2i(kp=np.array(c, np.uint32)) for c in corners]
        ),
        bounding_box_3d=box3, dimensions_3d=np.zeros(3, np.float32),
        skeleton_available=True, body_format=0,
        head_bounding_box_2d=types["zed_msgs/msg/BoundingBox2Df"](
            corners=[kp2f(kp=np.zeros(2, np.float32))] * 4
        ),
        head_bounding_box_3d=box3, head_position=np.zeros(3, np.float32),
        skeleton_2d=types["zed_msgs/msg/Skeleton2D"](keypoints=[kp2f(kp=p) for p in pts]),
        skeleton_3d=types["zed_msgs/msg/Skeleton3D"](
            keypoints=[kp3(kp=np.zeros(3, np.float32))] * 70
        ),
        skeleton_keypoint_confidence=conf,
    )  # fmt: skip
    return types["zed_msgs/msg/ObjectsStamped"](header=header, objects=[obj])


def make_zed_bag(path: Path) -> Path:
    """RGB and the ZED's skeletons at 15 fps (each skeleton logged just before its image,
    so a lockstep replay hands it over first); the person walks from 3 m to 0.8 m."""
    from readtheroom.recordings.typestore import ZED_OBJECTS, default_typestore
    from readtheroom.recordings.writer import BagWriter

    store = default_typestore()
    rng = np.random.default_rng(3)
    with BagWriter(path, rgb_encoding="jpeg") as bag:
        for k in range(ZED_FRAMES):
            t = k / FPS
            z_m = max(0.8, 3.0 - 0.05 * k)
            bag.write_message(ZED_TOPIC, ZED_OBJECTS, t, _zed_message(store, bag.header(t), z_m))
            bag.write_frame(t, rng.integers(0, 256, (ZH, ZW, 3), dtype=np.uint8), None)
    return path


def test_zed_skeletons_live_give_the_offline_zed_backends_decisions(
    tmp_path: Path,
    ros_isolated: int,  # noqa: F811
) -> None:
    """ObjectsStamped replayed over DDS into the node (zed_topic, typed zed_msgs), the
    real engine behind it: the decisions of the same engine reading the bag offline with
    the ``zed`` pose backend."""
    from readtheroom.engine import Engine, EngineConfig
    from readtheroom.engine.ros2.tuning import EngineFromParameters
    from readtheroom.recordings import open_recording

    bag = make_zed_bag(tmp_path / "bag")
    offline_config = EngineConfig(
        model_path=Path("geometric"),
        vlm="heuristic",
        pose="zed",
        pose_options={"recording": str(bag)},
        clip_dir=tmp_path / "offline",
        recording="ros2",
        history=1000,
    )
    with open_recording(bag) as rec:
        engine = Engine(offline_config, rec.fps)
        offline = [d for frame in rec.frames() for d in engine.process_frame(frame)]
        offline += engine.close()
    assert any(d.event_id for d in offline), "the approach should reach Stage II"

    factory = EngineFromParameters(
        {"detector": "geometric", "vlm": "heuristic", "out": str(tmp_path / "node")}
    )
    got = replay_into_node(
        bag, ros_isolated, factory, extra_topics=(ZED_TOPIC,), depth_topic="",
        twist_topic="", image_topic="", fps=FPS, zed_topic=ZED_TOPIC,
    )  # fmt: skip
    node = got["node"]
    assert node.stats.zed_received == ZED_FRAMES

    def comparable(d: Decision) -> tuple[Any, ...]:
        row = {k: v for k, v in d.to_dict().items() if k != "latency_s"}  # wall time
        return (d.t_s, d.track_id, d.event_id or "", sorted(row.items()))

    # sorted: when a Stage II answer lands (which frame returns it) is wall-clock timing
    assert sorted(map(comparable, node.decisions)) == sorted(map(comparable, offline))
