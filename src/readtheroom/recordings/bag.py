"""ROS 2 (sqlite3, MCAP) and ROS 1 bags through rosbags' AnyReader, streamed.

Memory stays bounded whatever the bag's length: messages come from AnyReader's generator
in log-time order; the reader keeps only the RGB messages still waiting for their depth
(one frame period of look-ahead), the latest depth and twist, the audio received since the
previous frame, and the few frames being decoded on the thread pool. How frames are paired
with depth, twist and audio: see :mod:`readtheroom.recordings.sync`.
"""

from __future__ import annotations

import itertools
import logging
import statistics
from collections import deque
from collections.abc import Iterable, Iterator
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

import yaml
from rosbags.highlevel import AnyReader
from rosbags.interfaces import Connection

from readtheroom.errors import RecordingError
from readtheroom.records import Frame

from .decode import decode_depth, decode_image, stamp_ns
from .reader import Recording, RecordingInfo, TopicSummary
from .sync import MAX_DEPTH_AGE_S, Pending, Sync
from .topics import select_streams, stream_roles
from .typestore import (
    ZED_OBJECTS,
    default_typestore,
    deserialize_zed_objects,
    pipeline_typestore,
)

log = logging.getLogger(__name__)

DECODE_THREADS = 2
PREFETCH = 4  # decoded frames in flight ahead of the consumer
_FPS_PROBE = 31  # RGB messages read at open to estimate the frame rate
_NS = 1_000_000_000


def _resolve(path: Path) -> tuple[Path, str]:
    """The path to hand to AnyReader, and a kind label."""
    if path.is_dir():
        if not (path / "metadata.yaml").is_file():
            inside = sorted(p.name for p in path.iterdir() if p.suffix in (".db3", ".mcap"))
            hint = (
                f"pass the storage file directly (e.g. {path / inside[0]}) or restore metadata.yaml"
                if inside
                else "point at a ROS 2 bag folder, a .db3/.mcap/.bag file or a video"
            )
            raise RecordingError(
                f"{path}: folder has no metadata.yaml, so it is not a ROS 2 bag; {hint}"
            )
        try:
            meta = yaml.safe_load((path / "metadata.yaml").read_text())
            storage = str(meta["rosbag2_bagfile_information"]["storage_identifier"])
        except Exception as err:
            if isinstance(err, yaml.MarkedYAMLError) and err.problem_mark is not None:
                mark = err.problem_mark
                why = (
                    f"invalid YAML at line {mark.line + 1}, column {mark.column + 1}: {err.problem}"
                )
            elif isinstance(err, yaml.YAMLError):
                why = "invalid YAML"
            else:  # parsed, but not a rosbag2 metadata file
                why = "no rosbag2_bagfile_information.storage_identifier"
            raise RecordingError(
                f"{path / 'metadata.yaml'}: unreadable bag metadata ({' '.join(why.split())}); "
                "restore it from the robot or pass the .db3/.mcap file directly"
            ) from err
        return path, f"rosbag2-{storage}"
    suffix = path.suffix.lower()
    if suffix == ".bag":
        return path, "rosbag1"
    # A storage file inside a bag folder: read the folder (split files, compression).
    meta = path.parent / "metadata.yaml"
    if meta.is_file() and path.name in meta.read_text():
        return _resolve(path.parent)
    return path, f"rosbag2-{'sqlite3' if suffix == '.db3' else 'mcap'}"


_REPAIR = {
    "rosbag1": "`rosbag reindex`",
    "rosbag2-mcap": "`mcap recover`",
    "rosbag2-sqlite3": "`sqlite3 <file>.db3 .recover`",
}


def _fail(path: Path, err: Exception, doing: str, kind: str = "") -> RecordingError:
    text = " ".join(str(err).split()) or type(err).__name__
    repair = _REPAIR.get(kind, "`ros2 bag reindex`")
    return RecordingError(
        f"{path}: cannot {doing} ({text}); the bag is truncated or corrupt: "
        f"re-copy it from the robot, or try to repair it with {repair}"
    )


