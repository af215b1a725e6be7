"""Per-person timelines for report.html: one inline SVG per recording of the run.

One lane per tracked person on a shared time axis: the distance (with the gate's 1.2 m
proxemic line and the 4 m line beyond which people are ignored), the gaze probability
(a curve when the run's detector is reachable through ``run.json``'s ``model``, else
the score at each trigger), the triggers by kind, the VLM calls as the clip windows
sent, and the decisions. Clicking a trigger or a call seeks its clip in the event card
below (a few lines of inline JS); every mark has a tooltip (``<title>``).

The per-frame data (distance, gaze probability) come from the dataset named in
``run.json``; without it the lanes hold the run's own rows only.
"""

from __future__ import annotations

import html
import logging
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from readtheroom.errors import ReadTheRoomError
from readtheroom.evaluation.rundir import RunDir, RunItem

log = logging.getLogger(__name__)

WIDTH, LEFT, RIGHT = 1100, 150, 40
LANE_H, GAP, AXIS_H = 64, 8, 24
MAX_DISTANCE_M = 6.0
NEAR_M, FAR_M = 1.2, 4.0  # the gate's defaults (stage1.config.GateConfig)
MAX_POINTS = 300  # per curve: enough for a 2 s-scale event, small in the page
ACTION_FILL = {"approach": "#28b43c", "leave": "#c82828", "probe": "#e6c828"}
KIND_FILL = {"gaze": "#1f6fd1", "proxemic": "#e07b00"}

TIMELINE_CSS = """
svg.tl{width:100%;height:auto;font:11px system-ui,sans-serif;background:#fff}
svg.tl .lane{fill:#f6f6f6}svg.tl .axis line{stroke:#bbb}svg.tl .seek{cursor:pointer}
svg.tl .dist{fill:none;stroke:#555;stroke-width:1.2}
svg.tl .gaze{fill:none;stroke:#8e44ad;stroke-width:1.2}
svg.tl .near{stroke:#c82828;stroke-dasharray:3 3}svg.tl .far{stroke:#999;stroke-dasharray:3 3}
.tl-legend span{display:inline-block;margin-right:1em}
"""

# A click on a mark with data-key plays that event's clip from data-t (recording time).
TIMELINE_JS = """
document.addEventListener('click', function (ev) {
  var el = ev.target.closest('[data-key]'); if (!el) return;
  var card = document.getElementById(el.dataset.key); if (!card) return;
  card.scrollIntoView({behavior: 'smooth', block: 'center'});
  var v = card.querySelector('video'); if (!v) return;
  v.currentTime = Math.max(0, parseFloat(el.dataset.t) - parseFloat(el.dataset.t0));
  v.play();
});
"""


def _e(x: object) -> str:
    return html.escape(str(x))


def _num(x: object) -> float:
    """A row's number, NaN when missing or null (rows are the run's JSON, not validated)."""
    return float(x) if isinstance(x, int | float) else math.nan


@dataclass
class Lane:
    """One person's rows on the recording's clock."""

    track_id: int
    label: str = ""
    distance: tuple[np.ndarray, np.ndarray] | None = None  # (t_s, metres)
    gaze: tuple[np.ndarray, np.ndarray] | None = None  # (t_s, probability)
    triggers: list[RunItem] = field(default_factory=list)
    decisions: list[dict[str, Any]] = field(default_factory=list)


