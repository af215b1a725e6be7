"""What every export target draws, independent of the file format: the COCO-17 skeleton,
a colour per action, each person's action over time, and the run's log lines (Stage I
triggers, Stage II answers, decisions) on the recording's clock."""

from __future__ import annotations

import bisect
import math
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any

import pandas as pd

from readtheroom.export.source import EpisodeView
from readtheroom.formats.keypoints import KP_CONF_COLUMNS
from readtheroom.records import COCO17, KP

# COCO-17 limbs as (from, to) keypoint indices: face, arms, torso, legs.
COCO17_SKELETON: tuple[tuple[int, int], ...] = tuple(
    (KP[a], KP[b])
    for a, b in (
        ("left_ear", "left_eye"),
        ("left_eye", "nose"),
        ("nose", "right_eye"),
        ("right_eye", "right_ear"),
        ("left_shoulder", "right_shoulder"),
        ("left_shoulder", "left_elbow"),
        ("left_elbow", "left_wrist"),
        ("right_shoulder", "right_elbow"),
        ("right_elbow", "right_wrist"),
        ("left_shoulder", "left_hip"),
        ("right_shoulder", "right_hip"),
        ("left_hip", "right_hip"),
        ("left_hip", "left_knee"),
        ("left_knee", "left_ankle"),
        ("right_hip", "right_knee"),
        ("right_knee", "right_ankle"),
    )
)

# RGB in [0, 1]; the monitoring overlay's colours (engine/overlay.py).
ACTION_RGB: dict[str, tuple[float, float, float]] = {
    "approach": (40 / 255, 180 / 255, 60 / 255),
    "leave": (200 / 255, 40 / 255, 40 / 255),
    "probe": (230 / 255, 200 / 255, 40 / 255),
}

# rcl_interfaces/msg/Log levels (Foxglove's Log panel reads them).
INFO, WARN = 20, 30


@dataclass(frozen=True, slots=True)
class LogLine:
    t_s: float
    level: int
    name: str  # stage1 | stage2 | decision
    text: str
    track_id: int | None


class ActionTimeline:
    """Each person's action at a time: the latest decision at or before it (Probe, the
    default, before any)."""

    def __init__(self, decisions: tuple[dict[str, Any], ...]) -> None:
        self._by_person: dict[int, tuple[list[float], list[str]]] = {}
        for d in sorted(decisions, key=lambda d: float(d.get("t_s", 0.0))):
            if "track_id" not in d:
                continue
            ts, acts = self._by_person.setdefault(int(d["track_id"]), ([], []))
            ts.append(float(d.get("t_s", 0.0)))
            acts.append(str(d.get("action", "probe")))

    def at(self, track_id: int, t_s: float) -> str:
        ts, acts = self._by_person.get(track_id, ([], []))
        i = bisect.bisect_right(ts, t_s + 1e-9) - 1
        return acts[i] if i >= 0 else "probe"


def _f(x: Any, fmt: str) -> str:
    return format(float(x), fmt) if isinstance(x, int | float) else "?"


def log_lines(view: EpisodeView) -> list[LogLine]:
    """Triggers at their trigger time, Stage II answers and decisions at the decision
    time, in time order."""
    lines: list[LogLine] = []
    for e in view.events:
        tid = int(e["track_id"]) if "track_id" in e else None
        lines.append(
            LogLine(
                float(e.get("t_trigger_s", e.get("t_end_s", 0.0))),
                INFO,
                "stage1",
                f"p{tid} {e.get('kind', 'gaze')} trigger: score {_f(e.get('score'), '.2f')}, "
                f"{_f(e.get('distance_m'), '.2f')} m ({e.get('event_id', '')})",
                tid,
            )
        )
    for c in view.calls:
        d = c.get("decision") or {}
        tid = int(d["track_id"]) if "track_id" in d else None
        lines.append(
            LogLine(
                float(d.get("t_s", 0.0)),
                WARN if c.get("error") else INFO,
                "stage2",
                f"p{tid} {c.get('strategy', '')}: intent {c.get('intent', '?')}, "
                f"u {_f(c.get('uncertainty'), '.2f')}, action {c.get('action', 'probe')}"
                + (f" (error: {c['error']})" if c.get("error") else "")
                + f" ({c.get('event_id', '')})",
                tid,
            )
        )
    for d in view.decisions:
        tid = int(d["track_id"]) if "track_id" in d else None
        lines.append(
            LogLine(
                float(d.get("t_s", 0.0)),
                INFO,
                "decision",
                f"p{tid} {d.get('action', 'probe')}: {d.get('why', '')}",
                tid,
            )
        )
    lines.sort(key=lambda x: x.t_s)
    return lines


def visible_keypoints(row: Any) -> dict[int, tuple[float, float]]:
    """COCO-17 index -> (x, y) pixels of the keypoints with a position and confidence > 0."""
    out = {}
    for i, name in enumerate(COCO17):
        x, y = getattr(row, f"{name}_x"), getattr(row, f"{name}_y")
        if math.isfinite(x) and math.isfinite(y) and getattr(row, KP_CONF_COLUMNS[i]) > 0:
            out[i] = (float(x), float(y))
    return out


def person_rows(df: pd.DataFrame) -> Iterator[Any]:
    """The keypoints rows as named tuples (columns as attributes; typed loosely because
    pandas-stubs types each field as any cell value)."""
    yield from df.itertuples(index=False)
