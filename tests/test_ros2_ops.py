"""Operability with real rclpy: /diagnostics received by a subscriber, and the lifecycle
variant's transitions (frames ignored until active, drained on cleanup)."""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

import numpy as np
import pytest
from tests.test_ros2_node import ROS_ERROR, ros_isolated, spin_until  # noqa: F401

from readtheroom.records import Action, Decision, Frame, Intent

pytestmark = [
    pytest.mark.ros2,
    pytest.mark.skipif(bool(ROS_ERROR), reason=ROS_ERROR or "ok"),
]

TOPIC = "/test_ops/image"
FPS = 15.0


class BusyEngine:
    """Two Stage II jobs always in flight; one answer and one failed call on frame 3."""

    busy = 2

    def __init__(self, fps: float) -> None:
        self.frames: list[Frame] = []

    def process_frame(self, frame: Frame) -> list[Decision]:
        self.frames.append(frame)
        if len(self.frames) != 3:
            return []
        return [
            Decision(frame.t_s, 1, Action.APPROACH, "waved", "e1", Intent.INTERACT, 0.1, 1.5),
            Decision(frame.t_s, 2, Action.PROBE, "fallback: Stage II failed (x)", "e2"),
        ]

    def annotate(self, frame: Frame) -> np.ndarray:
        return frame.rgb

    def close(self, timeout_s: float = 0.0) -> list[Decision]:
        t_s = self.frames[-1].t_s if self.frames else 0.0
        return [Decision(t_s, 1, Action.LEAVE, "drained", "e3", Intent.NO_INTENT)]


def _image(k: int) -> Any:
    from sensor_msgs.msg import Image

    msg = Image(height=4, width=4, encoding="rgb8", step=12, data=bytes([k % 256]) * 48)
    msg.header.stamp.sec = 1000 + k // 15
    msg.header.stamp.nanosec = round((k % 15) / FPS * 1e9)
    return msg


