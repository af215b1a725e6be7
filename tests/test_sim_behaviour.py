"""Behaviour and geometry of the simulator, on the noise-free motion."""

from __future__ import annotations

import math

import numpy as np
import pytest
from tests.sim_glances import REAL_TURN_ENDS_DEG, glance_ends_deg

from readtheroom.errors import ConfigError
from readtheroom.records import KP
from readtheroom.sim import SimConfig, plan_dataset, simulate_episode
from readtheroom.sim.behaviour import MAX_HEAD_REL, minimum_jerk, trunk_following
from readtheroom.sim.body import FX_PX


@pytest.fixture(scope="module")
def episodes() -> list:  # type: ignore[type-arg]
    return [simulate_episode(p) for p in plan_dataset(SimConfig())[:25]]


def test_minimum_jerk_profile() -> None:
    tau = np.linspace(-0.5, 1.5, 201)
    s = minimum_jerk(tau)
    assert s[0] == 0.0 and s[-1] == 1.0
    assert (np.diff(s) >= 0).all()
    assert minimum_jerk(np.array([0.5]))[0] == pytest.approx(0.5)


def _yaw_rate_dps(m) -> np.ndarray:  # type: ignore[no-untyped-def]
    return np.degrees(np.abs(np.gradient(np.unwrap(m.head_yaw_rad)))) * 15.0


def test_gaze_shifts_are_fast_turns_toward_the_robot(episodes: list) -> None:  # type: ignore[type-arg]
    peaks, on_target = [], []
    for sim in episodes:
        for m in sim.motions:
            t_g = m.events.t_gaze_s
            if not math.isfinite(t_g):
                continue
            i0 = int(t_g * 15)
            win = slice(i0, min(len(m.head_yaw_rad), i0 + 15))
            rate = _yaw_rate_dps(m)[win]
            if len(rate) < 10:
                continue
            peaks.append(rate.max())
            # a second later a sustained look points at the robot (within the neck's limits)
            d = sim.timeline.robot_xy_m - m.xy_m
            bearing = np.arctan2(d[:, 1], d[:, 0])
            rel = (bearing - m.body_yaw_rad + np.pi) % (2 * np.pi) - np.pi
            i1 = i0 + len(rate) - 1
            cue = m.events.t_cue_s
            sustained = m.plan.intent == "interact" and not (t_g + 0.3 < cue < t_g + 1.1)
            if sustained and abs(rel[i1]) < np.radians(80) and len(rate) == 15:
                off = (m.head_yaw_rad[i1] - bearing[i1] + np.pi) % (2 * np.pi) - np.pi
                on_target.append(abs(off) < np.radians(20))
    # (some interactants glance first and look back at their activity before the long look)
    assert len(on_target) > 5 and np.mean(on_target) > 0.75
    peaks_a = np.array(peaks)
    assert len(peaks_a) > 15
    assert np.median(peaks_a) > 40  # small turns (pitch-dominated) have low yaw rates
    assert peaks_a.max() < 320


def test_glances_at_the_robot_end_facing_its_camera(episodes: list) -> None:  # type: ignore[type-arg]
    """A gaze shift toward the robot ends as frontal as the real turns toward the camera
    (bench/pose_noise_real.json), also for people with the robot behind their shoulder:
    a neck stopped at its limit, or a return started before the turn arrived, left a
    quarter of them 30-70 deg away (session 5: p75 23.8 deg, p90 48.2 deg)."""
    ends, behind = glance_ends_deg(episodes)
    assert len(ends) > 30 and behind >= 5
    assert max(ends) <= max(REAL_TURN_ENDS_DEG), sorted(ends)[-5:]
    assert np.median(ends) <= np.median(REAL_TURN_ENDS_DEG)


def test_the_trunk_turns_when_the_head_runs_out_of_neck() -> None:
    body = np.zeros(40)
    head = np.radians(np.linspace(0.0, 200.0, 40))  # a path past the back, unwrapped
    trunk = trunk_following(head, body)
    assert np.allclose(trunk[head <= MAX_HEAD_REL], 0.0)
    assert np.allclose(head - trunk, np.minimum(head, MAX_HEAD_REL))
    assert np.abs(np.diff(trunk)).max() < np.radians(6)  # no jump at 180 deg
    # the head's yaw on another branch (2 pi away, the same directions): the same turn
    assert np.allclose(trunk_following(head + 2 * np.pi, body), trunk)


def test_hard_negative_head_turns_exist(episodes: list) -> None:  # type: ignore[type-arg]
    """Head turns well away from any gaze shift, e.g. talking or looking around."""
    n_frames = 0
    for sim in episodes:
        for m in sim.motions:
            rate = _yaw_rate_dps(m)
            t = np.arange(len(rate)) / 15.0
            quiet = np.ones(len(rate), bool)
            if math.isfinite(m.events.t_gaze_s):
                quiet &= t < m.events.t_gaze_s - 1.0
            n_frames += int(((rate > 40) & quiet).sum())
    assert n_frames > 50


def test_head_landmarks_follow_the_head(episodes: list) -> None:  # type: ignore[type-arg]
    sim = episodes[0]
    pr = sim.projected[0]
    # where the head is in view (near the image's edges Z-depth is not distance)
    seen = (np.abs(pr.head_xy_px[:, 0] - 320) < 150) & (pr.head_depth_m > 0.4)
    assert seen.sum() > 30
    xy = pr.xy_px[seen]
    z = pr.depth_m[seen][:, [KP["left_eye"], KP["right_eye"]]].mean(1)
    eye_gap = np.linalg.norm(xy[:, KP["left_eye"]] - xy[:, KP["right_eye"]], axis=-1)
    # 6.4 cm between the eyes, at most, foreshortened by the turn
    assert (eye_gap <= FX_PX * 0.064 / z * 1.1 + 1.0).all()
    frontal = pr.face_facing[seen] > 0.9
    if frontal.any():
        assert np.allclose(eye_gap[frontal], FX_PX * 0.064 / z[frontal], rtol=0.3)
    # the ear on the far side of a turned head faces away from the camera
    turned = np.abs(pr.ear_facing[:, 0] - pr.ear_facing[:, 1]) > 1.0
    assert (np.minimum(pr.ear_facing[turned, 0], pr.ear_facing[turned, 1]) < 0).all()


def test_robot_turning_shifts_people(episodes: list) -> None:  # type: ignore[type-arg]
    """Turning left moves everything right in the image (ego-motion)."""
    corr = []
    for sim in episodes:
        w = sim.timeline.cmd_angular_radps
        x = sim.projected[0].torso_depth_m
        u = sim.projected[0].xy_px[:, KP["left_shoulder"], 0]
        ok = np.isfinite(u) & (x > 0.5)
        if ok.sum() > 30 and np.std(w[ok]) > 0.05:
            corr.append(np.corrcoef(w[ok][:-1], np.diff(u[ok]))[0, 1])
    assert len(corr) >= 3
    assert np.median(corr) > 0.3


def test_bad_options() -> None:
    with pytest.raises(ConfigError, match="--storage"):
        SimConfig(storage="ros3")
    with pytest.raises(ConfigError, match="--episodes"):
        SimConfig(episodes=0)
