"""Observable cues of the focal person, read from the keypoint track over a clip: where
the head points (and whether it ends the clip toward the camera), how steadily it holds
there, whether it turned toward the camera during the clip, the longest look, a wave
(wrist well above the shoulder), the torso turning toward or away (shoulder width times
distance), walking away (distance track). The heuristic backend's evidence.

Head yaw comes from the nose's horizontal offset from the midpoint of the eyes,
normalised by the eye separation: with the nose ~2 cm in front of the eye line and the
eyes ~6.4 cm apart, ``offset / separation ~ 0.31 tan(yaw)``, whatever the image scale
(it holds for the simulator's head and, roughly, for a human one under mediapipe). A
face whose nose or eyes are not detected counts as turned away (90 deg). Ears are not
used: they drop out and jitter far more than eyes, in the simulator and on real footage.

The cues combine into one logit, :func:`interaction_logit`, a logistic regression fitted
on the simulator's TRAIN split cue vectors (``python -m bench.bench_heuristic --fit``)
and shipped here as constants; nothing at run time looks at ground truth.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pandas as pd

from readtheroom.formats.keypoints import keypoint_arrays
from readtheroom.records import KP

_CONF = 0.3
_NOSE_DEPTH = 0.31  # (nose ahead of the eye line) / (eye separation), anatomical
FACING_DEG = 20.0  # the head counts as toward the camera within this yaw
WAVE_UP = 0.3  # wrist above the shoulder by this many shoulder widths: a raised hand
JITTER_CAP_DEG = 20.0


@dataclass(frozen=True, slots=True)
class Cue:
    """One behaviour, clip-relative: ``t_s`` to ``t_end_s``; ``weight`` > 0 speaks for
    interaction, < 0 against it (its share of the logit)."""

    t_s: float
    t_end_s: float
    text: str
    weight: float


@dataclass(frozen=True, slots=True)
class CueVector:
    """The clip's measurements (the logistic regression's inputs)."""

    yaw_end_deg: float  # median head yaw over the last second (90: face not seen)
    jitter_end_deg: float  # median frame-to-frame yaw change over the last second
    turn_toward_deg: float  # median yaw of the first second minus that of the last
    longest_look_s: float  # longest run of frames with the head toward the camera
    wave_s: float  # longest run of a wrist well above its shoulder
    torso_turn: float  # log ratio, last vs first quarter, of shoulder width x distance
    retreat_mps: float  # distance slope when positive (walking away), else 0

    def as_array(self) -> np.ndarray:
        return np.array(
            [
                self.yaw_end_deg / 90.0,
                self.jitter_end_deg / JITTER_CAP_DEG,
                self.turn_toward_deg / 90.0,
                self.longest_look_s,
                self.wave_s,
                self.torso_turn,
                self.retreat_mps,
            ]
        )


# Fitted on the train split (76 episodes, seed 0; bench/bench_heuristic.py --fit), on the
# features of CueVector.as_array; see docs/stage2.md. One weight is set by hand: walking
# away (the last one; the fit gave -0.49) barely occurs in the simulated clips (mean
# 0.00-0.02 m/s per intent), but a person walking off at 0.25 m/s or more is a plain
# "no", as a VLM would read it.
LOGIT_WEIGHTS = np.array([-1.65, -0.25, 0.39, 0.35, 2.75, 0.02, -6.0])
LOGIT_BIAS = 0.32


@dataclass(frozen=True, slots=True)
class CueSummary:
    cues: tuple[Cue, ...]
    vector: CueVector
    facing_fraction: float  # of the clip's frames, head toward the camera
    visible_fraction: float  # frames with the person seen at all
    distance_change_m: float  # last minus first valid distance (negative: closer)

    @property
    def vector_seen(self) -> bool:
        """Whether the clip had enough frames of the person to read any cue."""
        return self.visible_fraction > 0.0 and bool(self.cues)

    @property
    def score(self) -> float:
        """Evidence for interaction: the fitted logit (uncalibrated log-odds)."""
        return interaction_logit(self.vector)


def interaction_logit(v: CueVector, weights: np.ndarray | None = None) -> float:
    w = LOGIT_WEIGHTS if weights is None else weights
    return float(LOGIT_BIAS + w @ v.as_array())


def head_yaw_deg(xy: np.ndarray, conf: np.ndarray) -> np.ndarray:
    """Signed head yaw per frame from nose and eyes; NaN when they are not all seen."""
    nose, le, re_ = KP["nose"], KP["left_eye"], KP["right_eye"]
    seen = (conf[:, nose] >= _CONF) & (conf[:, le] >= _CONF) & (conf[:, re_] >= _CONF)
    mid_x = (xy[:, le, 0] + xy[:, re_, 0]) / 2
    sep = np.linalg.norm(xy[:, le] - xy[:, re_], axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        ratio = (xy[:, nose, 0] - mid_x) / np.maximum(sep, 1e-3)
    yaw = np.degrees(np.arctan(ratio / _NOSE_DEPTH))
    return np.where(seen & np.isfinite(yaw), yaw, np.nan)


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


def _wave_runs(xy: np.ndarray, conf: np.ndarray) -> list[tuple[str, int, int]]:
    ls, rs = KP["left_shoulder"], KP["right_shoulder"]
    both = (conf[:, ls] >= _CONF) & (conf[:, rs] >= _CONF)
    if not both.any():
        return []
    width = float(np.median(np.linalg.norm(xy[both, ls] - xy[both, rs], axis=1)))
    out = []
    for side, w, s in (("left", KP["left_wrist"], ls), ("right", KP["right_wrist"], rs)):
        ok = (conf[:, w] >= _CONF) & (conf[:, s] >= _CONF)
        up = np.where(ok, (xy[:, s, 1] - xy[:, w, 1]) / max(width, 1.0), -np.inf)
        out += [(side, a, b) for a, b in _runs(up > WAVE_UP) if b - a >= 3]
    return out


def _torso_turn(xy: np.ndarray, conf: np.ndarray, dist: np.ndarray) -> float:
    """Shoulder width in the image times distance ~ the torso's width as the camera sees
    it (scale-free): it grows as the torso turns toward the camera."""
    ls, rs = KP["left_shoulder"], KP["right_shoulder"]
    ok = (conf[:, ls] >= _CONF) & (conf[:, rs] >= _CONF) & np.isfinite(dist)
    if ok.sum() < 6:
        return 0.0
    m = np.abs(xy[ok, ls, 0] - xy[ok, rs, 0]) * dist[ok]
    h = max(2, int(ok.sum()) // 4)
    first, last = float(np.median(m[:h])), float(np.median(m[-h:]))
    if first <= 1e-6 or last <= 1e-6:
        return 0.0
    return float(np.clip(math.log(last / first), -1.5, 1.5))


def cue_vector(track: pd.DataFrame, fps: float) -> tuple[CueVector, dict[str, object]]:
    """The measurements of one person's rows (sorted by time) and the per-frame series the
    cue texts are written from."""
    xy, conf = keypoint_arrays(track)
    t = track["t_s"].to_numpy(dtype=np.float64)
    yaw = head_yaw_deg(xy, conf)
    absyaw = np.where(np.isfinite(yaw), np.abs(yaw), 90.0)
    toward = absyaw < FACING_DEG
    k = max(1, min(len(t), round(fps)))
    tail = yaw[-k:]
    steps = np.abs(np.diff(tail[np.isfinite(tail)]))
    jitter = float(np.median(steps)) if len(steps) >= 3 else JITTER_CAP_DEG
    looks = _runs(toward)
    longest = max((b - a for a, b in looks), default=0) / fps
    waves = _wave_runs(xy, conf)
    dist = track["distance_m"].to_numpy(dtype=np.float64)
    valid = np.isfinite(dist)
    slope = 0.0
    if valid.sum() >= 4 and np.ptp(t[valid]) > 0:
        slope = float(np.polyfit(t[valid], dist[valid], 1)[0])
    vec = CueVector(
        yaw_end_deg=float(np.median(absyaw[-k:])),
        jitter_end_deg=min(jitter, JITTER_CAP_DEG),
        turn_toward_deg=float(np.median(absyaw[:k]) - np.median(absyaw[-k:])),
        longest_look_s=float(longest),
        wave_s=max((b - a for _, a, b in waves), default=0) / fps,
        torso_turn=_torso_turn(xy, conf, dist),
        retreat_mps=max(0.0, slope),
    )
    series: dict[str, object] = {
        "t": t,
        "toward": toward,
        "looks": looks,
        "waves": waves,
        "dist": dist,
    }
    return vec, series


def read_cues(track: pd.DataFrame, t0_s: float, fps: float) -> CueSummary:
    """The cues of one person's rows (keypoints schema), times relative to ``t0_s``."""
    if len(track) < 3:
        empty = CueVector(90.0, JITTER_CAP_DEG, 0.0, 0.0, 0.0, 0.0, 0.0)
        return CueSummary((), empty, 0.0, min(1.0, len(track) / max(1.0, fps)), 0.0)
    track = track.sort_values("t_s")
    vec, s = cue_vector(track, fps)
    t = np.asarray(s["t"]) - t0_s
    toward = np.asarray(s["toward"])
    w = LOGIT_WEIGHTS * vec.as_array()  # each measurement's share of the logit
    cues: list[Cue] = []
    looks = [(a, b) for a, b in s["looks"] if b - a >= 3]  # type: ignore[attr-defined]
    for a, b in looks:
        dur = (b - a) / fps
        what = (
            f"faces the camera, for about {dur:.1f} s"
            if a == 0
            else f"turns the head toward the camera and holds it for about {dur:.1f} s"
        )
        cues.append(Cue(t[a], t[b - 1], what, float(w[3]) * dur / max(vec.longest_look_s, 1e-6)))
        if b < len(toward) and (len(toward) - b) / fps >= 0.5:
            cues.append(Cue(t[b], t[b], "turns the head away from the camera", -0.4))
    n_end = max(1, min(len(t), round(fps)))
    if vec.yaw_end_deg < FACING_DEG:
        steady = "steadily" if vec.jitter_end_deg < 1.0 else "with small head movements"
        cues.append(
            Cue(
                t[-n_end],
                t[-1],
                f"keeps looking at the camera {steady} at the end",
                -float(w[0] + w[1]),
            )
        )
    elif vec.yaw_end_deg >= 60.0:
        cues.append(
            Cue(
                t[-n_end],
                t[-1],
                "ends the clip with the face turned away from the camera",
                float(w[0]),
            )
        )
    else:
        cues.append(
            Cue(t[-n_end], t[-1], "ends the clip with the head turned partly aside", float(w[0]))
        )
    for side, a, b in s["waves"]:  # type: ignore[attr-defined]
        cues.append(
            Cue(t[a], t[b - 1], f"raises the {side} hand above the shoulder (wave)", float(w[4]))
        )
    if vec.torso_turn > 0.25:
        cues.append(Cue(t[0], t[-1], "turns the torso toward the robot", float(w[5])))
    elif vec.torso_turn < -0.25:
        cues.append(Cue(t[0], t[-1], "turns the torso away from the robot", float(w[5])))
    dist = np.asarray(s["dist"])
    valid = np.isfinite(dist)
    change = 0.0
    if valid.sum() >= 2:
        dv, tv = dist[valid], t[valid]
        change = float(np.median(dv[-3:]) - np.median(dv[:3]))
        if vec.retreat_mps > 0.2:
            cues.append(
                Cue(tv[0], tv[-1], f"walks away ({dv[0]:.1f} m to {dv[-1]:.1f} m)", float(w[6]))
            )
    span_s = max(float(t[-1] - t[0]) + 1.0 / fps, 1.0 / fps)
    cues = [Cue(max(0.0, float(c.t_s)), float(c.t_end_s), c.text, float(c.weight)) for c in cues]
    return CueSummary(
        cues=tuple(sorted(cues, key=lambda c: c.t_s)),
        vector=vec,
        facing_fraction=float(toward.mean()),
        visible_fraction=min(1.0, len(track) / max(1.0, span_s * fps)),
        distance_change_m=change,
    )
