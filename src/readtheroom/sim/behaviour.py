"""Latent intent and activity -> head, torso and arm motion over time.

Head turns follow minimum-jerk profiles (the shape of voluntary head movements) whose
duration comes from the amplitude and a peak angular speed (capped, as big turns go
faster rather than last longer): 60-220 deg/s for gaze shifts toward the robot (the
real clips' turns sit at the low end), 40-130 deg/s for the other turns (talking to a companion, looking
around the room, glancing at a phone), which are the hard negatives a gaze-shift
detector must not fire on. On top sits small continuous head motion (typing, reading,
breathing), larger while busy with an activity than while looking at the robot.
The ``hard`` profile (sim/profiles.py) makes gaze shifts as slow and small as the real
clips' turns and adds the hard negatives of sim/hard_negatives.py.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from scipy.ndimage import gaussian_filter1d

from readtheroom.sim import hard_negatives
from readtheroom.sim.profiles import PAPER, Profile
from readtheroom.sim.scenario import FPS, PersonPlan
from readtheroom.sim.timeline import CAMERA_HEIGHT_M, PersonEvents, Timeline

DEG = math.pi / 180.0
MAX_HEAD_REL = 85 * DEG  # the neck's yaw range; beyond it the trunk turns with the head
MIN_FIXATION_S = 0.2  # a glance rests on the robot at least this long before going back
Target = Callable[[], np.ndarray]  # -> (T,) world yaw


@dataclass(frozen=True, slots=True)
class PersonMotion:
    plan: PersonPlan
    xy_m: np.ndarray  # (T, 2)
    body_yaw_rad: np.ndarray  # (T,)
    head_yaw_rad: np.ndarray  # (T,) world yaw the face points to
    head_pitch_rad: np.ndarray  # (T,) positive looks up
    head_roll_rad: np.ndarray  # (T,)
    lean_rad: np.ndarray  # (T,) forward lean of the upper body
    arms: np.ndarray  # (T, 2 arms [left, right], 2 joints [elbow, wrist], 3 [fwd, out, up])
    gait_phase: np.ndarray  # (T,) radians, 0 when not walking
    events: PersonEvents
    # when the gaze shift's head turn is half done (its peak speed): what annotators see
    t_gaze_turn_s: float = math.nan


def minimum_jerk(tau: np.ndarray) -> np.ndarray:
    s = np.clip(tau, 0.0, 1.0)
    return np.asarray(s**3 * (10 - 15 * s + 6 * s * s))


def _wrap(a: np.ndarray | float) -> np.ndarray:
    return np.asarray((np.asarray(a) + np.pi) % (2 * np.pi) - np.pi)


def _smooth_noise(rng: np.random.Generator, n: int, sigma_frames: float) -> np.ndarray:
    x = gaussian_filter1d(rng.normal(size=n + 40), sigma_frames, mode="nearest")[20 : 20 + n]
    return np.asarray(x / (x.std() + 1e-9))


@dataclass
class _Segment:
    t0_s: float
    yaw: np.ndarray  # (T,) world target
    pitch: np.ndarray | float
    peak_dps: float
    max_s: float = 1.5  # big turns go faster rather than last longer (main sequence)
    dur_s: float = 0.0  # set by _compose: how long the move took


def _compose(segments: list[_Segment], t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Chain min-jerk moves: each segment starts where the previous one was at t0."""
    segments = sorted(segments, key=lambda s: s.t0_s)
    n = len(t)
    yaw = np.zeros(n)
    pitch = np.zeros(n)
    first = segments[0]
    y0, p0 = float(first.yaw[0]), float(np.broadcast_to(first.pitch, (n,))[0])
    for k, seg in enumerate(segments):
        i0 = int(np.searchsorted(t, seg.t0_s))
        i1 = int(np.searchsorted(t, segments[k + 1].t0_s)) if k + 1 < len(segments) else n
        if i0 >= i1:
            continue
        if i0 > 0 and k > 0:
            y0, p0 = float(yaw[i0 - 1]), float(pitch[i0 - 1])
        ty = seg.yaw[i0:i1]
        tp = np.broadcast_to(seg.pitch, (n,))[i0:i1]
        dy = _wrap(ty - y0)
        amp = max(abs(float(dy[0])), abs(float(tp[0] - p0)))
        dur = min(seg.max_s, max(0.2, 1.875 * amp / (seg.peak_dps * DEG)))
        seg.dur_s = dur
        s = minimum_jerk((t[i0:i1] - t[i0]) / dur)
        yaw[i0:i1] = y0 + dy * s
        pitch[i0:i1] = p0 + (tp - p0) * s
    return yaw, pitch


