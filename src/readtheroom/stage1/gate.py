"""The preamble gate: gaze-shift and proxemic triggers -> :class:`PreambleEvent`.

Rules (paper, "Two-Stage Gated Decision Process" and "Stage I Implementation"), applied
at every grid point ``t = k / fps`` of every track:

1. Gaze: the window ending at ``t`` is valid, the person is not beyond ``far_m`` for the
   whole window, and the detector scores it at or above ``threshold``.
2. Proxemic: the distance drops to ``near_m`` or under (an entry; re-armed beyond
   ``near_m + hysteresis_m``) and no gaze trigger fired for that person in the window
   ``[t - window_s, t]``.
3. Triggers of one person less than ``merge_s`` after that person's previous trigger
   are folded into its event (a run of overlapping positive windows is one event).

:class:`PreambleGate` applies them frame by frame and emits an event as soon as its
window completes; :func:`detect_events` runs the same state machine over a whole
keypoints table (features and scores vectorised), so both give the same events.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol

import numpy as np
import pandas as pd

from readtheroom.errors import StageOneError
from readtheroom.records import FramePeople, PreambleEvent, TriggerKind
from readtheroom.stage1.config import GateConfig
from readtheroom.stage1.features import (
    F64,
    N_PX,
    head_pixel_features,
    off_axis_deg,
    window_features,
)
from readtheroom.stage1.windows import (
    EPS_S,
    TrackWindows,
    grid_index_at_or_before,
    interpolate,
    track_windows,
    window_distance_stats,
)


class WindowScorer(Protocol):
    fps: float
    window_s: float

    def score_windows(self, x: F64) -> F64: ...


def check_compatible(detector: WindowScorer, config: GateConfig) -> None:
    fps = float(getattr(detector, "fps", config.fps))
    win = float(getattr(detector, "window_s", config.window_s))
    if abs(fps - config.fps) > 1e-9 or abs(win - config.window_s) > 1e-9:
        raise StageOneError(
            f"detector was trained on {win:g} s windows at {fps:g} fps but the gate uses "
            f"{config.window_s:g} s at {config.fps:g} fps; set GateConfig(fps={fps:g}, "
            f"window_s={win:g}) or retrain"
        )


def event_id(recording: str, track_id: int, kind: TriggerKind, t_s: float) -> str:
    return f"{recording or 'live'}-p{track_id}-{kind.value}-{round(t_s * 1000):07d}ms"


@dataclass
class TriggerState:
    """Per-person memory of the trigger rules (shared by streaming and batch)."""

    last_trigger_t: float = -math.inf
    last_gaze_t: float = -math.inf
    armed: bool = True

    def step(
        self,
        t_s: float,
        p_gaze: float,
        excluded: bool,
        distance_m: float,
        mean_distance_m: float,
        track_id: int,
        config: GateConfig,
        recording: str,
    ) -> PreambleEvent | None:
        gaze = not excluded and p_gaze == p_gaze and p_gaze >= config.threshold
        if gaze:
            self.last_gaze_t = t_s
        entry = False
        if distance_m == distance_m:  # not NaN
            if distance_m <= config.near_m:
                entry, self.armed = self.armed, False
            elif distance_m > config.near_m + config.hysteresis_m:
                self.armed = True
        proxemic = entry and not gaze and t_s - self.last_gaze_t > config.window_s
        if not (gaze or proxemic):
            return None
        merged = t_s - self.last_trigger_t < config.merge_s + 1e-9
        self.last_trigger_t = t_s
        if merged:
            return None
        if gaze:
            kind, t0, t1, score, dist = (
                TriggerKind.GAZE,
                t_s - config.window_s,
                t_s,
                float(p_gaze),
                mean_distance_m,
            )
        else:
            kind, t0, t1, score, dist = (
                TriggerKind.PROXEMIC,
                t_s,
                t_s + config.window_s,
                1.0,
                distance_m,
            )
        return PreambleEvent(
            event_id=event_id(recording, track_id, kind, t_s),
            track_id=track_id,
            kind=kind,
            t_start_s=t0,
            t_end_s=t1,
            t_trigger_s=t_s,
            score=score,
            distance_m=float(dist),
            recording=recording,
        )


# -- batch ----------------------------------------------------------------------------
def score_table(
    keypoints: pd.DataFrame, detector: WindowScorer, config: GateConfig, source: str = "keypoints"
) -> list[tuple[TrackWindows, F64]]:
    """Track windows with the detector's probability at every grid point (NaN: unscored)."""
    check_compatible(detector, config)
    tracks = track_windows(keypoints, config, source)
    if not tracks:
        return []
    x = np.concatenate([tw.X for tw in tracks])
    ok = ~np.isnan(x).all(axis=1)
    p = np.full(len(x), np.nan)
    if ok.any():
        p[ok] = detector.score_windows(x[ok])
    out: list[tuple[TrackWindows, F64]] = []
    start = 0
    for tw in tracks:
        out.append((tw, p[start : start + len(tw.ks)]))
        start += len(tw.ks)
    return out


