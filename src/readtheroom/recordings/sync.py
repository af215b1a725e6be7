"""Frame synchronization for bags: pair each RGB message with depth, twist and audio.

Messages arrive in log-time order. An RGB message waits one frame period of log time (the
ZED logs depth slightly after the RGB it belongs to), then becomes a :class:`Selection`:
the latest depth stamped at or before the frame plus half a period (stamp jitter), no
older than ``MAX_DEPTH_AGE_S``; the latest twist at or before the frame; the audio chunks
stamped after the previous frame and at or before this one. Stamps are header.stamp when
nonzero, else the log time. Decoding happens later, on a thread pool (:meth:`Sync.submit`).
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable, Iterator
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass
from typing import Any

from readtheroom.records import AudioChunk, FloatArray, Frame, ImageArray, Twist

from .decode import decode_audio, decode_depth, decode_image, decode_twist, stamp_ns
from .topics import Streams

MAX_DEPTH_AGE_S = 1.0
_NS = 1_000_000_000


class Sync:
    """Pairs each RGB message with the latest depth, twist and audio (see module doc)."""

    def __init__(
        self,
        *,
        where: str,
        streams: Streams,
        deserialize: Callable[[bytes, str, str], Any],
        t0_ns: int,
        period_ns: int,
        index: int,
        sample_rate_hz: int,
        channels: int,
    ) -> None:
        self.where = where
        self.streams = streams
        self.deserialize = deserialize
        self.t0_ns = t0_ns
        self.sample_rate_hz = sample_rate_hz
        self.channels = channels
        self.period_ns = period_ns
        self.index = index
        self.pending: deque[tuple[int, int, str, bytes]] = deque()  # stamp, log, type, raw
        self.depths: deque[tuple[int, str, Any]] = deque()  # stamp, type, msg
        self.depth_sel: tuple[int, str, Any] | None = None
        self.depth_future: tuple[int, Future[FloatArray]] | None = None
        self.twists: deque[tuple[int, Twist]] = deque()
        self.last_twist: Twist | None = None
        self.audio: deque[tuple[int, AudioChunk]] = deque()

    def _stamp(self, msg: Any, log_ns: int) -> int:
        return stamp_ns(msg) or log_ns

    def _deser(self, raw: bytes, msgtype: str, topic: str) -> Any:
        return self.deserialize(raw, msgtype, topic)

    def add(self, role: str, msgtype: str, log_ns: int, raw: bytes) -> None:
        streams = self.streams
        if role == "rgb":
            # Deserialize lazily; only the stamp is needed now, but CDR has no cheap peek.
            msg = self._deser(raw, msgtype, streams.rgb)
            self.pending.append((self._stamp(msg, log_ns), log_ns, msgtype, msg))
        elif role == "depth":
            msg = self._deser(raw, msgtype, str(streams.depth))
            self.depths.append((self._stamp(msg, log_ns), msgtype, msg))
        elif role == "twist":
            msg = self._deser(raw, msgtype, str(streams.twist))
            self.twists.append((self._stamp(msg, log_ns), decode_twist(msg)))
        else:
            msg = self._deser(raw, msgtype, str(streams.audio))
            stamp = self._stamp(msg, log_ns)
            chunk = decode_audio(
                msg,
                (stamp - self.t0_ns) / _NS,
                sample_rate_hz=self.sample_rate_hz,
                channels=self.channels,
            )
            self.audio.append((stamp, chunk))

    def flush(self, now_log_ns: int | None) -> Iterator[Selection]:
        """Pending frames whose look-ahead window has passed (all when ``None``), in order,
        each paired with its depth, twist and audio; nothing is decoded yet."""
        while self.pending and (
            now_log_ns is None or now_log_ns > self.pending[0][1] + self.period_ns
        ):
            stamp, _, msgtype, msg = self.pending.popleft()
            yield self._select(stamp, msgtype, msg)

    def _select(self, stamp: int, msgtype: str, msg: Any) -> Selection:
        while self.twists and self.twists[0][0] <= stamp:
            self.last_twist = self.twists.popleft()[1]
        chunks = []
        while self.audio and self.audio[0][0] <= stamp:
            chunks.append(self.audio.popleft()[1])
        limit = stamp + self.period_ns // 2
        newest = None
        while self.depths and self.depths[0][0] <= limit:
            newest = self.depths.popleft()
        if newest is not None:
            self.depth_sel = newest
        depth = self.depth_sel
        if depth is not None and stamp - depth[0] > MAX_DEPTH_AGE_S * _NS:
            depth = None
        sel = Selection(
            index=self.index,
            t_s=(stamp - self.t0_ns) / _NS,
            msgtype=msgtype,
            msg=msg,
            depth=depth,
            twist=self.last_twist,
            audio=tuple(chunks),
        )
        self.index += 1
        return sel

    def submit(self, sel: Selection, pool: ThreadPoolExecutor) -> Pending:
        rgb_topic = f"{self.where} {self.streams.rgb}"
        rgb = pool.submit(decode_image, sel.msg, sel.msgtype, topic=rgb_topic)
        depth: Future[FloatArray] | None = None
        if sel.depth is not None:
            d_stamp, d_type, d_msg = sel.depth
            if self.depth_future is None or self.depth_future[0] != d_stamp:
                topic = f"{self.where} {self.streams.depth}"
                self.depth_future = (d_stamp, pool.submit(decode_depth, d_msg, d_type, topic=topic))
            depth = self.depth_future[1]
        return Pending(sel, rgb, depth)


@dataclass(frozen=True, slots=True)
class Selection:
    index: int
    t_s: float
    msgtype: str
    msg: Any
    depth: tuple[int, str, Any] | None
    twist: Twist | None
    audio: tuple[AudioChunk, ...]


@dataclass(frozen=True, slots=True)
class Pending:
    sel: Selection
    rgb: Future[ImageArray]
    depth: Future[FloatArray] | None

    def result(self) -> Frame:
        s = self.sel
        return Frame(
            index=s.index,
            t_s=s.t_s,
            rgb=self.rgb.result(),
            depth_m=None if self.depth is None else self.depth.result(),
            twist=s.twist,
            audio=s.audio,
        )

    def cancel(self) -> None:
        self.rgb.cancel()
        if self.depth is not None:
            self.depth.cancel()