def _thin(t: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    ok = np.isfinite(v)
    t, v = t[ok], v[ok]
    if len(t) > MAX_POINTS:
        idx = np.linspace(0, len(t) - 1, MAX_POINTS).round().astype(int)
        t, v = t[idx], v[idx]
    return t, v


def with_gaze_probability(keypoints: pd.DataFrame, detector: Any) -> pd.DataFrame:
    """The keypoints rows plus ``p_gaze``: the detector's probability of the 2 s window
    ending at each row (NaN where no full window exists yet)."""
    from readtheroom.stage1.gate import score_frames

    scored = score_frames(keypoints, detector)[["frame", "track_id", "p_gaze"]]
    base = keypoints.drop(columns="p_gaze", errors="ignore")
    return base.merge(scored, on=["frame", "track_id"], how="left")


def _detector(run: RunDir) -> Any:
    """The detector ``run.json`` names (loaded once for all episodes), or None."""
    model = run.meta.get("model")
    if not model or not Path(str(model)).is_file():
        return None
    from readtheroom.stage1.detector import GazeShiftDetector

    try:
        return GazeShiftDetector.load(str(model))
    except ReadTheRoomError as err:
        log.warning("timelines without the gaze curve: %s", err)
        return None


def _episode_tables(
    run: RunDir, episode: str, detector: Any
) -> tuple[pd.DataFrame | None, dict[int, str]]:
    """The episode's keypoints (with ``p_gaze`` when a detector is given) and a label
    per person from the manifest; (None, {}) without a dataset."""
    root = run.dataset_path
    if root is None or not episode:
        return None, {}
    from readtheroom.formats import read_dataset, read_keypoints

    try:
        ds = read_dataset(root)
        entry = ds.episode(episode)
        labels = {p.person_id: f"{p.role}, {p.intent}" for p in entry.people}
        if "keypoints" not in entry.files or not ds.path(entry, "keypoints").is_file():
            return None, labels
        kp = read_keypoints(ds.path(entry, "keypoints"))
    except ReadTheRoomError as err:
        log.warning("timeline of %s without per-frame data: %s", episode, err)
        return None, {}
    if detector is not None:
        try:
            kp = with_gaze_probability(kp, detector)
        except ReadTheRoomError as err:
            log.warning("timeline of %s without the gaze curve: %s", episode, err)
    return kp, labels


def lanes_of(run: RunDir, episode: str, detector: Any = None) -> list[Lane]:
    kp, labels = _episode_tables(run, episode, detector)
    lanes: dict[int, Lane] = {}

    def lane(tid: int) -> Lane:
        return lanes.setdefault(tid, Lane(tid, labels.get(tid, "")))

    if kp is not None:
        for tid, rows in kp.groupby("track_id", sort=True):
            ln = lane(int(str(tid)))
            t = rows["t_s"].to_numpy(dtype=np.float64)
            ln.distance = _thin(t, rows["distance_m"].to_numpy(dtype=np.float64))
            if "p_gaze" in rows:
                ln.gaze = _thin(t, rows["p_gaze"].to_numpy(dtype=np.float64))
    for it in run.items:
        if it.episode == episode and "track_id" in it.event:
            lane(int(it.event["track_id"])).triggers.append(it)
    for d in run.decisions.get(episode, []):
        if "track_id" in d:
            lane(int(d["track_id"])).decisions.append(d)
    return [lanes[k] for k in sorted(lanes)]


def _span_s(lanes: Sequence[Lane]) -> float:
    ends = [1.0]
    for ln in lanes:
        for series in (ln.distance, ln.gaze):
            if series is not None and len(series[0]):
                ends.append(float(series[0][-1]))
        ends += [it.clip_window_s()[1] for it in ln.triggers]
        ends += [t for d in ln.decisions if math.isfinite(t := _num(d.get("t_s")))]
    return max(ends)


def _tick_step(span_s: float) -> float:
    return next((s for s in (1, 2, 5, 10, 20, 30, 60, 120, 300) if span_s / s <= 14), 600)


def _poly(cls: str, t: np.ndarray, v: np.ndarray, x: Any, y: Any) -> str:
    if len(t) < 2:
        return ""
    pts = " ".join(f"{x(a):.1f},{y(b):.1f}" for a, b in zip(t, v, strict=True))
    return f'<polyline class="{cls}" points="{pts}"/>'


def _lane_svg(ln: Lane, top: float, x: Any, t_end: float) -> str:
    bottom = top + LANE_H

    def y_dist(m: float) -> float:
        return bottom - min(m, MAX_DISTANCE_M) / MAX_DISTANCE_M * LANE_H

    def y_prob(p: float) -> float:
        return bottom - p * LANE_H

    out = [
        f'<rect class="lane" x="{LEFT}" y="{top}" width="{WIDTH - LEFT - RIGHT}" height="{LANE_H}"/>',
        f'<text x="6" y="{top + 16}" font-weight="bold">person {ln.track_id}</text>',
        f'<text x="6" y="{top + 30}" fill="#666">{_e(ln.label)}</text>',
    ]
    for m, cls in ((NEAR_M, "near"), (FAR_M, "far")):
        yy = y_dist(m)
        out.append(
            f'<line class="{cls}" x1="{LEFT}" x2="{x(t_end):.1f}" y1="{yy:.1f}" y2="{yy:.1f}"/>'
        )
        out.append(f'<text x="{x(t_end) + 3:.1f}" y="{yy + 3:.1f}" fill="#999">{m:g} m</text>')
    if ln.distance is not None:
        out.append(_poly("dist", *ln.distance, x, y_dist))
    if ln.gaze is not None:
        out.append(_poly("gaze", *ln.gaze, x, y_prob))
    for it in ln.triggers:
        ev, call = it.event, it.call or {}
        t = _num(ev.get("t_trigger_s", ev.get("t_end_s")))
        if not math.isfinite(t):
            continue
        c0, c1 = it.clip_window_s()
        seek = f'class="seek" data-key="{_e(it.key)}" data-t="{t:.3f}" data-t0="{max(0.0, c0):.3f}"'
        seek_call = seek.replace('class="seek"', 'class="seek call"')
        tip = (
            f"{it.kind} trigger at {t:.2f} s, score {_num(ev.get('score')):.2f}, "
            f"{_num(ev.get('distance_m')):.2f} m"
        )
        fill = KIND_FILL.get(it.kind, "#333")
        if it.call is not None:
            action = str(call.get("action", "probe"))
            ctip = (
                f"VLM call ({it.strategy}) on the clip {c0:.1f}-{c1:.1f} s: intent "
                f"{call.get('intent', '?')}, uncertainty {call.get('uncertainty', '?')}, "
                f"action {action}"
            )
            out.append(
                f'<rect {seek_call} x="{x(max(0.0, c0)):.1f}" y="{bottom - 7}" '
                f'width="{max(2.0, x(c1) - x(max(0.0, c0))):.1f}" height="6" fill="{fill}" '
                f'fill-opacity="0.35"><title>{_e(ctip)}</title></rect>'
            )
        shape = (
            f'<circle cx="{x(t):.1f}" cy="{top + LANE_H / 2:.1f}" r="5"'
            if it.kind == "gaze"
            else f'<rect x="{x(t) - 5:.1f}" y="{top + LANE_H / 2 - 5:.1f}" width="10" height="10"'
        )
        close = "</circle>" if it.kind == "gaze" else "</rect>"
        out.append(f'{shape} {seek} fill="{fill}"><title>{_e(tip)}</title>{close}')
        score = _num(ev.get("score"))
        if ln.gaze is None and math.isfinite(score):  # no curve: the score where it fired
            out.append(f'<circle cx="{x(t):.1f}" cy="{y_prob(score):.1f}" r="2.5" fill="#8e44ad"/>')
    for d in ln.decisions:
        t = _num(d.get("t_s"))
        if not math.isfinite(t):
            continue
        action = str(d.get("action", "probe"))
        px = x(t)
        tip = f"decision at {t:.2f} s: {action}: {d.get('why', '')}"
        out.append(
            f'<path d="M{px - 5:.1f},{top + 1} L{px + 5:.1f},{top + 1} L{px:.1f},{top + 10}" '
            f'fill="{ACTION_FILL.get(action, "#333")}" stroke="#333" stroke-width="0.5">'
            f"<title>{_e(tip)}</title></path>"
        )
    return "".join(out)


def episode_svg(run: RunDir, episode: str, detector: Any = None) -> str:
    lanes = lanes_of(run, episode, detector)
    if not lanes:
        return ""
    t_end = _span_s(lanes)
    inner = WIDTH - LEFT - RIGHT

    def x(t: float) -> float:
        return LEFT + max(0.0, min(t, t_end)) / t_end * inner

    height = AXIS_H + len(lanes) * (LANE_H + GAP)
    step = _tick_step(t_end)
    ticks = "".join(
        f'<line x1="{x(k * step):.1f}" x2="{x(k * step):.1f}" y1="{AXIS_H - 4}" y2="{height}"/>'
        f'<text x="{x(k * step):.1f}" y="{AXIS_H - 8}" text-anchor="middle">{k * step:g} s</text>'
        for k in range(int(t_end // step) + 1)
    )
    body = "".join(
        _lane_svg(ln, AXIS_H + i * (LANE_H + GAP), x, t_end) for i, ln in enumerate(lanes)
    )
    return (
        f'<svg class="tl" viewBox="0 0 {WIDTH} {height}" role="img" '
        f'aria-label="timeline of {_e(episode)}"><g class="axis">{ticks}</g>{body}</svg>'
    )


def _legend(has_curve: bool) -> str:
    gaze = (
        "purple: gaze probability (0-1)"
        if has_curve
        else "gaze probability: only at triggers (run.json names no detector)"
    )
    return (
        "<p class='tl-legend'>"
        "<span>grey: distance (0-6 m; dashed 1.2 m proxemic entry, 4 m ignored)</span>"
        f"<span>{gaze}</span>"
        f"<span style='color:{KIND_FILL['gaze']}'>● gaze trigger</span>"
        f"<span style='color:{KIND_FILL['proxemic']}'>■ proxemic trigger</span>"
        "<span>bar: the clip a VLM call saw</span>"
        "<span>▼ decision (green Approach, red Leave, yellow Probe)</span>"
        "<span>click a trigger or a bar to play its clip</span></p>"
    )


def timeline_section(run: RunDir) -> str:
    """The report's timeline section: a legend, then one SVG per recording."""
    parts = []
    detector = _detector(run)
    for ep in run.episodes:
        svg = episode_svg(run, ep, detector)
        if svg:
            parts.append(f"<h3 id='timeline-{_e(ep)}'>{_e(ep or run.root.name)}</h3>{svg}")
    if not parts:
        return "<p>No tracked people in this run.</p>"
    return _legend(detector is not None) + "".join(parts) + f"<script>{TIMELINE_JS}</script>"
