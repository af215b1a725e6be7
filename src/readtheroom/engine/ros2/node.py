"""The ROS 2 node: camera topics in, the streaming engine, decisions and a monitor image out.

Subscribes to the RGB topic (sensor_msgs/Image or CompressedImage), the depth topic
(sensor_msgs/Image, 32FC1 metres or 16UC1 millimetres) and the velocity commands
(geometry_msgs/Twist); pairs depth with RGB by header stamp; turns each pair into a
:class:`~readtheroom.records.Frame` whose ``t_s`` counts from the first frame's stamp; runs
the engine; publishes every decision as std_msgs/String JSON and the annotated frame as
sensor_msgs/Image rgb8 (only while someone subscribes to it).

Only rclpy API that ROS 2 Humble has too is used (the paper's robot runs Humble):
``rclpy.init(context=, domain_id=)``, ``Node``, ``create_subscription`` /
``create_publisher`` with ``QoSProfile``, ``SingleThreadedExecutor.spin_once``.
The node wraps an rclpy ``Node`` rather than subclassing it, so the module type-checks
with or without the ``ros2`` extra installed.
"""

from __future__ import annotations

import itertools
import logging
import signal
import statistics
import threading
import time
import types
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from readtheroom.engine.ros2.convert import (
    FrameClock,
    Paired,
    StampPairer,
    decision_json,
    image_fields,
    make_frame,
    stamp_s,
)
from readtheroom.engine.ros2.env import import_rclpy
from readtheroom.engine.ros2.health import Health
from readtheroom.engine.ros2.parameters import declare
from readtheroom.engine.ros2.settings import (  # NodeConfig: re-exported
    NODE_PARAMS,
    NodeConfig,
    ParamSpec,
    check_choices,
    node_config_from,
    node_values,
    with_defaults,
)
from readtheroom.engine.ros2.typed import TypedOutputs, typed_messages
from readtheroom.engine.ros2.zed_live import LiveZedPose
from readtheroom.errors import ConfigError, ReadTheRoomError
from readtheroom.records import Decision, FloatArray, Frame, Twist

rclpy = import_rclpy()

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue  # noqa: E402
from geometry_msgs.msg import Twist as TwistMsg  # noqa: E402
from rcl_interfaces.msg import SetParametersResult  # noqa: E402  (after the rclpy check)
from rclpy._rclpy_pybind11 import RCLError  # noqa: E402
from rclpy.context import Context  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.qos import (  # noqa: E402
    HistoryPolicy,
    QoSProfile,
    ReliabilityPolicy,
    qos_profile_sensor_data,
)
from sensor_msgs.msg import CompressedImage, Image  # noqa: E402
from std_msgs.msg import String  # noqa: E402

from readtheroom.recordings.decode import (  # noqa: E402
    COMPRESSED_IMAGE,
    IMAGE,
    decode_depth,
    decode_image,
    decode_twist,
)

logger = logging.getLogger(__name__)

FALLBACK_FPS = 15.0  # the paper's robot streams at 15 fps


class StreamingEngine(Protocol):
    """What the node needs from :class:`readtheroom.engine.Engine`.

    An engine may also have ``poll() -> list[Decision]`` (the decisions that became ready
    without a new frame); the node then calls it ``poll_hz`` times a second, so a Stage II
    answer goes out even while the camera is silent, not only with the next frame.
    """

    def process_frame(self, frame: Frame) -> list[Decision]: ...

    def annotate(self, frame: Frame) -> np.ndarray: ...

    def close(self, timeout_s: float = ...) -> list[Decision]: ...


# fps -> engine. The engine sizes its frame ring and clips by the frame rate, which a
# live topic only reveals once a few frames have arrived.
EngineFactory = Callable[[float], StreamingEngine]


@dataclass
class NodeStats:
    """Counters, for logs and tests."""

    rgb_received: int = 0
    depth_received: int = 0
    twist_received: int = 0
    zed_received: int = 0
    frames_processed: int = 0
    frames_refused: int = 0  # stamp not after the previous frame's
    bad_messages: int = 0
    decisions_published: int = 0
    images_published: int = 0
    fps: float | None = None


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


def _message_qos(config: NodeConfig) -> QoSProfile:
    if not config.reliable:
        return qos_profile_sensor_data
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=config.queue_depth,
        reliability=ReliabilityPolicy.RELIABLE,
    )


