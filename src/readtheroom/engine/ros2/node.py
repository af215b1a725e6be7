"""The ROS 2 node: camera topics in, the streaming engine, decisions and a monitor image out.

Subscribes to the RGB topic (sensor_msgs/Image or CompressedImage), the depth topic
(sensor_msgs/Image, 32FC1 metres or 16UC1 millimetres) and the velocity commands
(geometry_msgs/Twist); pairs depth with RGB by header stamp; turns each pair into a
:class:`~readtheroom.records.Frame` whose ``t_s`` counts from the first frame's stamp; runs
the engine; publishes every decision as std_msgs/String JSON and the annotated frame as
sensor_msgs/Image rgb8 (only while someone subscribes to it). The typed and ROS4HRI
outputs are :mod:`.typed`'s, the people from a ZED or a ROS4HRI body tracker
(``keypoint_source``) :mod:`.sources`', and the spin loop :mod:`.spin`'s.

Only rclpy API that ROS 2 Humble has too is used (the paper's robot runs Humble):
``rclpy.init(context=, domain_id=)``, ``Node``, ``create_subscription`` /
``create_publisher`` with ``QoSProfile``, ``SingleThreadedExecutor.spin_once``.
The node wraps an rclpy ``Node`` rather than subclassing it, so the module type-checks
with or without the ``ros2`` extra installed.
"""

from __future__ import annotations

import itertools
import logging
import statistics
import time
from collections.abc import Callable
from dataclasses import dataclass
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
from readtheroom.engine.ros2.parameters import NodeParameters
from readtheroom.engine.ros2.settings import NodeConfig  # re-exported
from readtheroom.engine.ros2.sources import attach_keypoint_source
from readtheroom.engine.ros2.typed import typed_outputs
from readtheroom.errors import ReadTheRoomError
from readtheroom.records import Decision, FloatArray, Frame, Twist

rclpy = import_rclpy()

from diagnostic_msgs.msg import DiagnosticArray  # noqa: E402
from geometry_msgs.msg import Twist as TwistMsg  # noqa: E402  (after the rclpy check)
from rclpy.context import Context  # noqa: E402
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
    bodies_received: int = 0  # ROS4HRI tracked-bodies lists
    skeletons_received: int = 0  # ROS4HRI Skeleton2D messages
    frames_processed: int = 0
    frames_refused: int = 0  # stamp not after the previous frame's
    bad_messages: int = 0
    decisions_published: int = 0
    images_published: int = 0
    fps: float | None = None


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
            params = NodeParameters(self.node, engine_factory, base, lambda: self._engine)
            self._keep(NodeParameters.detach, params)
            self.parameters, self.config = params.values, params.config
            self._setup(engine_factory)
        except BaseException:
            self.release()
            raise

    def _keep(self, destroy: Callable[[Any], Any], entity: Any) -> Any:
        self._entities.append((destroy, entity))
        return entity

    # -- what the keypoint sources use (sources.Host) --------------------------------
    def subscribe(self, msg_type: Any, topic: str, callback: Any, qos: Any) -> Any:
        sub = self.node.create_subscription(msg_type, topic, callback, qos)
        return self._keep(self.node.destroy_subscription, sub)

    def unsubscribe(self, subscription: Any) -> None:
        self._drop(subscription)

    @property
    def accepting(self) -> bool:
        """False once finished, and while a lifecycle node is inactive."""
        return self.active and not self._finished

    def count(self, what: str) -> None:
        setattr(self.stats, f"{what}_received", getattr(self.stats, f"{what}_received") + 1)

    def _publisher(self, msg_type: Any, topic: str, qos: Any) -> Any:
        return self._keep(
            self.node.destroy_publisher, self.node.create_publisher(msg_type, topic, qos)
        )

    def _drop(self, entity: Any) -> None:
        """Destroy one publisher or subscription made by ``_keep`` before the end."""
        for destroy, kept in self._entities:
            if kept is entity:
                self._entities.remove((destroy, kept))
                destroy(entity)
                return

    def _timer(self, period_s: float, callback: Any) -> Any:
        return self._keep(self.node.destroy_timer, self.node.create_timer(period_s, callback))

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
        self.subscribe(rgb_type, cfg.rgb_topic, self._on_rgb, qos)
        if cfg.depth_topic:
            self.subscribe(Image, cfg.depth_topic, self._on_depth, qos)
        if cfg.twist_topic:
            self.subscribe(TwistMsg, cfg.twist_topic, self._on_twist, qos)
        decision_qos = QoSProfile(
            history=HistoryPolicy.KEEP_LAST, depth=100, reliability=ReliabilityPolicy.RELIABLE
        )
        self._decision_pub = self._publisher(String, cfg.decision_topic, decision_qos)
        self._image_pub = (
            self._publisher(Image, cfg.image_topic, qos_profile_sensor_data)
            if cfg.image_topic
            else None
        )
        self._typed = typed_outputs(cfg, self._publisher, self._drop)
        self._live_pose = attach_keypoint_source(
            self, cfg, engine_factory, qos, max_dt_s=0.5 / (cfg.fps or FALLBACK_FPS)
        )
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
        if not self.accepting:
            return
        for pair in self._pairer.add_rgb(self.stamp(msg), msg):
            self._process(pair)

    def _on_depth(self, msg: Any) -> None:
        self.stats.depth_received += 1
        if not self.accepting:
            return
        for pair in self._pairer.add_depth(self.stamp(msg), msg):
            self._process(pair)

    def stamp(self, msg: Any) -> float:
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
        if self._live_pose is not None:
            self._live_pose.t0_s = self._clock.t0_s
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
            self._typed.after_frame(self._engine, frame.t_s, self._clock.t0_s or 0.0)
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
        if self._live_pose is not None:
            self._live_pose.max_dt_s = 0.5 / fps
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
        msg = report.diagnostic_array(
            f"{self.node.get_name()}: engine",
            self.node.get_fully_qualified_name(),
            self.node.get_clock().now().to_msg(),
        )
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