def detect_events(
    keypoints: pd.DataFrame,
    detector: WindowScorer,
    config: GateConfig | None = None,
    recording: str = "",
) -> list[PreambleEvent]:
    """All events of one recording's keypoints table, in trigger-time order."""
    cfg = config or GateConfig()
    events: list[PreambleEvent] = []
    for tw, p in score_table(keypoints, detector, cfg, recording or "keypoints"):
        state = TriggerState()
        for i in range(len(tw.ks)):
            ev = state.step(
                float(tw.t_s[i]),
                float(p[i]),
                bool(tw.excluded[i]),
                float(tw.distance_m[i]),
                float(tw.mean_distance_m[i]),
                tw.track_id,
                cfg,
                recording,
            )
            if ev is not None:
                events.append(ev)
    events.sort(key=lambda e: (e.t_trigger_s, e.track_id))
    return events


def score_frames(
    keypoints: pd.DataFrame, detector: WindowScorer, config: GateConfig | None = None
) -> pd.DataFrame:
    """Per keypoints row: the probability of the window ending at (or just before) it."""
    cfg = config or GateConfig()
    rows: list[pd.DataFrame] = []
    scored = {tw.track_id: (tw, p) for tw, p in score_table(keypoints, detector, cfg)}
    for tid, group in keypoints.groupby("track_id", sort=True):
        tw, p = scored[int(str(tid))]
        t = group["t_s"].to_numpy(dtype=np.float64)
        k = grid_index_at_or_before(t, cfg.fps)
        idx = k - (tw.ks[0] if len(tw.ks) else 0)
        inside = (idx >= 0) & (idx < len(tw.ks))
        pg = np.full(len(t), np.nan)
        pg[inside] = p[idx[inside]]
        rows.append(
            pd.DataFrame(
                {
                    "frame": group["frame"].to_numpy(dtype=np.int64),
                    "t_s": t,
                    "track_id": np.full(len(t), tw.track_id, dtype=np.int64),
                    "p_gaze": pg,
                }
            )
        )
    if not rows:
        return pd.DataFrame({"frame": [], "t_s": [], "track_id": [], "p_gaze": []})
    return pd.concat(rows).sort_values(["frame", "track_id"]).reset_index(drop=True)


# -- streaming ------------------------------------------------------------------------
class _Track:
    """One person's last grid rows, in a ring of ``4 W`` rows read as one contiguous slice."""

    __slots__ = ("buf", "filled", "k", "pos", "segment_t", "state", "t", "v")

    def __init__(self, length: int) -> None:
        # 7 features, torso, distance, head-pose off-axis angle
        self.buf = np.full((4 * length, N_PX + 2), np.nan)
        self.pos = length  # rows [pos - length, pos) are the current window
        self.filled = 0  # grid rows seen, capped at the window length
        self.k = 0  # grid index at or before the last sample
        self.t = -math.inf  # last sample time (-inf: no sample yet)
        self.segment_t = -math.inf  # first sample since the track was (re)found
        self.v = np.full(N_PX + 2, np.nan)
        self.state = TriggerState()

    def push(self, row: F64, length: int) -> None:
        if self.pos == len(self.buf):
            self.buf[: length - 1] = self.buf[self.pos - length + 1 : self.pos]
            self.pos = length - 1
        self.buf[self.pos] = row
        self.pos += 1
        self.filled = min(self.filled + 1, length)

    def clear(self, length: int) -> None:
        self.buf[self.pos - length : self.pos] = np.nan