@pytest.fixture
def ros(ros_isolated: int) -> Iterator[dict[str, Any]]:  # noqa: F811
    """A context, an executor, and a helper node publishing images and listening."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import Image

    from readtheroom.engine.ros2.spin import init_context

    context = init_context(ros_isolated, ["--ros-args", "--disable-external-lib-logs"])
    executor = SingleThreadedExecutor(context=context)
    helper = rclpy.create_node("test_ops_helper", context=context)
    qos = QoSProfile(
        history=HistoryPolicy.KEEP_LAST, depth=50, reliability=ReliabilityPolicy.RELIABLE
    )
    executor.add_node(helper)
    got = {"context": context, "executor": executor, "helper": helper}
    got["pub"] = helper.create_publisher(Image, TOPIC, qos)
    yield got
    executor.shutdown()
    helper.destroy_node()
    context.try_shutdown()


def _config(**kw: Any) -> Any:
    from readtheroom.engine.ros2.node import NodeConfig

    base = dict(
        rgb_topic=TOPIC,
        rgb_compressed=False,
        depth_topic="",
        twist_topic="",
        image_topic="",
        fps=FPS,
        reliable=True,
        queue_depth=50,
        diagnostics_hz=0.0,  # published on request here, so the test is not timed
    )
    return NodeConfig(**{**base, **kw})


def _send(ros: dict[str, Any], node: Any, frames: range) -> None:
    for k in frames:
        before = node.stats.rgb_received
        ros["pub"].publish(_image(k))
        spin_until(ros["executor"], lambda b=before: node.stats.rgb_received > b, f"frame {k}")


def test_diagnostics_reach_a_subscriber(ros: dict[str, Any]) -> None:
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus

    from readtheroom.engine.ros2.node import ReadTheRoomNode

    node = ReadTheRoomNode(BusyEngine, _config(diagnostics_hz=5.0), context=ros["context"])
    got: list[Any] = []
    ros["helper"].create_subscription(DiagnosticArray, "/diagnostics", got.append, 10)
    executor = ros["executor"]
    executor.add_node(node.node)
    try:
        spin_until(executor, lambda: ros["pub"].get_subscription_count() > 0, "discovery")
        _send(ros, node, [k for k in range(8) if k != 5])  # frame 5 never sent
        got.clear()
        spin_until(executor, lambda: bool(got), "a DiagnosticArray (timer at 5 Hz)", 5.0)
    finally:
        executor.remove_node(node.node)
        node.destroy()
    (status,) = got[-1].status
    values = {kv.key: kv.value for kv in status.values}
    assert status.name == "readtheroom: engine"
    assert status.level == DiagnosticStatus.OK, status.message
    assert values["frames_processed"] == "7" and values["frames_dropped"] == "1"
    assert values["queue_depth"] == "2"
    assert (values["vlm_calls"], values["vlm_errors"]) == ("2", "1")
    assert values["vlm_latency_median_s"] == "1.500"
    assert float(values["frame_rate_hz"]) > 0 and values["camera_fps"] == "15.000"


def test_lifecycle_configure_activate_deactivate_cleanup(ros: dict[str, Any]) -> None:
    from lifecycle_msgs.msg import State
    from rclpy.lifecycle import TransitionCallbackReturn

    from readtheroom.engine.ros2.lifecycle import ManagedReadTheRoom

    engines: list[BusyEngine] = []

    def factory(fps: float) -> BusyEngine:
        engines.append(BusyEngine(fps))
        return engines[-1]

    managed = ManagedReadTheRoom(factory, _config(), context=ros["context"])
    executor = ros["executor"]
    executor.add_node(managed.node)
    try:
        assert managed.inner is None  # unconfigured: no topics yet
        assert managed.node.trigger_configure() == TransitionCallbackReturn.SUCCESS
        assert managed.node._state_machine.current_state[0] == State.PRIMARY_STATE_INACTIVE
        inner = managed.inner
        assert inner is not None and inner.parameters["rgb_topic"] == TOPIC
        spin_until(executor, lambda: ros["pub"].get_subscription_count() > 0, "discovery")
        _send(ros, inner, range(0, 2))
        assert inner.stats.frames_processed == 0  # inactive: ignored
        assert managed.node.trigger_activate() == TransitionCallbackReturn.SUCCESS
        _send(ros, inner, range(2, 6))
        assert inner.stats.frames_processed == 4
        assert managed.node.trigger_deactivate() == TransitionCallbackReturn.SUCCESS
        _send(ros, inner, range(6, 8))
        assert inner.stats.frames_processed == 4
        assert managed.node.trigger_cleanup() == TransitionCallbackReturn.SUCCESS
        assert managed.inner is None
        assert [d.why for d in managed.drained] == ["drained"]  # the engine was closed
        assert [len(e.frames) for e in engines] == [4]
        # Configured again (the parameters stay declared), with a fresh engine.
        assert managed.node.trigger_configure() == TransitionCallbackReturn.SUCCESS
        assert managed.inner is not None and len(engines) == 2
    finally:
        executor.remove_node(managed.node)
        managed.destroy()


def test_lifecycle_configure_fails_on_a_bad_parameter(ros_isolated: int) -> None:  # noqa: F811
    from rclpy.lifecycle import TransitionCallbackReturn

    from readtheroom.engine.ros2.lifecycle import ManagedReadTheRoom
    from readtheroom.engine.ros2.spin import init_context

    context = init_context(
        ros_isolated, ["--ros-args", "--disable-external-lib-logs", "-p", "rgb_format:=png"]
    )
    managed = ManagedReadTheRoom(BusyEngine, _config(), context=context)
    try:
        assert managed.node.trigger_configure() == TransitionCallbackReturn.FAILURE
        assert managed.inner is None
    finally:
        managed.destroy()
        context.try_shutdown()
