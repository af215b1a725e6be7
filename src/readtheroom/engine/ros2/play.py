"""Replay a recorded ROS 2 bag onto live topics, for trying the node without ``ros2 bag``.

The pip wheels bring rclpy but not the ``ros2`` command line, so ``readtheroom ros2 play``
does the part of ``ros2 bag play`` the node needs: the camera, depth and velocity topics
(chosen as :mod:`readtheroom.recordings` chooses them), in log-time order, paced by the
log times, header stamps untouched. Messages go out as recorded: the bag's CDR bytes are
deserialised into rclpy's message classes (``rclpy.serialization``, as on Humble).
"""

from __future__ import annotations

import importlib
import logging
import threading
import time
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from readtheroom.engine.ros2.env import import_rclpy
from readtheroom.errors import RecordingError

rclpy = import_rclpy()

from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy  # noqa: E402
from rclpy.serialization import deserialize_message  # noqa: E402

from readtheroom.engine.ros2.spin import init_context  # noqa: E402
from readtheroom.recordings import open_recording  # noqa: E402
from readtheroom.recordings.bag import BagRecording  # noqa: E402

logger = logging.getLogger(__name__)

_NS = 1_000_000_000


@dataclass(frozen=True, slots=True)
class BagMessage:
    """One recorded message: topic, type, log time from the bag's start, CDR bytes."""

    topic: str
    msgtype: str
    t_s: float
    cdr: bytes


class BagSource:
    """A bag's camera, depth and velocity topics (or ``topics``), read in log-time order.

    ``topics`` maps each chosen topic to its message type before anything is read, so
    publishers can exist (and be discovered) before the first message goes out. The bag
    is read by :class:`readtheroom.recordings.bag.BagRecording` (the streams it picks
    are the ones an offline run reads); this only merges the chosen topics' raw bytes.
    """

    def __init__(self, path: str | Path, topics: Sequence[str] | None = None) -> None:
        self.path = Path(path)
        if Path(path).suffix.lower() == ".bag":
            raise RecordingError(
                f"{self.path}: a ROS 1 bag; convert it with `rosbags-convert` before replaying it"
            )
        recording = open_recording(self.path)
        if not isinstance(recording, BagRecording):
            recording.close()
            raise RecordingError(f"{self.path}: not a ROS 2 bag; pass a bag folder to replay")
        self._rec = recording
        try:
            self.topics = self._choose(topics)
        except BaseException:
            recording.close()
            raise

    def _choose(self, topics: Sequence[str] | None) -> dict[str, str]:
        types = self._rec.topic_types
        if topics is None:
            streams = self._rec.streams
            topics = [t for t in (streams.rgb, streams.depth, streams.twist) if t is not None]
        missing = [t for t in topics if t not in types]
        if missing:
            raise RecordingError(f"{self.path}: no topic {missing[0]!r}; topics: {sorted(types)}")
        return {t: types[t] for t in topics}

    def __iter__(self) -> Iterator[BagMessage]:
        start_ns: int | None = None
        for topic, msgtype, log_ns, raw in self._rec.raw_messages(self.topics):
            if start_ns is None:
                start_ns = log_ns
            yield BagMessage(topic, msgtype, (log_ns - start_ns) / _NS, raw)

    def close(self) -> None:
        self._rec.close()

    def __enter__(self) -> BagSource:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def message_class(msgtype: str) -> Any:
    """``sensor_msgs/msg/Image`` -> rclpy's ``sensor_msgs.msg.Image`` class."""
    package, _, name = msgtype.split("/")
    try:
        return getattr(importlib.import_module(f"{package}.msg"), name)
    except (ImportError, AttributeError) as err:
        raise RecordingError(
            f"{msgtype}: no Python message type installed for it; "
            "install the package's ROS 2 wheel or source a workspace that builds it"
        ) from err


class BagPlayer:
    """One publisher per recorded topic on an rclpy node.

    RELIABLE with a deep queue, so a replay faster than real time loses nothing; a
    best-effort subscriber (the node's default) still matches it.
    """

    def __init__(self, node: Any, topics: dict[str, str], *, queue_depth: int = 100) -> None:
        self.node = node
        self.counts: dict[str, int] = {}
        qos = QoSProfile(
            history=HistoryPolicy.KEEP_LAST,
            depth=queue_depth,
            reliability=ReliabilityPolicy.RELIABLE,
        )
        self._pubs: dict[str, tuple[Any, Any]] = {}
        for topic, msgtype in topics.items():
            cls = message_class(msgtype)
            self._pubs[topic] = (cls, node.create_publisher(cls, topic, qos))

    def publish(self, message: BagMessage) -> None:
        cls, pub = self._pubs[message.topic]
        pub.publish(deserialize_message(message.cdr, cls))
        self.counts[message.topic] = self.counts.get(message.topic, 0) + 1

    def matched(self) -> bool:
        """Whether every topic has at least one subscriber."""
        return all(pub.get_subscription_count() > 0 for _, pub in self._pubs.values())


def play_bag(
    path: str | Path,
    *,
    rate: float = 1.0,
    topics: Sequence[str] | None = None,
    domain_id: int | None = None,
    ros_args: Sequence[str] | None = None,
    wait_s: float = 5.0,
    stop: threading.Event | None = None,
) -> dict[str, int]:
    """Publish the bag's messages at ``rate`` x real time (``rate<=0``: as fast as possible).

    Waits up to ``wait_s`` for a subscriber on every topic first, so a node started just
    before does not miss the start. Returns the message count per topic.
    """
    with BagSource(path, topics) as source:
        context = init_context(domain_id, ros_args)
        node = rclpy.create_node("readtheroom_play", context=context)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)
        player = BagPlayer(node, source.topics)
        try:
            deadline = time.monotonic() + wait_s
            while not player.matched() and time.monotonic() < deadline:
                executor.spin_once(timeout_sec=0.05)
            if not player.matched():
                logger.warning("no subscriber on every topic after %.1f s; playing anyway", wait_s)
            wall0: float | None = None
            for message in source:
                if stop is not None and stop.is_set():
                    break
                if wall0 is None:
                    wall0 = time.perf_counter()
                if rate > 0:
                    delay = wall0 + message.t_s / rate - time.perf_counter()
                    if delay > 0:
                        time.sleep(delay)
                player.publish(message)
            executor.spin_once(timeout_sec=0.5)  # let the last reliable samples go out
        except KeyboardInterrupt:
            logger.info("interrupted after %d messages", sum(player.counts.values()))
        finally:
            executor.remove_node(node)
            node.destroy_node()
            executor.shutdown()
            context.try_shutdown()
    return dict(player.counts)
