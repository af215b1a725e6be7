"""Where the node's people come from when not from pose on the images (rclpy side).

``keypoint_source`` (docs/ros2.md) picks one: ``zed``, the ZED wrapper's
``zed_msgs/ObjectsStamped`` on ``zed_topic`` (:class:`~.zed_live.LiveZedPose`), or
``hri``, a ROS4HRI body tracker (:class:`~.hri_bodies.LiveHriBodies`): the node follows
``/humans/bodies/tracked`` and subscribes to ``/humans/bodies/<id>/skeleton2d`` for each
body listed, dropping the subscription when the body leaves the list. Either way the
engine factory is handed the live source as its pose backend (``use_pose``).
"""

from __future__ import annotations

import logging
from functools import partial
from typing import Any, Protocol

from readtheroom.engine.ros2.hri_bodies import LiveHriBodies
from readtheroom.engine.ros2.settings import HRI_BODIES_NS, NodeConfig
from readtheroom.engine.ros2.zed_live import LiveZedPose
from readtheroom.errors import ConfigError

logger = logging.getLogger(__name__)

LivePose = LiveZedPose | LiveHriBodies


class Host(Protocol):
    """What a keypoint source needs from the node."""

    @property
    def accepting(self) -> bool: ...  # closed or an inactive lifecycle node: ignore input

    def subscribe(self, msg_type: Any, topic: str, callback: Any, qos: Any) -> Any: ...

    def unsubscribe(self, subscription: Any) -> None: ...

    def stamp(self, msg: Any) -> float: ...

    def count(self, what: str) -> None: ...  # NodeStats.<what>_received += 1


def attach_keypoint_source(
    host: Host, config: NodeConfig, factory: Any, qos: Any, max_dt_s: float
) -> LivePose | None:
    """Subscribe to the configured source and give it to the engine factory; None for
    ``pose`` (the engine runs its own pose backend)."""
    source = config.keypoints
    if source == "pose":
        return None
    use_pose = getattr(factory, "use_pose", None)
    if use_pose is None:
        raise ConfigError(f"keypoint_source {source}: this engine factory takes no live source")
    live: LivePose
    if source == "zed":
        live = _zed(host, config, qos, max_dt_s)
    elif source == "hri":
        live = LiveHriBodies(max_dt_s=max_dt_s)
        HriBodies(host, live, qos)
    else:
        raise ConfigError(f"keypoint_source {source!r}: choose auto, pose, zed or hri")
    use_pose(live)
    return live


def _zed(host: Host, config: NodeConfig, qos: Any, max_dt_s: float) -> LiveZedPose:
    if not config.zed_topic:
        raise ConfigError("keypoint_source zed: set zed_topic (the ZED's ObjectsStamped topic)")
    try:
        from zed_msgs.msg import ObjectsStamped
    except ImportError as err:
        raise ConfigError(
            f"zed_topic {config.zed_topic}: zed_msgs is not built ({err}); run `make msgs`"
        ) from err
    zed = LiveZedPose(max_dt_s=max_dt_s)

    def on_objects(msg: Any) -> None:
        host.count("zed")
        if host.accepting:
            zed.add(host.stamp(msg), msg)

    host.subscribe(ObjectsStamped, config.zed_topic, on_objects, qos)
    return zed


class HriBodies:
    """The subscriptions that feed a :class:`LiveHriBodies`: the tracked-bodies list and
    one skeleton2d topic per body in it."""

    def __init__(
        self, host: Host, bodies: LiveHriBodies, qos: Any, namespace: str = HRI_BODIES_NS
    ) -> None:
        try:
            from hri_msgs.msg import IdsList, Skeleton2D
        except ImportError as err:
            raise ConfigError(
                f"keypoint_source hri: hri_msgs is not built ({err}); run `make msgs`"
            ) from err
        from rclpy.exceptions import InvalidTopicNameException

        self._invalid_name = InvalidTopicNameException
        self._skeleton_type = Skeleton2D
        self.host, self.bodies, self._qos, self._ns = host, bodies, qos, namespace
        self.subscriptions: dict[str, Any] = {}  # body id -> subscription (None: bad id)
        host.subscribe(IdsList, f"{namespace}/tracked", self._on_tracked, qos)

    def _on_tracked(self, msg: Any) -> None:
        host = self.host
        host.count("bodies")
        ids = set(msg.ids)
        for body_id in sorted(ids - set(self.subscriptions)):
            topic = f"{self._ns}/{body_id}/skeleton2d"
            try:
                self.subscriptions[body_id] = host.subscribe(
                    self._skeleton_type, topic, partial(self._on_skeleton, body_id), self._qos
                )
            except self._invalid_name:
                logger.warning("ROS4HRI body id %r makes no valid topic name; ignored", body_id)
                self.subscriptions[body_id] = None
        for body_id in sorted(set(self.subscriptions) - ids):
            subscription = self.subscriptions.pop(body_id)
            if subscription is not None:
                host.unsubscribe(subscription)

    def _on_skeleton(self, body_id: str, msg: Any) -> None:
        self.host.count("skeletons")
        if self.host.accepting:
            self.bodies.add(body_id, self.host.stamp(msg), msg)