def describe_bag(path: Path) -> RecordingInfo:
    """Topics, types, counts and rates of any bag, with or without a camera (what
    ``ros2 bag info`` lists), and the topic each stream would come from. Nothing is
    deserialized, so it works on bags the pipeline cannot run on (TF and /humans only)."""
    src, kind = _resolve(path)
    try:
        with AnyReader([src], default_typestore=pipeline_typestore()) as r:
            topics = {name: info.msgtype or "?" for name, info in r.topics.items()}
            counts = {name: 0 for name in topics}
            span_ns: dict[str, tuple[int, int]] = {}
            for conn, log_ns, _raw in r.messages():
                counts[conn.topic] += 1
                lo, hi = span_ns.get(conn.topic, (log_ns, log_ns))
                span_ns[conn.topic] = (min(lo, log_ns), max(hi, log_ns))
            duration_s = r.duration / _NS if r.message_count else 0.0
    except RecordingError:
        raise
    except Exception as err:
        raise _fail(path, err, "open the bag", kind) from err
    roles, notes = stream_roles(str(path), topics, counts)
    return RecordingInfo(
        path=str(path),
        kind=kind,
        duration_s=duration_s,
        fps=0.0,
        frame_count=None,
        width_px=0,
        height_px=0,
        topics=tuple(
            TopicSummary(name, ty, counts[name], _rate_hz(counts[name], span_ns.get(name)))
            for name, ty in sorted(topics.items())
        ),
        streams=roles,
        notes=notes,
    )


def _rate_hz(count: int, span_ns: tuple[int, int] | None) -> float:
    """Messages per second over the topic's own span: 10 messages 0.2 s apart read 5 Hz."""
    if span_ns is None or count < 2 or span_ns[1] <= span_ns[0]:
        return 0.0
    return (count - 1) * _NS / (span_ns[1] - span_ns[0])