def _activity_pitch(activity: str, seated: bool) -> float:
    return {
        "laptop": -30.0,
        "phone": -42.0,
        "talk": -4.0,
        "idle": -6.0,
        "walk": -10.0,
    }.get(activity, -8.0) * DEG + (0.0 if seated else 0.03)


def build_motion(
    plan: PersonPlan,
    tl: Timeline,
    companions_xy: list[np.ndarray],
    rng: np.random.Generator,
    prof: Profile = PAPER,
) -> PersonMotion:
    t = tl.t_s
    n = len(t)
    xy = tl.people_xy_m[plan.person_id]
    ev = tl.events.get(plan.person_id, PersonEvents())
    head_z = (1.17 if plan.seated else 1.58) * plan.look.height_m / 1.7
    d = tl.robot_xy_m - xy
    to_robot = np.arctan2(d[:, 1], d[:, 0])
    dist = np.hypot(d[:, 0], d[:, 1])
    pitch_robot = np.arctan2(CAMERA_HEIGHT_M - head_z, np.maximum(dist, 0.3))

    # --- torso yaw: walkers face where they walk; posture changes rotate it
    body = np.full(n, plan.body_yaw_rad)
    if plan.walking:
        vxy = np.gradient(xy, axis=0) * FPS
        moving = np.hypot(vxy[:, 0], vxy[:, 1]) > 0.05
        heading = np.arctan2(vxy[:, 1], vxy[:, 0])
        body = np.where(moving, heading, np.nan)
        body = _ffill(body, plan.body_yaw_rad)
        body = np.unwrap(body)
    cue_t = ev.t_cue_s
    if plan.cue == "posture-change" and np.isfinite(cue_t) and not np.isfinite(ev.t_leave_s):
        # interact: turn the torso toward the robot; donot: turn it away
        goal_rel = 0.0 if plan.intent == "interact" else float(rng.choice((-1, 1))) * 1.3
        start = float(body[min(n - 1, int(cue_t * FPS))])
        goal = float(to_robot[min(n - 1, int(cue_t * FPS))]) + goal_rel
        s = minimum_jerk((t - cue_t) / 1.3)
        body = body + _wrap(goal - start) * s
    lean = np.zeros(n)
    if plan.intent == "interact" and np.isfinite(cue_t):
        lean += 0.12 * minimum_jerk((t - cue_t) / 1.2) if plan.seated else 0.0
    if np.isfinite(ev.t_disposal_s):
        lean += 0.25 * (
            minimum_jerk((t - ev.t_disposal_s) / 0.7)
            - minimum_jerk((t - ev.t_disposal_s - 1.6) / 0.7)
        )

    def rel(r: float) -> np.ndarray:
        return np.asarray(body + r)

    # --- head: the activity baseline, then the intent's events
    base_pitch = _activity_pitch(plan.activity, plan.seated)
    segs: list[_Segment] = [_Segment(0.0, rel(float(rng.uniform(-0.1, 0.1))), base_pitch, 90.0)]
    t_busy_end = ev.t_gaze_s if np.isfinite(ev.t_gaze_s) else t[-1] + 1
    segs += _distractions(plan, t, body, to_robot, companions_xy, xy, t_busy_end, rng)
    home = _Segment(0.0, rel(float(rng.uniform(-0.08, 0.08))), base_pitch, 0.0)
    if prof.hard_negatives:
        segs = _with_hard_negatives(
            segs, ev.t_gaze_s, body, to_robot, base_pitch, xy, companions_xy, rng
        )
    gaze: _Segment | None = None
    if np.isfinite(ev.t_gaze_s):
        tg = ev.t_gaze_s
        segs = [s for s in segs if s.t0_s < tg - 0.05]
        # log-uniform (paper: 60-220 deg/s, hard: 35-90, nearer the real turns):
        # unhurried turns as often as quick ones
        speed = float(np.exp(rng.uniform(*prof.gaze_speed_log_dps)))
        gaze = _Segment(tg, to_robot, pitch_robot, speed, 1.0)
        segs.append(gaze)
        _compose(segs, t)  # sets gaze.dur_s: later moves do not change where it starts
        arrived = tg + gaze.dur_s
        hold = float(rng.uniform(0.3, 1.2))  # the paper's glance: 0.7 s between the two peaks
        # A glance fixes the robot before the head goes back: the return never starts
        # before the turn has arrived (a return at tg + hold alone cut 1 s turns short,
        # ending them 20-50 deg from the camera).
        back_earliest = max(tg + hold, arrived + MIN_FIXATION_S)
        tc = ev.t_cue_s if np.isfinite(cue_t) else t[-1] + 1
        if plan.intent == "donot":
            back = min(back_earliest, tc - 0.1)
            if back > tg + 0.3:
                segs.append(_Segment(back, home.yaw, base_pitch, float(rng.uniform(70, 200))))
            if np.isfinite(cue_t) and plan.cue == "look-away":
                away = to_robot + float(rng.choice((-1, 1))) * float(rng.uniform(1.1, 1.6))
                segs.append(_Segment(tc, away, -0.05, float(rng.uniform(80, 200))))
            elif np.isfinite(cue_t):
                segs.append(_Segment(tc, home.yaw, base_pitch - 0.08, 90.0))
        elif rng.random() < 0.3 and tc - back_earliest > 1.0:
            # a first glance, back to the activity, then the sustained look
            back = back_earliest
            segs.append(_Segment(back, home.yaw, base_pitch, float(rng.uniform(80, 200))))
            segs.append(_Segment(max(back + 0.5, tc - 0.8), to_robot, pitch_robot, 150.0))
    yaw, pitch = _compose(segs, t)
    body = trunk_following(yaw, body)
    t_turn = gaze.t0_s + 0.5 * gaze.dur_s if gaze is not None else math.nan
    # some people fidget more than others (the real clips: 1-2.5x from person to person)
    busy = np.where(np.abs(_wrap(yaw - to_robot)) < 0.25, 0.4, 1.0) * _fidget(rng)
    yaw = yaw + 2.2 * DEG * busy * _smooth_noise(rng, n, 4.0)
    pitch = pitch + 2.0 * DEG * busy * _smooth_noise(rng, n, 3.0)
    if plan.activity in ("laptop", "phone"):
        pitch = pitch + 1.2 * DEG * busy * _smooth_noise(rng, n, 1.5)
    roll = 3.0 * DEG * _smooth_noise(rng, n, 8.0) + float(rng.normal(0, 3)) * DEG
    if prof.hard_negatives:
        g_yaw, g_pitch, g_roll = hard_negatives.gestures(t, plan.activity, rng)
        yaw, pitch, roll = yaw + g_yaw, pitch + g_pitch, roll + g_roll
    # the neck limits the head's yaw relative to the torso
    yaw = body + np.clip(_wrap(yaw - body), -MAX_HEAD_REL, MAX_HEAD_REL)
    arms = _arms(plan, ev, t, rng)
    gait = np.zeros(n)
    if plan.walking or np.isfinite(ev.t_leave_s):
        speed = np.hypot(*np.gradient(xy, axis=0).T) * FPS
        gait = np.cumsum(2 * np.pi * 1.8 * np.clip(speed / 1.0, 0, 1.3) / FPS)
    return PersonMotion(plan, xy, body, yaw, pitch, roll, lean, arms, gait, ev, t_turn)