class PreambleTrigger:
    """Streaming Stage I: one per recording; ``update`` once per frame, in time order.

    ``scores`` maps each track id to the probability of its latest scored window (the
    Stage II clip drawer turns the focal box green where it passes the threshold).
    """

    def __init__(
        self, detector: WindowScorer, config: GateConfig | None = None, recording: str = ""
    ) -> None:
        self.detector = detector
        self.config = config or GateConfig()
        self.recording = recording
        check_compatible(detector, self.config)
        self.reset()

    def reset(self) -> None:
        self._tracks: dict[int, _Track] = {}
        self.scores: dict[int, float] = {}

    def update(self, frame: FramePeople) -> list[PreambleEvent]:
        """Feed one frame; returns the events whose window completed with it."""
        cfg = self.config
        length = cfg.window_len
        if not frame.people:
            return []
        # float32 like the keypoints file (and the batch path)
        xy = np.stack([p.keypoints_xy_px for p in frame.people]).astype(np.float32)
        conf = np.stack([p.keypoint_conf for p in frame.people])
        values = np.column_stack(
            (
                head_pixel_features(xy, conf, cfg.min_conf),
                np.array([p.distance_m for p in frame.people], dtype=np.float32),
                _off_axis(frame),
            )
        ).astype(np.float64)
        t1 = float(frame.t_s)
        k_hi = math.floor((t1 + EPS_S) * cfg.fps)
        # New grid points of every person: (track, track id, person row, k, t0, v0)
        new: list[tuple[_Track, int, int, int, float, F64]] = []
        for i, person in enumerate(frame.people):
            tid = int(person.track_id)
            tr = self._tracks.get(tid)
            if tr is None:
                tr = self._tracks[tid] = _Track(length)
            if t1 <= tr.t:
                continue  # repeated or out of order: the batch path drops it too
            if tr.t == -math.inf or t1 - tr.t > cfg.max_gap_s:
                tr.segment_t = t1  # born or found again: the pose is settling (windows.settling)
            if t1 - tr.segment_t < cfg.settle_s - EPS_S:
                values[i, :N_PX] = np.nan
            if tr.t == -math.inf:
                ks = range(k_hi, k_hi + int(abs(k_hi / cfg.fps - t1) <= EPS_S))
            else:
                # Past a whole window of gap only the last window's rows can matter: the
                # skipped ones are NaN (track lost) and the batch path scores none of them.
                lo = max(tr.k + 1, k_hi - length + 1)
                if lo > tr.k + 1:
                    tr.clear(length)
                    tr.filled = min(tr.filled + lo - tr.k - 1, length)
                ks = range(lo, k_hi + 1)
            new.extend((tr, tid, i, k, tr.t, tr.v) for k in ks)
            tr.k, tr.t, tr.v = k_hi, t1, values[i]
        if not new:
            return []
        rows = interpolate(
            np.array([n[3] for n in new], dtype=np.int64),
            np.array([n[4] for n in new]),
            np.stack([n[5] for n in new]),
            np.full(len(new), t1),
            values[[n[2] for n in new]],
            cfg.fps,
            cfg.max_gap_s,
        )
        windows: list[F64] = []
        full: list[int] = []
        for j, (tr, *_rest) in enumerate(new):
            tr.push(rows[j], length)
            if tr.filled == length:
                full.append(j)
                windows.append(tr.buf[tr.pos - length : tr.pos].copy())
        probs = np.full(len(new), np.nan)
        excluded = np.zeros(len(new), dtype=bool)
        mean_d = np.full(len(new), np.nan)
        if full:
            bufs = np.stack(windows)
            x = window_features(np.delete(bufs, N_PX, axis=2), cfg.min_valid_frac)
            excluded[full], mean_d[full] = window_distance_stats(bufs[:, :, N_PX], cfg.far_m)
            ok = ~np.isnan(x).all(axis=1)
            if ok.any():
                probs[np.asarray(full)[ok]] = self.detector.score_windows(x[ok])
        events: list[PreambleEvent] = []
        fps = cfg.fps
        # Plain floats for the per-row rules: numpy scalars cost more than the rules.
        for (tr, tid, _i, k, _t0, _v0), p, ex, md, dist in zip(
            new,
            probs.tolist(),
            excluded.tolist(),
            mean_d.tolist(),
            rows[:, N_PX].tolist(),
            strict=True,
        ):
            if p == p:
                self.scores[tid] = p
            ev = tr.state.step(k / fps, p, ex, dist, md, tid, cfg, self.recording)
            if ev is not None:
                events.append(ev)
        return events


def _off_axis(frame: FramePeople) -> F64:
    """The head-pose stream's angle per person, as the batch path reads it from the
    table (float32 degrees, windows.table_off_axis_deg)."""
    angles = np.array(
        [
            (p.head_pose.yaw_deg, p.head_pose.pitch_deg) if p.head_pose else (np.nan, np.nan)
            for p in frame.people
        ],
        dtype=np.float32,
    ).astype(np.float64)
    return off_axis_deg(angles[:, 0], angles[:, 1])


__all__ = [
    "PreambleGate",
    "TriggerState",
    "WindowScorer",
    "check_compatible",
    "detect_events",
    "score_frames",
    "score_table",
]


#: The name ``PreambleTrigger`` had before (``decisions.voi.PreambleGate`` is the call
#: gate of the paper's pipeline; kept for one release).
PreambleGate = PreambleTrigger
