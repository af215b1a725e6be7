"""Observable cues of the focal person, read from the keypoint track over a clip: head
toward the camera and for how long, glances, a wave (wrist above shoulder), approach or
retreat (distance track), looking away, stillness. The heuristic backend's evidence."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd

from readtheroom.formats.keypoints import keypoint_arrays
from readtheroom.records import KP

_CONF = 0.3


@dataclass(frozen=True, slots=True)
class Cue:
    """One behaviour, clip-relative: ``t_s`` to ``t_end_s``; ``weight`` > 0 speaks for
    interaction, < 0 against it."""

    t_s: float
    t_end_s: float
    text: str
    weight: float


@dataclass(frozen=True, slots=True)
class CueSummary:
    cues: tuple[Cue, ...]
    facing_fraction: float  # of the frames with a visible head
    visible_fraction: float  # frames with the person seen at all
    distance_change_m: float  # last minus first valid distance (negative: closer)
    motion: float  # median keypoint speed, torso lengths per second

    @property
    def score(self) -> float:
        """Evidence for interaction: sum of cue weights (logit-like, uncalibrated)."""
        return float(sum(c.weight for c in self.cues))


def _facing(xy: np.ndarray, conf: np.ndarray) -> np.ndarray:
    """Per frame: 1 toward the camera (both eyes, ears symmetric about the nose), 0 turned
    away, NaN when the head is not seen."""
    out = np.full(len(xy), np.nan)
    nose, le, re_ = KP["nose"], KP["left_ear"], KP["right_ear"]
    ley, rey = KP["left_eye"], KP["right_eye"]
    for i in range(len(xy)):
        c = conf[i]
        if c[nose] < _CONF:
            out[i] = 0.0 if max(c[le], c[re_]) >= _CONF else np.nan
            continue
        eyes = c[ley] >= _CONF and c[rey] >= _CONF
        if c[le] >= _CONF and c[re_] >= _CONF:
            dl = abs(xy[i, le, 0] - xy[i, nose, 0])
            dr = abs(xy[i, re_, 0] - xy[i, nose, 0])
            sym = min(dl, dr) / max(dl, dr, 1e-6)
            out[i] = 1.0 if (sym > 0.55 and eyes) else 0.0
        else:
            out[i] = 1.0 if eyes else 0.0  # one ear hidden: profile unless both eyes show
    return out


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """``[start, stop)`` index runs where ``mask`` is true."""
    runs: list[tuple[int, int]] = []
    start: int | None = None
    for i, m in enumerate(mask):
        if m and start is None:
            start = i
        elif not m and start is not None:
            runs.append((start, i))
            start = None
    if start is not None:
        runs.append((start, len(mask)))
    return runs


def read_cues(track: pd.DataFrame, t0_s: float, fps: float) -> CueSummary:
    """The cues of one person's rows (keypoints schema), times relative to ``t0_s``."""
    if len(track) == 0:
        return CueSummary((), 0.0, 0.0, 0.0, 0.0)
    track = track.sort_values("t_s")
    t = track["t_s"].to_numpy(dtype=np.float64) - t0_s
    xy, conf = keypoint_arrays(track)
    cues: list[Cue] = []
    span_s = max(float(t[-1] - t[0]) + 1.0 / fps, 1.0 / fps)

    facing = _facing(xy, conf)
    seen = np.isfinite(facing)
    facing_frac = float(np.nanmean(facing)) if seen.any() else 0.0
    toward = np.nan_to_num(facing, nan=0.0) > 0.5
    for a, b in _runs(toward):
        dur = (b - a) / fps
        if dur >= 1.0:
            what = (
                f"faces the camera, for about {dur:.1f} s"
                if a == 0
                else f"turns the head toward the camera and holds it for about {dur:.1f} s"
            )
            cues.append(Cue(t[a], t[b - 1], what, 1.2 + 0.4 * min(dur, 3.0)))
        elif dur >= 2.0 / fps:
            cues.append(Cue(t[a], t[b - 1], "brief glance toward the camera", 0.6))
        if a > 0 and b - a >= 2 and dur < 1.0:
            continue
        if b < len(toward) and (len(toward) - b) / fps >= 0.5 and not toward[b : b + 3].any():
            cues.append(Cue(t[b], t[b], "turns the head away from the camera", -0.6))
    away = np.nan_to_num(facing, nan=1.0) < 0.5
    if seen.any() and float(away.sum()) / max(1, int(seen.sum())) > 0.7:
        cues.append(Cue(t[0], t[-1], "keeps the head turned away from the camera", -1.4))
    elif away[-max(1, int(fps)) :].mean() > 0.7:
        # what the person does last weighs most: looking, then looking away, is a no
        cues.append(Cue(t[-1], t[-1], "ends the clip turned away from the camera", -1.0))

    ls, rs = KP["left_shoulder"], KP["right_shoulder"]
    for w, s in ((KP["left_wrist"], ls), (KP["right_wrist"], rs)):
        raised = (conf[:, w] >= _CONF) & (conf[:, s] >= _CONF) & (xy[:, w, 1] < xy[:, s, 1])
        for a, b in _runs(raised):
            if b - a >= 3:
                side = "left" if w == KP["left_wrist"] else "right"
                cues.append(
                    Cue(t[a], t[b - 1], f"raises the {side} hand above the shoulder (wave)", 2.0)
                )

    dist = track["distance_m"].to_numpy(dtype=np.float64)
    valid = np.isfinite(dist)
    change = 0.0
    if valid.sum() >= 2:
        dv, tv = dist[valid], t[valid]
        change = float(np.median(dv[-3:]) - np.median(dv[:3]))
        if change < -0.4:
            cues.append(Cue(tv[0], tv[-1], f"comes closer ({dv[0]:.1f} m to {dv[-1]:.1f} m)", 0.8))
        elif change > 0.4:
            cues.append(Cue(tv[0], tv[-1], f"moves away ({dv[0]:.1f} m to {dv[-1]:.1f} m)", -1.2))

    # Stillness: body keypoints barely move, in torso lengths per second.
    torso = np.linalg.norm(
        (xy[:, ls] + xy[:, rs]) / 2 - (xy[:, KP["left_hip"]] + xy[:, KP["right_hip"]]) / 2, axis=1
    )
    scale = float(np.nanmedian(torso)) if np.isfinite(torso).any() else np.nan
    if not np.isfinite(scale) or scale < 1.0:
        y1, y2 = (track[c].to_numpy(dtype=np.float64) for c in ("bbox_y1", "bbox_y2"))
        scale = float(np.nanmedian(y2 - y1)) / 3.0 if np.isfinite(y2 - y1).any() else 1.0
    speed = np.linalg.norm(np.diff(xy, axis=0), axis=2) * fps / max(scale, 1.0)
    motion = float(np.nanmedian(speed)) if len(speed) and np.isfinite(speed).any() else 0.0
    if len(track) >= 5 and motion < 0.15:
        if facing_frac < 0.5:
            cues.append(Cue(t[0], t[-1], "stays still, no reaction to the approach", -0.5))
        else:
            cues.append(Cue(t[0], t[-1], "stands still, facing the robot", 0.2))

    cues = [Cue(float(c.t_s), float(c.t_end_s), c.text, float(c.weight)) for c in cues]
    return CueSummary(
        cues=tuple(sorted(cues, key=lambda c: c.t_s)),
        facing_fraction=facing_frac,
        visible_fraction=min(1.0, len(track) / max(1.0, span_s * fps)),
        distance_change_m=change,
        motion=motion,
    )