def _with_hard_negatives(
    segs: list[_Segment],
    t_gaze_s: float,
    body: np.ndarray,
    to_robot: np.ndarray,
    base_pitch: float,
    xy: np.ndarray,
    companions_xy: list[np.ndarray],
    rng: np.random.Generator,
) -> list[_Segment]:
    """The hard profile's moves before the gaze shift (sim/hard_negatives.py)."""

    def seg(m: hard_negatives.Move) -> _Segment:
        return _Segment(m.t0_s, m.yaw_rad, m.pitch_rad, m.peak_dps, m.max_s)

    first = hard_negatives.facing_start(t_gaze_s, body, to_robot, base_pitch, rng)
    if first:
        return [seg(m) for m in first]
    comp = None
    if companions_xy:
        d = companions_xy[int(rng.integers(len(companions_xy)))] - xy
        comp = np.arctan2(d[:, 1], d[:, 0])
    pre = hard_negatives.before_shift(t_gaze_s, body, to_robot, base_pitch, comp, rng)
    if not pre:
        return segs
    return [s for s in segs if s.t0_s < pre[0].t0_s - 0.3] + [seg(m) for m in pre]


def trunk_following(head_yaw: np.ndarray, body: np.ndarray) -> np.ndarray:
    """The torso turned by as much as a head move goes beyond the neck's range.

    Someone who glances at a robot behind their shoulder (a walker passing it, a seated
    companion facing away) turns the trunk too; a neck that stopped at its limit left
    those gaze shifts 20-95 deg short of the camera. Both arrays are continuous in time
    (not wrapped), so the head's path relative to the torso is too: taken from the
    first frame's branch, its part beyond +-MAX_HEAD_REL is the trunk's turn.
    """
    rel = head_yaw - body
    rel = rel - 2 * np.pi * np.round(rel[0] / (2 * np.pi))
    return np.asarray(body + rel - np.clip(rel, -MAX_HEAD_REL, MAX_HEAD_REL))