class ReadTheRoomNode:
    """The engine behind ROS topics. ``node`` is the rclpy node to add to an executor."""

    def __init__(
        self,
        engine_factory: EngineFactory,
        config: NodeConfig | None = None,
        *,
        context: Context | None = None,
        node: Any = None,
    ) -> None:
        """``node``: an rclpy node to work on (a lifecycle node's) instead of a new one."""
        base = config or NodeConfig()
        self._factory = engine_factory
        self._engine: StreamingEngine | None = None
        self._owns_node = node is None
        self.node = rclpy.create_node(base.node_name, context=context) if node is None else node
        self._entities: list[tuple[Callable[[Any], Any], Any]] = []  # (destroyer, entity)
        try:
            self.config = self._read_parameters(engine_factory, base)
            self._setup(engine_factory)
        except BaseException:
            self.release()
            raise

    def _keep(self, destroy: Callable[[Any], Any], entity: Any) -> Any:
        self._entities.append((destroy, entity))
        return entity

    def _subscribe(self, msg_type: Any, topic: str, callback: Any, qos: Any) -> Any:
        sub = self.node.create_subscription(msg_type, topic, callback, qos)
        return self._keep(self.node.destroy_subscription, sub)

    def _publisher(self, msg_type: Any, topic: str, qos: Any) -> Any:
        return self._keep(
            self.node.destroy_publisher, self.node.create_publisher(msg_type, topic, qos)
        )

    def _drop(self, publisher: Any) -> None:
        self._entities = [(d, e) for d, e in self._entities if e is not publisher]
        self.node.destroy_publisher(publisher)

    def _subscribe_zed(self, cfg: NodeConfig, qos: Any) -> LiveZedPose:
        try:
            from zed_msgs.msg import ObjectsStamped
        except ImportError as err:
            raise ConfigError(
                f"zed_topic {cfg.zed_topic}: zed_msgs is not built ({err}); run `make msgs`"
            ) from err
        use_pose = getattr(self._factory, "use_pose", None)
        if use_pose is None:
            raise ConfigError("zed_topic: this engine factory cannot take a live pose source")
        zed = LiveZedPose(max_dt_s=0.5 / (cfg.fps or FALLBACK_FPS))
        use_pose(zed)
        self._subscribe(ObjectsStamped, cfg.zed_topic, self._on_zed, qos)
        return zed

    def _on_zed(self, msg: Any) -> None:
        self.stats.zed_received += 1
        if self._zed is not None and not self._finished and self.active:
            self._zed.add(self._stamp(msg), msg)

    def _timer(self, period_s: float, callback: Any) -> Any:
        return self._keep(self.node.destroy_timer, self.node.create_timer(period_s, callback))

    def _read_parameters(self, factory: EngineFactory, base: NodeConfig) -> NodeConfig:
        """Declare the node's parameters (``base`` gives their defaults) and the engine
        factory's, if it has any; the values, overrides applied, configure both."""
        specs = with_defaults(NODE_PARAMS, node_values(base))
        engine_specs: tuple[ParamSpec, ...] = getattr(factory, "parameters", ())
        self.parameters = declare(self.node, (*specs, *engine_specs))
        check_choices((*specs, *engine_specs), self.parameters)
        config = node_config_from(self.parameters, base)
        configure = getattr(factory, "configure", None)
        if configure is not None:
            configure(self.parameters)
        self._retunable = {s.name for s in (*specs, *engine_specs) if s.reconfigurable}
        self.node.add_on_set_parameters_callback(self._on_set_parameters)
        self._keep(self.node.remove_on_set_parameters_callback, self._on_set_parameters)
        return config

    def _on_set_parameters(self, params: list[Any]) -> SetParametersResult:
        # rclpy has checked types, ranges and read-only already; what is left is whether
        # the new values make a valid config together (near_m < far_m, ...).
        changes = {p.name: p.value for p in params if p.name in self._retunable}
        retune = getattr(self._factory, "retune", None)
        if changes and retune is not None:
            try:
                retune(self._engine, changes)
            except ReadTheRoomError as err:
                return SetParametersResult(successful=False, reason=str(err))
        self.parameters.update({p.name: p.value for p in params})
        return SetParametersResult(successful=True)

    def _setup(self, engine_factory: EngineFactory) -> None:
        self.stats = NodeStats()
        self.decisions: list[Decision] = []
        self._early: list[tuple[Frame, Any]] = []  # frames before the rate is known
        self._clock = FrameClock()
        self._twist: Twist | None = None
        self._finished = False
        self._warned = 0
        cfg = self.config
        self._pairer: StampPairer[Any, Any] = StampPairer(
            use_depth=bool(cfg.depth_topic),
            half_period_s=0.5 / (cfg.fps or FALLBACK_FPS),
            max_wait_s=cfg.max_wait_s,
        )
        self._depth_cache: tuple[Any, FloatArray] | None = None  # (message, decoded)
        self.health = Health()
        self.active = True  # a lifecycle node is inactive until activated: frames ignored
        qos = _message_qos(cfg)
        rgb_type = CompressedImage if cfg.compressed else Image
        self._subscribe(rgb_type, cfg.rgb_topic, self._on_rgb, qos)
        if cfg.depth_topic:
            self._subscribe(Image, cfg.depth_topic, self._on_depth, qos)
        if cfg.twist_topic:
            self._subscribe(TwistMsg, cfg.twist_topic, self._on_twist, qos)
        decision_qos = QoSProfile(
            history=HistoryPolicy.KEEP_LAST, depth=100, reliability=ReliabilityPolicy.RELIABLE
        )
        self._decision_pub = self._publisher(String, cfg.decision_topic, decision_qos)
        self._image_pub = (
            self._publisher(Image, cfg.image_topic, qos_profile_sensor_data)
            if cfg.image_topic
            else None
        )
        self._typed: TypedOutputs | None = None
        if cfg.typed_decision_topic or cfg.call_status_topic or cfg.trigger_topic or cfg.hri_topics:
            types = typed_messages()
            if types is not None:
                self._typed = TypedOutputs(
                    types,
                    lambda t, topic, depth: self._publisher(t, topic, depth),
                    self._drop,
                    decision_topic=cfg.typed_decision_topic,
                    call_status_topic=cfg.call_status_topic,
                    trigger_topic=cfg.trigger_topic,
                    hri=cfg.hri_topics,
                )
        self._zed: LiveZedPose | None = None
        if cfg.zed_topic:
            self._zed = self._subscribe_zed(cfg, qos)
        if cfg.fps is not None:
            self._start_engine(cfg.fps)
        if cfg.poll_hz > 0:
            self._timer(1.0 / cfg.poll_hz, self._on_timer)
        self._diagnostics_pub: Any = None
        if cfg.diagnostics_hz > 0:
            self._diagnostics_pub = self._publisher(DiagnosticArray, "/diagnostics", 10)
            self._timer(1.0 / cfg.diagnostics_hz, self.publish_diagnostics)
        logger.info(
            "listening on %s (%s)%s; decisions on %s",
            self.node.resolve_topic_name(cfg.rgb_topic),
            "CompressedImage" if cfg.compressed else "Image",
            f", depth {cfg.depth_topic}" if cfg.depth_topic else "",
            cfg.decision_topic,
        )

    # -- callbacks ------------------------------------------------------------------
    def _on_rgb(self, msg: Any) -> None:
        self.stats.rgb_received += 1
        if self._finished or not self.active:  # closed, or a lifecycle node not active
            return
        for pair in self._pairer.add_rgb(self._stamp(msg), msg):
            self._process(pair)

    def _on_depth(self, msg: Any) -> None:
        self.stats.depth_received += 1
        if self._finished or not self.active:
            return
        for pair in self._pairer.add_depth(self._stamp(msg), msg):
            self._process(pair)

    def _stamp(self, msg: Any) -> float:
        # A driver that leaves header.stamp at zero gets the arrival time instead, as the
        # bag reader falls back to the log time.
        t_s = stamp_s(msg.header.stamp)
        if t_s == 0.0:
            t_s = self.node.get_clock().now().nanoseconds * 1e-9
        return t_s

    def _on_timer(self) -> None:
        poll = getattr(self._engine, "poll", None)
        if poll is not None and not self._finished:
            self._publish(poll())

    def _on_twist(self, msg: Any) -> None:
        self.stats.twist_received += 1
        self._twist = decode_twist(msg)

    # -- frames ---------------------------------------------------------------------
    def _process(self, pair: Paired[Any, Any]) -> None:
        cfg = self.config
        try:
            rgb = decode_image(
                pair.rgb, COMPRESSED_IMAGE if cfg.compressed else IMAGE, topic=cfg.rgb_topic
            )
            depth = None if pair.depth is None else self._decode_depth(pair.depth)
        except ReadTheRoomError as err:
            self.stats.bad_messages += 1
            self._warn(f"skipped a frame: {err}")
            return
        tick = self._clock.tick(pair.stamp_s)
        if tick is None:
            self.stats.frames_refused += 1
            self._warn(f"{cfg.rgb_topic}: stamp {pair.stamp_s:.3f} is not after the last frame's")
            return
        if self._zed is not None:
            self._zed.t0_s = self._clock.t0_s
        frame = make_frame(tick[0], tick[1], rgb, depth, self._twist)
        header = pair.rgb.header
        if self._engine is None:
            self._early.append((frame, header))
            if len(self._early) >= cfg.fps_probe_frames:
                self._start_engine(self._measured_fps())
            return
        self._run(frame, header)

    def _decode_depth(self, msg: Any) -> FloatArray:
        # A slower depth stream serves several frames with one message: decode it once.
        if self._depth_cache is None or self._depth_cache[0] is not msg:
            self._depth_cache = (msg, decode_depth(msg, IMAGE, topic=self.config.depth_topic))
        return self._depth_cache[1]

    def _run(self, frame: Frame, header: Any) -> None:
        assert self._engine is not None
        self._publish(self._engine.process_frame(frame))
        self.stats.frames_processed += 1
        if self._typed is not None:
            self._typed.publish_triggers(
                getattr(self._engine, "events", None), self._clock.t0_s or 0.0
            )
        people = getattr(self._engine, "latest_people", None)
        if self._typed is not None and people is not None:
            tracks = [p.track_id for p in people.people]
            self._typed.publish_tracked(tracks, frame.t_s, self._clock.t0_s or 0.0)
        self.health.on_frame(time.monotonic(), frame.t_s, self.stats.fps)
        if self._image_pub is not None and self._image_pub.get_subscription_count() > 0:
            msg = Image(**image_fields(np.asarray(self._engine.annotate(frame), dtype=np.uint8)))
            msg.header = header
            self._image_pub.publish(msg)
            self.stats.images_published += 1

    def _measured_fps(self) -> float:
        times = [f.t_s for f, _ in self._early]
        gaps = [b - a for a, b in itertools.pairwise(times) if b > a]
        if not gaps:
            return FALLBACK_FPS
        fps = 1.0 / statistics.median(gaps)
        return fps if 1.0 <= fps <= 240.0 else FALLBACK_FPS

    def _start_engine(self, fps: float) -> None:
        self.stats.fps = fps
        self._pairer.half_period_s = 0.5 / fps
        if self._zed is not None:
            self._zed.max_dt_s = 0.5 / fps
        logger.info("starting the engine at %.1f fps", fps)
        early, self._early = self._early, []  # taken first: a failing factory is not retried
        self._engine = self._factory(fps)
        for frame, header in early:
            self._run(frame, header)

    def _publish(self, decisions: list[Decision]) -> None:
        for decision in decisions:
            self._decision_pub.publish(String(data=decision_json(decision, self._clock.t0_s)))
            self.decisions.append(decision)
            self.health.on_decision(decision)
            if self._typed is not None:
                self._typed.publish_decision(decision, self._clock.t0_s or 0.0)
            self.stats.decisions_published += 1
            logger.info(
                "t=%.2f s person %d: %s (%s)",
                decision.t_s,
                decision.track_id,
                decision.action.value,
                decision.why,
            )

    def publish_diagnostics(self) -> None:
        """One diagnostic_msgs/DiagnosticArray on /diagnostics (health.HealthReport)."""
        if self._diagnostics_pub is None:
            return
        report = self.health.report(
            time.monotonic(),
            fps=self.stats.fps,
            queue_depth=int(getattr(self._engine, "busy", 0)),
            refused=self.stats.frames_refused,
            bad=self.stats.bad_messages,
        )
        status = DiagnosticStatus(
            level=bytes([report.level]),
            name=f"{self.node.get_name()}: engine",
            message=report.message,
            hardware_id=self.node.get_fully_qualified_name(),
            values=[KeyValue(key=k, value=v) for k, v in report.key_values()],
        )
        msg = DiagnosticArray(status=[status])
        msg.header.stamp = self.node.get_clock().now().to_msg()
        self._diagnostics_pub.publish(msg)

    def _warn(self, text: str) -> None:
        # First few, then every 100th: a broken stream must not flood the log.
        self._warned += 1
        if self._warned <= 3 or self._warned % 100 == 0:
            logger.warning("%s (%d so far)", text, self._warned)

    # -- end ------------------------------------------------------------------------
    def finish(self) -> list[Decision]:
        """End of stream: process the frames still waiting, drain Stage II, publish.

        Returns the decisions published by this call. Idempotent.
        """
        if self._finished:
            return []
        self._finished = True
        before = len(self.decisions)
        for pair in self._pairer.flush():
            self._process(pair)
        if self._engine is None and self._early:
            self._start_engine(self._measured_fps())
        if self._engine is not None:
            self._publish(self._engine.close(timeout_s=self.config.close_timeout_s))
        return self.decisions[before:]

    def release(self) -> None:
        """Destroy what this object created on the node (the node too, if it made it)."""
        for destroy, entity in reversed(self._entities):
            destroy(entity)
        self._entities.clear()
        if self._owns_node:
            self.node.destroy_node()

    def destroy(self) -> None:
        self.release()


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
