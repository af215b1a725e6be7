"""Head motions that are no gaze shift, the ones real people make (the ``hard`` profile).

The paper's negatives are the 2 s before each gaze shift ("resting state"); on real
footage those seconds are rarely at rest (the real clips, docs/stage1.md). Here:

- a **turn away**: some people happen to face the camera at first (within 8-20 deg) and
  turn away before they notice the robot; their gaze shift is the turn back. A turn away
  ends less frontal than it started, a turn toward the camera more;
- in the 2 s before a gaze shift, most people do something: look down at a phone or a
  plate and back up, look at a companion, look around the room, nod, tilt the head;
- all along: talking-head motion (small fast nods and shakes while speaking, 1.5-3 Hz)
  and head roll held for seconds (couple_head_tilts.gif).

Moves are returned as :class:`Move` (chained by ``sim/behaviour.py`` with minimum-jerk
profiles); gestures as angles added on top.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from readtheroom.sim.scenario import FPS

DEG = math.pi / 180.0
P_FACING_START = 0.3  # of people with a gaze shift: they face the camera first, turn away
P_BEFORE = 0.7  # of the others: a move in the 2 s before the gaze shift
P_TALKING_HEAD = {"talk": 1.0}  # else 0.3


@dataclass(frozen=True, slots=True)
class Move:
    """Turn the head toward ``yaw_rad`` (world, per frame) and ``pitch_rad`` from ``t0_s``."""

    t0_s: float
    yaw_rad: np.ndarray
    pitch_rad: float
    peak_dps: float
    max_s: float = 1.5


def _wrap(a: np.ndarray) -> np.ndarray:
    return np.asarray((a + np.pi) % (2 * np.pi) - np.pi)


def _away_from(to_robot: np.ndarray, yaw: np.ndarray, margin_rad: float) -> np.ndarray:
    """``yaw`` pushed out to at least ``margin_rad`` from the robot: not a gaze shift."""
    off = _wrap(yaw - to_robot)
    side = np.where(off >= 0, 1.0, -1.0)
    return np.asarray(np.where(np.abs(off) < margin_rad, to_robot + side * margin_rad, yaw))


def facing_start(
    t_gaze_s: float,
    body: np.ndarray,
    to_robot: np.ndarray,
    base_pitch: float,
    rng: np.random.Generator,
) -> list[Move]:
    """The first move (from t = 0: the head's start) facing the camera within 8-20 deg,
    then a turn away 0.7-2 s before the gaze shift. Empty: this person does not."""
    if not math.isfinite(t_gaze_s) or rng.random() >= P_FACING_START:
        return []
    side = float(rng.choice((-1.0, 1.0)))
    start = to_robot + side * float(rng.uniform(8, 20)) * DEG
    t_away = max(0.4, t_gaze_s - float(rng.uniform(0.7, 2.0)))
    away = _away_from(to_robot, to_robot + side * float(rng.uniform(35, 70)) * DEG, 30 * DEG)
    # the neck keeps the head within reach of the torso
    away = body + np.clip(_wrap(away - body), -80 * DEG, 80 * DEG)
    return [
        Move(0.0, start, base_pitch + 0.1, 90.0),
        Move(t_away, away, base_pitch, float(np.exp(rng.uniform(math.log(50), math.log(130))))),
    ]


def before_shift(
    t_gaze_s: float,
    body: np.ndarray,
    to_robot: np.ndarray,
    base_pitch: float,
    companion_yaw: np.ndarray | None,
    rng: np.random.Generator,
) -> list[Move]:
    """One move starting 0.6-2 s before the gaze shift (with probability P_BEFORE)."""
    if not math.isfinite(t_gaze_s) or rng.random() >= P_BEFORE:
        return []
    ts = max(0.2, t_gaze_s - float(rng.uniform(0.6, 2.0)))
    home = body + float(rng.uniform(-0.1, 0.1))
    kinds = ["down", "around", "down"] + (
        ["companion", "companion"] if companion_yaw is not None else []
    )
    kind = kinds[int(rng.integers(len(kinds)))]
    speed = float(np.exp(rng.uniform(math.log(40), math.log(130))))
    hold = float(rng.uniform(0.3, 1.0))
    if kind == "companion" and companion_yaw is not None:
        return [Move(ts, companion_yaw, -0.05, speed)]
    if kind == "around":
        r = float(rng.uniform(30, 70)) * DEG * float(rng.choice((-1.0, 1.0)))
        target = _away_from(to_robot, body + r, 35 * DEG)
        return [Move(ts, target, -0.05, speed), Move(ts + hold, home, base_pitch, speed)]
    # a look down at a phone or a plate, and back up to where the head was
    down = base_pitch - float(rng.uniform(20, 35)) * DEG
    return [Move(ts, home, down, speed), Move(ts + hold, home, base_pitch, speed)]


def _bursts(
    rng: np.random.Generator,
    t: np.ndarray,
    gap_s: tuple[float, float],
    length_s: tuple[float, float],
) -> list[tuple[int, int]]:
    out = []
    ts = float(rng.uniform(0.0, gap_s[1]))
    while ts < t[-1]:
        i0 = int(ts * FPS)
        i1 = min(len(t), i0 + max(2, round(float(rng.uniform(*length_s)) * FPS)))
        out.append((i0, i1))
        ts = t[i1 - 1] + float(rng.uniform(*gap_s))
    return out


def gestures(
    t: np.ndarray, activity: str, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(yaw, pitch, roll) in radians added to the head: talking-head motion and held
    head tilts."""
    n = len(t)
    yaw, pitch, roll = np.zeros(n), np.zeros(n), np.zeros(n)
    if rng.random() < P_TALKING_HEAD.get(activity, 0.3):
        for i0, i1 in _bursts(rng, t, (1.5, 5.0), (1.0, 3.0)):
            tt = t[i0:i1] - t[i0]
            env = np.sin(np.pi * tt / max(tt[-1], 1e-6)) ** 2
            f_p, f_y = float(rng.uniform(1.5, 3.0)), float(rng.uniform(0.8, 2.0))
            pitch[i0:i1] += float(rng.uniform(2, 6)) * DEG * env * np.sin(2 * np.pi * f_p * tt)
            yaw[i0:i1] += float(rng.uniform(1, 3)) * DEG * env * np.sin(2 * np.pi * f_y * tt)
    # a tilt of 6-18 deg taken in 0.5-0.9 s, held 1-4 s, every 4-12 s
    for i0, i1 in _bursts(rng, t, (4.0, 12.0), (1.0, 4.0)):
        ramp = float(rng.uniform(0.5, 0.9))
        amp = float(rng.uniform(6, 18)) * DEG * float(rng.choice((-1.0, 1.0)))
        tt = t - t[i0]
        up = np.clip(tt / ramp, 0, 1)
        down = np.clip((tt - (t[i1 - 1] - t[i0])) / ramp, 0, 1)
        roll += amp * (_mj(up) - _mj(down))
    return yaw, pitch, roll


def _mj(s: np.ndarray) -> np.ndarray:
    return np.asarray(s**3 * (10 - 15 * s + 6 * s * s))