def _fidget(rng: np.random.Generator) -> float:
    return float(np.clip(np.exp(rng.normal(0.0, 0.4)), 0.5, 2.5))


def _ffill(a: np.ndarray, first: float) -> np.ndarray:
    out = a.copy()
    last = first
    for i in range(len(out)):
        if np.isnan(out[i]):
            out[i] = last
        else:
            last = out[i]
    return out


_GAPS_S = {"talk": (1.5, 4.0), "idle": (2.5, 6.0), "walk": (3.0, 8.0)}
_P_NOD = {"talk": 0.25, "walk": 0.3}  # else half of the moves are slow nods


def _distractions(
    plan: PersonPlan,
    t: np.ndarray,
    body: np.ndarray,
    to_robot: np.ndarray,
    companions_xy: list[np.ndarray],
    xy: np.ndarray,
    until_s: float,
    rng: np.random.Generator,
) -> list[_Segment]:
    """Head turns for other reasons (hard negatives): talking to a companion, looking
    around the room, a short look up from the laptop, a look aside while walking; and
    slow nods (the head drifting down to the screen or up from it, sitting back), which
    real footage is full of and which are no gaze shift."""
    out: list[_Segment] = []
    base_pitch = _activity_pitch(plan.activity, plan.seated)
    act = plan.activity
    # Seconds between one turn's return and the next turn. People in a cafe mostly rest
    # on their activity (the paper's negatives are "resting state" clips): a laptop user
    # moves every 4-10 s, a talker looks at the friend for seconds at a time.
    gap = _GAPS_S.get(act, (4.0, 10.0))
    ts = float(rng.uniform(0.3, gap[1]))
    end = min(float(t[-1]), until_s - 0.3)
    while ts < end:
        back_dps = 80.0
        if rng.random() < _P_NOD.get(act, 0.5):
            nod = float(rng.uniform(0.2, 0.45)) * float(rng.choice((-1, 1)))
            yaw = body + float(rng.uniform(-0.12, 0.12))
            back_dps = float(rng.uniform(15, 50))
            out.append(_Segment(ts, yaw, base_pitch + nod, back_dps, 2.0))
            hold = float(rng.uniform(1.0, 4.0))
        elif act == "talk" and companions_xy:
            c = companions_xy[int(rng.integers(len(companions_xy)))]
            d = c - xy
            out.append(
                _Segment(ts, np.arctan2(d[:, 1], d[:, 0]), -0.05, float(rng.uniform(60, 150)))
            )
            hold = float(rng.uniform(1.5, 5.0))
        else:
            r = float(rng.uniform(0.5, 1.2)) * float(rng.choice((-1, 1)))
            target = body + (r if act in ("idle", "talk") else 0.45 * r)
            # a turn for another reason never ends facing the robot
            close = np.abs(_wrap(target - to_robot)) < 0.6
            target = np.where(close, target + np.sign(r) * 0.7, target)
            p = -0.05 if act in ("idle", "talk", "walk") else base_pitch + 0.25
            out.append(_Segment(ts, target, p, float(rng.uniform(40, 130))))
            hold = float(rng.uniform(0.6, 2.0))
        back_t = ts + hold
        if back_t < end:
            back = body + float(rng.uniform(-0.1, 0.1))
            out.append(_Segment(back_t, back, base_pitch, back_dps, 2.0))
        ts = back_t + float(rng.uniform(*gap))
    return out


