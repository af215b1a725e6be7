"""The episode's timeline: the robot's drive, where everyone stands, and when each
interactant notices the robot, shows a cue and disposes.

The simulation is event-driven and runs frame by frame at 15 Hz, because the robot
and the people react to each other: a person's gaze shift fires when the robot comes
within that person's gaze distance; the robot stops near the main person, probes, and
after the main person's cue either closes in (interact) or turns away and leaves.
The start distance is chosen so the main person's decision lands where the plan puts
it in the episode (short episodes start with the robot already close).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from readtheroom.sim.scenario import FPS, EpisodePlan, PersonPlan

PROXEMIC_M = 1.2  # Hall's personal zone; the paper's proxemic-entry threshold
MAX_START_M = 5.2
CAMERA_HEIGHT_M = 1.0


@dataclass(frozen=True, slots=True)
class PersonEvents:
    t_gaze_s: float = math.nan  # gaze-shift preamble onset
    t_entry_s: float = math.nan  # robot entered 1.2 m (unaware people only)
    t_cue_s: float = math.nan  # the cue, which is also the decision timing
    t_disposal_s: float = math.nan  # start of the reach toward the robot
    t_leave_s: float = math.nan  # walks away (donot posture-change while walking)


@dataclass(frozen=True, slots=True)
class Timeline:
    t_s: np.ndarray  # (T,)
    robot_xy_m: np.ndarray  # (T, 2)
    robot_yaw_rad: np.ndarray  # (T,)
    cmd_linear_mps: np.ndarray  # (T,)
    cmd_angular_radps: np.ndarray  # (T,)
    people_xy_m: dict[int, np.ndarray]  # person_id -> (T, 2)
    events: dict[int, PersonEvents]


def _wrap(a: float) -> float:
    return (a + math.pi) % (2 * math.pi) - math.pi


def _start_distance(plan: EpisodePlan, lead_s: float) -> tuple[float, float, float]:
    """(start distance, seconds the robot waits, planned trigger time) for the main person."""
    main = plan.main
    trigger = PROXEMIC_M if main.intent == "unaware" else main.gaze_distance_m
    t_decide = max(0.9, min(plan.duration_s - 0.4, plan.decision_frac * plan.duration_s))
    t_trigger = max(0.3, t_decide - lead_s)
    # closing speed: the robot's (less its acceleration ramp) plus a walker's own
    bearing = float(plan.meta.get("bearing_rad", math.pi / 2))
    toward = (-math.cos(bearing), -math.sin(bearing))
    walker = main.velocity_mps[0] * toward[0] + main.velocity_mps[1] * toward[1]
    v = plan.robot_speed_mps * 0.93 + max(0.0, walker)
    # at least 1.5 m: even the shortest episodes begin with the robot driving up
    d0 = max(1.5, trigger + 0.3, trigger + 0.05 + v * t_trigger)
    wait = 0.0
    if d0 > MAX_START_M:
        wait = (d0 - MAX_START_M) / v
        d0 = MAX_START_M
    return d0, wait, t_trigger


def simulate_timeline(plan: EpisodePlan, rng: np.random.Generator) -> Timeline:
    n = plan.n_frames
    dt = 1.0 / FPS
    t = np.arange(n) / FPS
    main = plan.main
    lead = {p.person_id: float(rng.uniform(0.7, 2.4)) for p in plan.people}
    follow = {p.person_id: float(rng.uniform(0.2, 1.4)) for p in plan.people}
    d0, wait_s, t_trigger = _start_distance(plan, lead[main.person_id])
    bearing = float(plan.meta.get("bearing_rad", math.pi / 2))
    main_xy = np.array([d0 * math.cos(bearing), d0 * math.sin(bearing)])
    pos: dict[int, np.ndarray] = {}
    vel: dict[int, np.ndarray] = {}
    for p in plan.people:
        base = main_xy if p.role != "bystander" else np.zeros(2)
        pos[p.person_id] = base + np.asarray(p.position_m, float)
        vel[p.person_id] = np.asarray(p.velocity_mps, float)
    interactants = [p for p in plan.people if p.interactant]
    ev: dict[int, dict[str, float]] = {p.person_id: {} for p in interactants}
    xy = np.zeros((n, 2))
    yaw = np.zeros(n)
    cmd_v = np.zeros(n)
    cmd_w = np.zeros(n)
    people_xy = {p.person_id: np.zeros((n, 2)) for p in plan.people}
    rx, ry = 0.0, 0.0
    th = bearing + float(rng.uniform(-0.15, 0.15))
    v_now, phase, phase_t = 0.0, ("wait" if wait_s > 0 else "approach"), 0.0
    turn_sign = float(rng.choice((-1.0, 1.0)))
    wobble = float(rng.uniform(0, 2 * math.pi))
    stop_m = min(
        plan.stop_distance_m, (main.gaze_distance_m - 0.12) if main.intent != "unaware" else 9.0
    )
    stop_m = max(0.55, stop_m)
    for i in range(n):
        ti = t[i]
        # --- people move
        for p in plan.people:
            e = ev.get(p.person_id, {})
            v = vel[p.person_id]
            if p.walking and p.intent == "interact" and "gaze" in e and ti > e["gaze"] + 0.6:
                v = v * max(0.0, 1.0 - (ti - e["gaze"] - 0.6) / 0.8)  # slows down and stops
            if "leave" in e and ti >= e["leave"]:
                away = pos[p.person_id] - np.array([rx, ry])
                v = 0.9 * away / max(1e-6, float(np.linalg.norm(away)))
            vel[p.person_id] = v if p.walking or "leave" in e else vel[p.person_id]
            pos[p.person_id] = pos[p.person_id] + v * dt
            people_xy[p.person_id][i] = pos[p.person_id]
        # --- events of interactants
        for p in interactants:
            e = ev[p.person_id]
            r = float(np.hypot(*(pos[p.person_id] - (rx, ry))))
            late = p.role == "main" and ti >= t_trigger + 1.5 and r <= 3.0
            _events(
                p, e, r, ti, lead[p.person_id], follow[p.person_id], ev[main.person_id], late, rng
            )
        # --- robot
        me = ev[main.person_id]
        r_main = float(np.hypot(*(pos[main.person_id] - (rx, ry))))
        to_main = math.atan2(pos[main.person_id][1] - ry, pos[main.person_id][0] - rx)
        v_goal, w_goal = 0.0, 0.0
        if phase == "wait" and ti >= wait_s:
            phase = "approach"
        if phase == "approach":
            v_goal = plan.robot_speed_mps if r_main > stop_m else 0.0
            if r_main <= stop_m:
                phase = "hold"
        if phase in ("approach", "hold", "close") and "cue" in me and ti >= me["cue"] + 0.5:
            if main.intent == "interact" and phase != "close":
                phase, phase_t = "close", ti
            elif main.intent != "interact":
                phase, phase_t = "turn", ti
        if phase == "close":
            v_goal = 0.12 if r_main > 0.62 else 0.0
            done = max(
                (ev[p.person_id].get("disposal", math.inf) for p in interactants if p.disposed),
                default=me["cue"] + 2.0,
            )
            if ti >= done + 1.6:
                phase, phase_t = "turn", ti
        if phase in ("approach", "hold", "close"):
            w_goal = 1.6 * _wrap(to_main - th) + 0.06 * math.sin(0.9 * ti + wobble)
        if phase == "turn":
            w_goal = 0.8 * turn_sign
            if ti - phase_t > 2.2:
                phase = "drive"
        if phase == "drive":
            v_goal, w_goal = 0.3, 0.1 * turn_sign
        # a small base: accelerates at 0.5 m/s^2, brakes at 1 m/s^2, turns at most 0.9 rad/s
        v_now += float(np.clip(v_goal - v_now, -0.5 * dt * 2, 0.5 * dt))
        w_now = float(np.clip(w_goal, -0.9, 0.9))
        cmd_v[i], cmd_w[i] = v_now, w_now
        xy[i] = (rx, ry)
        yaw[i] = th
        th += w_now * dt
        rx += v_now * math.cos(th) * dt
        ry += v_now * math.sin(th) * dt
    events = {
        pid: PersonEvents(
            t_gaze_s=e.get("gaze", math.nan),
            t_entry_s=e.get("entry", math.nan),
            t_cue_s=e.get("cue", math.nan),
            t_disposal_s=e.get("disposal", math.nan),
            t_leave_s=e.get("leave", math.nan),
        )
        for pid, e in ev.items()
    }
    return Timeline(t, xy, yaw, cmd_v, cmd_w, people_xy, events)


def _events(
    p: PersonPlan,
    e: dict[str, float],
    r_m: float,
    t_s: float,
    lead_s: float,
    follow_s: float,
    main_ev: dict[str, float],
    late: bool,
    rng: np.random.Generator,
) -> None:
    if p.intent == "unaware":
        if "entry" not in e and r_m <= PROXEMIC_M:
            e["entry"] = t_s
        if "entry" in e and "cue" not in e and t_s >= e["entry"] + lead_s:
            e["cue"] = t_s
        return
    if "gaze" not in e:
        near = r_m <= p.gaze_distance_m
        # A companion may notice because the friend looked (follow_s after them).
        social = p.role != "main" and "gaze" in main_ev and t_s >= main_ev["gaze"] + follow_s + 1.0
        if near or social or late:
            e["gaze"] = t_s
        return
    if "cue" not in e and t_s >= e["gaze"] + lead_s:
        e["cue"] = t_s
        if p.disposed:
            e["disposal"] = t_s + float(rng.uniform(1.0, 2.6))
        if p.intent == "donot" and p.cue == "posture-change" and p.walking:
            e["leave"] = t_s + 0.3
