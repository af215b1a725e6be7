"""What the node reports on /diagnostics, computed without rclpy.

:class:`Health` watches the frames and decisions go by and, on request, sums them up in
a :class:`HealthReport`: the frame rate (frames processed per wall second, over the last
``window_s``), the Stage II queue (jobs waiting for their padding or in flight), the VLM's
latency (median and 95th percentile of the answers' ``latency_s``) and error rate (a
Stage II decision without an intent is the fallback after a failed call), and the frames
lost (gaps in the camera's stamps, refused stamps, undecodable messages). The node turns
the report into a diagnostic_msgs/DiagnosticArray (:meth:`HealthReport.diagnostic_array`).
"""

from __future__ import annotations

import statistics
from collections import deque
from dataclasses import dataclass
from typing import Any

from readtheroom.records import Decision

OK, WARN, ERROR = 0, 1, 2  # diagnostic_msgs/DiagnosticStatus levels

#: A frame rate under this fraction of the camera's is a warning (the node falls behind).
SLOW_FRACTION = 0.5
#: A VLM error rate over this (with at least MIN_CALLS answers) is a warning.
MAX_ERROR_RATE = 0.2
MIN_CALLS = 3


@dataclass(frozen=True)
class HealthReport:
    """One /diagnostics status. Rates over the last ``window_s``; counts since start."""

    level: int
    message: str
    frame_rate_hz: float
    camera_fps: float | None
    queue_depth: int
    vlm_calls: int
    vlm_errors: int
    vlm_latency_median_s: float | None
    vlm_latency_p95_s: float | None
    frames_processed: int
    frames_dropped: int
    frames_refused: int
    bad_messages: int

    @property
    def vlm_error_rate(self) -> float:
        return self.vlm_errors / self.vlm_calls if self.vlm_calls else 0.0

    def key_values(self) -> list[tuple[str, str]]:
        """The report as DiagnosticStatus key/value pairs (units in the keys)."""

        def num(x: float | None) -> str:
            return "" if x is None else f"{x:.3f}"

        return [
            ("frame_rate_hz", num(self.frame_rate_hz)),
            ("camera_fps", num(self.camera_fps)),
            ("queue_depth", str(self.queue_depth)),
            ("vlm_calls", str(self.vlm_calls)),
            ("vlm_errors", str(self.vlm_errors)),
            ("vlm_error_rate", num(self.vlm_error_rate)),
            ("vlm_latency_median_s", num(self.vlm_latency_median_s)),
            ("vlm_latency_p95_s", num(self.vlm_latency_p95_s)),
            ("frames_processed", str(self.frames_processed)),
            ("frames_dropped", str(self.frames_dropped)),
            ("frames_refused", str(self.frames_refused)),
            ("bad_messages", str(self.bad_messages)),
        ]

    def diagnostic_array(self, name: str, hardware_id: str, stamp: Any) -> Any:
        """The report as one diagnostic_msgs/DiagnosticArray (imported here: this
        module works without the ros2 extra)."""
        from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

        status = DiagnosticStatus(
            level=bytes([self.level]),
            name=name,
            message=self.message,
            hardware_id=hardware_id,
            values=[KeyValue(key=k, value=v) for k, v in self.key_values()],
        )
        msg = DiagnosticArray(status=[status])
        msg.header.stamp = stamp
        return msg


def percentile(values: list[float], q: float) -> float:
    """Linear-interpolation percentile (numpy's default), ``q`` in [0, 100]."""
    ordered = sorted(values)
    pos = (len(ordered) - 1) * q / 100.0
    lo = int(pos)
    hi = min(lo + 1, len(ordered) - 1)
    return ordered[lo] + (ordered[hi] - ordered[lo]) * (pos - lo)


class Health:
    """Counts for /diagnostics. ``on_frame`` per processed frame (wall time and the
    camera's stamp), ``on_decision`` per published decision, ``report`` when due."""

    def __init__(self, window_s: float = 5.0, latencies: int = 200) -> None:
        self.window_s = window_s
        self._walls: deque[float] = deque()
        self._latencies: deque[float] = deque(maxlen=latencies)
        self._last_stamp_s: float | None = None
        self.frames = 0
        self.dropped = 0
        self.calls = 0
        self.errors = 0

    def on_frame(self, wall_s: float, stamp_s: float, fps: float | None) -> None:
        self.frames += 1
        self._walls.append(wall_s)
        if self._last_stamp_s is not None and fps:
            # A gap of n periods means n - 1 frames never reached us (best effort QoS
            # drops them under load; a camera driver may too).
            periods = round((stamp_s - self._last_stamp_s) * fps)
            self.dropped += max(0, periods - 1)
        self._last_stamp_s = stamp_s

    def on_decision(self, decision: Decision) -> None:
        if decision.event_id is None:
            return  # the default Probe for a new person: no VLM call behind it
        self.calls += 1
        if decision.intent is None:
            self.errors += 1
        elif decision.latency_s is not None:
            self._latencies.append(decision.latency_s)

    def report(
        self,
        now_s: float,
        *,
        fps: float | None,
        queue_depth: int,
        refused: int = 0,
        bad: int = 0,
    ) -> HealthReport:
        while self._walls and self._walls[0] < now_s - self.window_s:
            self._walls.popleft()
        span = min(self.window_s, now_s - self._walls[0]) if self._walls else 0.0
        rate = (len(self._walls) - 1) / span if len(self._walls) > 1 and span > 0 else 0.0
        lat = list(self._latencies)
        level, message = OK, "running"
        if self.frames == 0:
            message = "waiting for the camera"
        elif not self._walls:  # frames came, then stopped: the camera or its driver
            level, message = ERROR, f"no frame for {self.window_s:g} s"
        elif fps and len(self._walls) > 2 and rate < SLOW_FRACTION * fps:
            level, message = WARN, f"processing {rate:.1f} of {fps:.1f} frames/s"
        if level == OK and self.calls >= MIN_CALLS and self.errors / self.calls > MAX_ERROR_RATE:
            level, message = WARN, f"{self.errors} of {self.calls} VLM calls failed"
        return HealthReport(
            level=level,
            message=message,
            frame_rate_hz=rate,
            camera_fps=fps,
            queue_depth=queue_depth,
            vlm_calls=self.calls,
            vlm_errors=self.errors,
            vlm_latency_median_s=statistics.median(lat) if lat else None,
            vlm_latency_p95_s=percentile(lat, 95.0) if lat else None,
            frames_processed=self.frames,
            frames_dropped=self.dropped,
            frames_refused=refused,
            bad_messages=bad,
        )