class BagRecording(Recording):
    """A ROS bag opened for streaming. Prefer :func:`open_recording`."""

    def __init__(
        self,
        path: Path,
        *,
        rgb_topic: str | None = None,
        depth_topic: str | None = None,
        twist_topic: str | None = None,
        audio_topic: str | None = None,
    ) -> None:
        self.path = path
        self._src, self.kind = _resolve(path)
        try:
            self._reader = AnyReader([self._src], default_typestore=pipeline_typestore())
            self._reader.open()
        except Exception as err:
            raise _fail(path, err, "open the bag", self.kind) from err
        try:
            self._setup(rgb_topic, depth_topic, twist_topic, audio_topic)
        except BaseException:
            self.close()
            raise

    # -- setup -----------------------------------------------------------------------
    def _setup(
        self, rgb: str | None, depth: str | None, twist: str | None, audio: str | None
    ) -> None:
        r = self._reader
        self._topics = {name: info.msgtype or "?" for name, info in r.topics.items()}
        self._counts = {name: info.msgcount for name, info in r.topics.items()}
        self.streams = select_streams(
            str(self.path), self._topics, self._counts,
            rgb_topic=rgb, depth_topic=depth, twist_topic=twist, audio_topic=audio,
        )  # fmt: skip
        by_topic: dict[str, list[Connection]] = {}
        for c in r.connections:
            by_topic.setdefault(c.topic, []).append(c)
        self._conns = by_topic
        self._role: dict[str, str] = {}
        for role, topic in (
            ("rgb", self.streams.rgb),
            ("depth", self.streams.depth),
            ("twist", self.streams.twist),
            ("audio", self.streams.audio),
        ):
            if topic is not None:
                self._role[topic] = role
        self.frame_count = self._counts.get(self.streams.rgb) or None
        self.bag_duration_s = r.duration / _NS if r.message_count else 0.0
        self._probe()
        self._sample_rate_hz, self._channels = self._audio_format()

    def _first(self, topic: str, n: int) -> list[tuple[int, Any]]:
        """The first ``n`` messages of ``topic`` as (log_ns, deserialized msg)."""
        out: list[tuple[int, Any]] = []
        try:
            gen = self._reader.messages(connections=self._conns[topic])
            for conn, log_ns, raw in gen:
                out.append((log_ns, self._reader.deserialize(raw, conn.msgtype)))
                if len(out) >= n:
                    break
            gen.close()
        except RecordingError:
            raise
        except Exception as err:
            raise _fail(self.path, err, f"read {topic}", self.kind) from err
        return out

    def _probe(self) -> None:
        rgb = self.streams.rgb
        first = self._first(rgb, _FPS_PROBE)
        if not first:
            raise RecordingError(
                f"{self.path}: image topic {rgb} has no messages; record the camera"
            )
        times = [stamp_ns(m) or log_ns for log_ns, m in first]
        self._t0_ns = times[0]
        self._t0_log_ns = first[0][0]
        diffs = sorted(b - a for a, b in itertools.pairwise(times) if b > a)
        # Rounded: stamps are whole ns, so 15 fps would otherwise read 14.9999999.
        self.fps = round(_NS / statistics.median(diffs), 3) if diffs else 15.0
        img = decode_image(first[0][1], self._topics[rgb], topic=f"{self.path} {rgb}")
        self.height_px, self.width_px = int(img.shape[0]), int(img.shape[1])
        if self.frame_count is not None:
            self.duration_s = self.frame_count / self.fps
        else:
            self.duration_s = self.bag_duration_s
        depth = self.streams.depth
        if depth is not None and (msgs := self._first(depth, 1)):
            decode_depth(
                msgs[0][1], self._topics[depth], topic=f"{self.path} {depth}"
            )  # fail early

    def _audio_format(self) -> tuple[int, int]:
        topic = self.streams.audio_info
        if topic is None:
            return 16000, 1
        msgs = self._first(topic, 1)
        if not msgs:
            return 16000, 1
        msg = msgs[0][1]
        return int(msg.sample_rate) or 16000, int(msg.channels) or 1

    # -- public ----------------------------------------------------------------------
    def info(self) -> RecordingInfo:
        # Rates over the nominal duration (frames / fps), so a 15 fps topic reads 15.0.
        dur = self.duration_s
        topics = tuple(
            TopicSummary(name, ty, self._counts[name], self._counts[name] / dur if dur > 0 else 0.0)
            for name, ty in sorted(self._topics.items())
        )
        return RecordingInfo(
            path=str(self.path),
            kind=self.kind,
            duration_s=self.duration_s,
            fps=self.fps,
            frame_count=self.frame_count,
            width_px=self.width_px,
            height_px=self.height_px,
            topics=topics,
            streams=self.streams.roles(),
            notes=self.streams.notes,
        )

    def verify(self) -> tuple[str, ...]:
        """Every message read through, raw: damage anywhere in the file shows here (a
        chunk CRC that does not match, a record that does not parse, messages the index
        lists but the file no longer holds), not only in the first frames ``info`` reads.
        A chunk written without a CRC (rosbags' own MCAP writer writes none) can still hide
        damage inside a message payload; decoding the frames finds that."""
        read: dict[str, int] = dict.fromkeys(self._counts, 0)
        for conn, _log_ns, _raw in self._iter(list(self._reader.connections), None, None):
            read[conn.topic] = read.get(conn.topic, 0) + 1
        short = {t: (n, read.get(t, 0)) for t, n in self._counts.items() if read.get(t, 0) < n}
        if short:
            topic, (listed, got) = next(iter(sorted(short.items())))
            total = sum(self._counts.values())
            raise RecordingError(
                f"{self.path}: only {sum(read.values())} of the {total} messages its index "
                f"lists could be read ({topic}: {got} of {listed}); the bag is truncated or "
                f"corrupt: re-copy it from the robot, or try to repair it with "
                f"{_REPAIR.get(self.kind, '`ros2 bag reindex`')}"
            )
        return ()

    def messages(
        self, topic: str, start_s: float | None = None, end_s: float | None = None
    ) -> Iterator[tuple[float, Any]]:
        """Deserialized messages of any topic as (t_s, msg), t_s on the frames' time base
        (header.stamp when nonzero, else log time, minus the first RGB message's time);
        ``start_s``/``end_s`` select by log time. zed_msgs ObjectsStamped from a bag without
        definitions is decoded with whichever zed_msgs layout fits."""
        for log_ns, msgtype, raw in self._raw(topic, start_s, end_s):
            try:
                msg = self._deserialize(raw, msgtype)
            except Exception as err:
                raise _fail(self.path, err, f"deserialize {topic}", self.kind) from err
            yield ((stamp_ns(msg) or log_ns) - self._t0_ns) / _NS, msg

    @property
    def topic_types(self) -> dict[str, str]:
        """Every topic of the bag and its message type."""
        return dict(self._topics)

    def raw_messages(self, topics: Iterable[str]) -> Iterator[tuple[str, str, int, bytes]]:
        """The recorded CDR bytes of ``topics``, merged in log-time order, as
        (topic, msgtype, log time ns, bytes): a replay sends them on as they are."""
        wanted = list(topics)
        missing = [t for t in wanted if t not in self._conns]
        if missing:
            raise RecordingError(
                f"{self.path}: no topic {missing[0]!r}; topics: {sorted(self._topics)}"
            )
        conns = [c for t in wanted for c in self._conns[t]]
        for conn, log_ns, raw in self._iter(conns, None, None):
            yield conn.topic, conn.msgtype, log_ns, bytes(raw)

    def _raw(
        self, topic: str, start_s: float | None, end_s: float | None
    ) -> Iterator[tuple[int, str, bytes]]:
        if topic not in self._conns:
            raise RecordingError(f"{self.path}: no topic {topic!r}; topics: {sorted(self._topics)}")
        start = None if start_s is None else self._t0_log_ns + int(start_s * _NS)
        stop = None if end_s is None else self._t0_log_ns + int(end_s * _NS) + 1
        for conn, log_ns, raw in self._iter(self._conns[topic], start, stop):
            yield log_ns, conn.msgtype, raw

    def _deserialize(self, raw: bytes, msgtype: str) -> Any:
        if msgtype not in self._reader.typestore.fielddefs:
            # A bag without definitions, read with the small pipeline store: use the full one.
            store = default_typestore()
            if self.kind == "rosbag1":
                return store.deserialize_ros1(raw, msgtype)
            return store.deserialize_cdr(raw, msgtype)
        try:
            return self._reader.deserialize(raw, msgtype)
        except Exception:
            if msgtype != ZED_OBJECTS:
                raise
            return deserialize_zed_objects(raw, ros1=self.kind == "rosbag1")

    def frames(
        self, start_s: float | None = None, end_s: float | None = None, *, every: int = 1
    ) -> Iterator[Frame]:
        if every < 1:
            raise ValueError(f"every {every} frames: use 1 or more")
        period_ns = int(_NS / self.fps)
        index = 0
        start_log = None
        if start_s is not None and start_s > 0:
            # Count the RGB messages before start (cheap: no deserialization) so indices
            # stay ordinals of the whole bag, then read from a little before start so the
            # first frames have their depth and twist.
            start_log = self._t0_log_ns + int(start_s * _NS) - period_ns // 2
            index = sum(1 for _ in self._iter(self._conns[self.streams.rgb], None, start_log))
        stop_log = None
        if end_s is not None:
            stop_log = self._t0_log_ns + int(end_s * _NS) + 2 * period_ns
        read_from = None if start_log is None else start_log - int(MAX_DEPTH_AGE_S * _NS)
        conns = [c for t in self._role for c in self._conns[t]]
        sync = Sync(
            where=str(self.path),
            streams=self.streams,
            deserialize=self._deser_frame_msg,
            t0_ns=self._t0_ns,
            period_ns=period_ns,
            index=index,
            sample_rate_hz=self._sample_rate_hz,
            channels=self._channels,
        )
        # Decoding (JPEG, depth) runs on a small thread pool, a few frames ahead of the
        # consumer: OpenCV releases the GIL, so reading, deserializing and decoding
        # overlap on two cores. At most PREFETCH frames are in flight.
        inflight: deque[Pending] = deque()
        pool = ThreadPoolExecutor(max_workers=DECODE_THREADS, thread_name_prefix="rtr-decode")
        try:
            done = False
            for conn, log_ns, raw in self._iter(conns, read_from, stop_log):
                for sel in sync.flush(log_ns):
                    if end_s is not None and sel.t_s > end_s + 1e-9:
                        done = True
                        break
                    if sel.index % every == 0 and _in_range(sel.t_s, start_s, end_s):
                        inflight.append(sync.submit(sel, pool))
                while len(inflight) > PREFETCH:
                    yield inflight.popleft().result()
                if done:
                    break
                role = self._role[conn.topic]
                if role == "rgb" and start_log is not None and log_ns < start_log:
                    continue
                sync.add(role, conn.msgtype, log_ns, raw)
            if not done:
                for sel in sync.flush(None):
                    if sel.index % every == 0 and _in_range(sel.t_s, start_s, end_s):
                        inflight.append(sync.submit(sel, pool))
            while inflight:
                yield inflight.popleft().result()
        finally:
            for pending in inflight:
                pending.cancel()
            pool.shutdown(wait=True, cancel_futures=True)
        if start_s is None and end_s is None and self.frame_count not in (None, sync.index):
            # The index promised more images than the data held: a damaged chunk or page.
            raise _fail(
                self.path,
                ValueError(
                    f"read {sync.index} of {self.frame_count} messages on {self.streams.rgb}"
                ),
                "read every image",
                self.kind,
            )

    def _deser_frame_msg(self, raw: bytes, msgtype: str, topic: str) -> Any:
        try:
            return self._reader.deserialize(raw, msgtype)
        except Exception as err:
            raise _fail(self.path, err, f"deserialize a {topic} message", self.kind) from err

    def _iter(
        self, conns: list[Connection], start: int | None, stop: int | None
    ) -> Iterator[tuple[Connection, int, bytes]]:
        try:
            yield from self._reader.messages(conns, start, stop)
        except Exception as err:
            raise _fail(self.path, err, "read messages", self.kind) from err

    def close(self) -> None:
        reader = getattr(self, "_reader", None)
        if reader is not None and reader.stack is not None:
            reader.close()


def _in_range(t_s: float, start_s: float | None, end_s: float | None) -> bool:
    return (start_s is None or t_s >= start_s - 1e-9) and (end_s is None or t_s <= end_s + 1e-9)