# Arm poses: (elbow, wrist) offsets from the shoulder in metres (forward, outward, up).
_POSES = {
    "rest_standing": ((0.02, 0.03, -0.28), (0.05, 0.04, -0.54)),
    "rest_seated": ((0.06, 0.03, -0.26), (0.30, -0.05, -0.30)),
    "laptop": ((0.08, 0.04, -0.25), (0.34, -0.08, -0.22)),
    "phone": ((0.10, 0.0, -0.25), (0.28, -0.12, -0.05)),
    "wave": ((0.06, 0.26, 0.02), (0.06, 0.30, 0.32)),
    "reach": ((0.26, 0.0, -0.10), (0.54, -0.02, -0.16)),
}


def _arms(
    plan: PersonPlan, ev: PersonEvents, t: np.ndarray, rng: np.random.Generator
) -> np.ndarray:
    n = len(t)
    rest = "rest_seated" if plan.seated else "rest_standing"
    both = {"laptop": "laptop"}.get(plan.activity, rest)
    modes = [[both] * n, [both] * n]
    if plan.activity == "phone":
        modes[1] = ["phone"] * n
    side = int(rng.integers(2))
    if plan.cue == "wave" and np.isfinite(ev.t_cue_s):
        i0, i1 = int(ev.t_cue_s * FPS), int((ev.t_cue_s + rng.uniform(1.2, 2.8)) * FPS)
        modes[side][i0:i1] = ["wave"] * len(modes[side][i0:i1])
    if plan.intent == "interact" and np.isfinite(ev.t_cue_s) and plan.activity == "phone":
        i0 = int(ev.t_cue_s * FPS)
        modes[1][i0:] = [rest] * len(modes[1][i0:])
    if np.isfinite(ev.t_disposal_s):
        i0, i1 = int(ev.t_disposal_s * FPS), int((ev.t_disposal_s + 1.6) * FPS)
        modes[1 - side][i0:i1] = ["reach"] * len(modes[1 - side][i0:i1])
    arms = np.zeros((n, 2, 2, 3))
    for a in range(2):
        arms[:, a] = np.array([_POSES[m] for m in modes[a]])
        wave = np.array([m == "wave" for m in modes[a]])
        typing = np.array([m == "laptop" for m in modes[a]])
        arms[:, a] = gaussian_filter1d(arms[:, a], 2.5, axis=0, mode="nearest")
        arms[wave, a, 1, 1] += 0.11 * np.sin(2 * np.pi * 2.3 * t[wave])
        arms[wave, a, 0, 1] += 0.04 * np.sin(2 * np.pi * 2.3 * t[wave])
        arms[typing, a, 1, :] += 0.01 * rng.normal(size=(int(typing.sum()), 3))
    if plan.walking:
        speed = np.ones(n)
        swing = 0.12 * np.sin(np.cumsum(2 * np.pi * 0.9 * speed / FPS))
        arms[:, 0, 1, 0] += swing
        arms[:, 1, 1, 0] -= swing
        arms[:, 0, 0, 0] += 0.4 * swing
        arms[:, 1, 0, 0] -= 0.4 * swing
    return arms
