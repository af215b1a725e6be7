"""The node as a ROS 2 managed (lifecycle) node, for robots whose launch system brings
their nodes up in order.

``unconfigured`` -> configure: the parameters are read and checked (a bad one fails the
transition, the node stays unconfigured), topics and timers are created -> ``inactive``:
messages that arrive are ignored -> activate: frames go to the engine -> ``active`` ->
deactivate: back to ignoring them (the engine keeps its state) -> cleanup: the engine is
drained, its last decisions published, the topics destroyed -> ``unconfigured`` again.
Shutdown from any state drains too. Only what rclpy.lifecycle has on Humble is used.
"""

from __future__ import annotations

import logging
from typing import Any

from readtheroom.engine.ros2.env import import_rclpy
from readtheroom.engine.ros2.settings import NodeConfig
from readtheroom.errors import ReadTheRoomError

rclpy = import_rclpy()

from rclpy.context import Context  # noqa: E402
from rclpy.lifecycle import LifecycleNode, TransitionCallbackReturn  # noqa: E402
from rclpy.lifecycle.managed_entity import ManagedEntity  # noqa: E402

from readtheroom.engine.ros2.node import EngineFactory, ReadTheRoomNode  # noqa: E402

logger = logging.getLogger(__name__)

SUCCESS = TransitionCallbackReturn.SUCCESS
FAILURE = TransitionCallbackReturn.FAILURE


class ManagedReadTheRoom(ManagedEntity):
    """The transitions of :class:`ReadTheRoomNode` on a lifecycle node.

    ``node`` is the rclpy ``LifecycleNode`` (add it to an executor); ``inner`` the
    configured node, None while unconfigured. ``drained`` collects the decisions that
    cleanup and shutdown published.
    """

    def __init__(
        self,
        engine_factory: EngineFactory,
        config: NodeConfig | None = None,
        *,
        context: Context | None = None,
    ) -> None:
        super().__init__()
        self._factory = engine_factory
        self._config = config or NodeConfig()
        self.inner: ReadTheRoomNode | None = None
        self.last: ReadTheRoomNode | None = None  # the latest configured one, for its stats
        self.drained: list[Any] = []
        self.node = LifecycleNode(self._config.node_name, context=context)
        self.node.add_managed_entity(self)

    def on_configure(self, state: Any) -> TransitionCallbackReturn:
        try:
            self.inner = self.last = ReadTheRoomNode(self._factory, self._config, node=self.node)
        except ReadTheRoomError as err:
            logger.error("configure failed: %s", err)
            return FAILURE
        self.inner.active = False
        return SUCCESS

    def on_activate(self, state: Any) -> TransitionCallbackReturn:
        if self.inner is not None:
            self.inner.active = True
        return SUCCESS

    def on_deactivate(self, state: Any) -> TransitionCallbackReturn:
        if self.inner is not None:
            self.inner.active = False
        return SUCCESS

    def on_cleanup(self, state: Any) -> TransitionCallbackReturn:
        self._finish()
        return SUCCESS

    def on_shutdown(self, state: Any) -> TransitionCallbackReturn:
        self._finish()
        return SUCCESS

    def on_error(self, state: Any) -> TransitionCallbackReturn:
        self._finish()
        return SUCCESS

    def _finish(self) -> None:
        inner, self.inner = self.inner, None
        if inner is not None:
            try:
                self.drained += inner.finish()
            finally:
                inner.release()

    @property
    def decisions(self) -> list[Any]:
        return [] if self.inner is None else self.inner.decisions

    def destroy(self) -> None:
        self._finish()
        self.node.destroy_node()
