"""Running the node: a context of its own, the spin loop, signals, the drain.

:func:`run_node` is what ``readtheroom ros2 run`` calls: it spins a
:class:`~readtheroom.engine.ros2.node.ReadTheRoomNode` (or its lifecycle variant) until
Ctrl-C, SIGTERM, a stop event or the context's shutdown, then drains Stage II and
publishes what is left.
"""

from __future__ import annotations

import logging
import signal
import threading
import types
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

from readtheroom.engine.ros2.env import import_rclpy
from readtheroom.engine.ros2.settings import NodeConfig
from readtheroom.errors import ConfigError
from readtheroom.records import Decision

rclpy = import_rclpy()

from rclpy._rclpy_pybind11 import RCLError  # noqa: E402  (after the rclpy check)
from rclpy.context import Context  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402

from readtheroom.engine.ros2.node import EngineFactory, NodeStats, ReadTheRoomNode  # noqa: E402

logger = logging.getLogger(__name__)


@dataclass(frozen=True)
class NodeRun:
    """What :func:`run_node` returns once the node has stopped."""

    stats: NodeStats
    decisions: tuple[Decision, ...]
    parameters: dict[str, Any] = field(default_factory=dict)  # the values it ran with


def init_context(domain_id: int | None = None, ros_args: Sequence[str] | None = None) -> Context:
    """A fresh rclpy context, without rclpy's signal handlers.

    rclpy's default SIGINT handler shuts every context down (on Humble) before our code
    sees the interrupt, and then the decisions still in Stage II could not be published.
    Without it, Ctrl-C is an ordinary KeyboardInterrupt and the node drains first.
    """
    context = Context()
    kwargs: dict[str, Any] = {}
    options = getattr(rclpy.signals, "SignalHandlerOptions", None)
    if options is not None:
        kwargs["signal_handler_options"] = options.NO
    args = None if ros_args is None else ["readtheroom", *ros_args]
    try:
        rclpy.init(args=args, context=context, domain_id=domain_id, **kwargs)
    except RCLError as err:  # a malformed -p / -r / --params-file: rcl's parser says why
        why = str(err).split(", at ")[0]
        raise ConfigError(
            f"{' '.join(ros_args or ())}: {why}; use -p name:=value, -r from:=to, "
            "--params-file FILE"
        ) from err
    return context


class _Interrupts:
    """SIGINT and SIGTERM while spinning: the first asks the loop to stop, a second (while
    Stage II drains) abandons the drain. The first only sets a flag: an exception raised
    inside the executor's own code (between a lock's acquire and its release) could leave
    that lock held, and the executor's shutdown would then wait forever."""

    SIGNALS = (signal.SIGINT, signal.SIGTERM)

    def __init__(self) -> None:
        self.requested = False
        self._previous: dict[int, Any] = {}

    def __call__(self, signum: int, frame: types.FrameType | None) -> None:
        if self.requested:
            raise KeyboardInterrupt
        self.requested = True

    def install(self) -> None:
        for sig in self.SIGNALS:
            self._previous[sig] = signal.signal(sig, self)

    def restore(self) -> None:
        for sig, handler in self._previous.items():
            signal.signal(sig, handler)


def run_node(
    engine_factory: EngineFactory,
    config: NodeConfig | None = None,
    *,
    domain_id: int | None = None,
    ros_args: Sequence[str] | None = None,
    stop: threading.Event | None = None,
    lifecycle: bool = False,
) -> NodeRun:
    """Spin the node until Ctrl-C, SIGTERM, ``stop`` or the context's shutdown; then drain.

    A second Ctrl-C while Stage II drains abandons the drain. ``lifecycle`` runs the
    managed variant (:mod:`readtheroom.engine.ros2.lifecycle`): it waits, unconfigured,
    for the launch system's ``configure`` and ``activate``.
    """
    context = init_context(domain_id, ros_args)
    interrupts = _Interrupts()
    in_main = threading.current_thread() is threading.main_thread()
    if in_main:  # signal handlers can only be set from the main thread
        interrupts.install()
    executor = SingleThreadedExecutor(context=context)
    node: ReadTheRoomNode | None = None
    managed: Any = None
    try:
        if lifecycle:
            from readtheroom.engine.ros2.lifecycle import ManagedReadTheRoom

            managed = ManagedReadTheRoom(engine_factory, config, context=context)
            executor.add_node(managed.node)
        else:
            node = ReadTheRoomNode(engine_factory, config, context=context)
            executor.add_node(node.node)
        while (
            context.ok() and not interrupts.requested and not (stop is not None and stop.is_set())
        ):
            executor.spin_once(timeout_sec=0.1)
        if interrupts.requested:
            logger.info("interrupted: draining the decisions still in Stage II")
    except KeyboardInterrupt:  # two signals before the loop saw the first: drain anyway
        logger.info("interrupted: draining the decisions still in Stage II")
    finally:
        try:
            if node is not None:
                node.finish()
        finally:
            if node is not None:
                executor.remove_node(node.node)
                node.destroy()
            if managed is not None:
                executor.remove_node(managed.node)
                managed.destroy()  # drains a configured node first
                node = managed.last
            executor.shutdown(timeout_sec=5.0)
            context.try_shutdown()
            if in_main:
                interrupts.restore()
    if node is None:
        return NodeRun(NodeStats(), ())
    return NodeRun(node.stats, tuple(node.decisions), dict(node.parameters))
