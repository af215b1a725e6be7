"""The simulator's ``hard`` profile against mediapipe on the real clips (issue 14).

The real figures are ``bench/pose_noise_real.json``, written by
``python -m bench.bench_pose_noise --cache-dir ... --out bench/pose_noise_real.json``
from the nine clips of ../shared/realdata; the same statistics are computed here on
simulated keypoints (bench.bench_pose_noise.measure_episodes), so no footage is needed.
"""

from __future__ import annotations

import json
import math
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from bench.bench_pose_noise import HEAD, measure_episodes
from tests.sim_glances import REAL_TURN_ENDS_DEG, glance_ends_deg

from readtheroom.errors import ConfigError
from readtheroom.records import KP
from readtheroom.sim import SimConfig, plan_dataset, simulate_episode
from readtheroom.sim.hard_negatives import gestures
from readtheroom.sim.noise import add_noise
from readtheroom.sim.profiles import HARD

REAL = json.loads((Path(__file__).parents[1] / "bench" / "pose_noise_real.json").read_text())
# Tolerances. Jitter: the simulated median step of each head keypoint on a still frontal
# head within 30 % of mediapipe's (the real clips range over 0.0024-0.0055 from one
# person to the next), the torso length's within 40 %.
JITTER_TOL = 0.30
TORSO_TOL = 0.40
N_EPISODES = 16


@pytest.fixture(scope="module")
def hard() -> list[Any]:
    return [simulate_episode(p) for p in plan_dataset(SimConfig(profile="hard"))[:N_EPISODES]]


@pytest.fixture(scope="module")
def paper() -> list[Any]:
    return [simulate_episode(p) for p in plan_dataset(SimConfig())[:N_EPISODES]]


@pytest.fixture(scope="module")
def hard_stats(hard: list[Any]) -> dict[str, Any]:
    return measure_episodes(hard)


def _jitter_ok(stats: dict[str, Any]) -> bool:
    sim, real = stats["jitter"]["median"], REAL["jitter"]["median"]
    head = all(abs(sim[k] / real[k] - 1) <= JITTER_TOL for k in HEAD)
    return head and abs(sim["torso_length"] / real["torso_length"] - 1) <= TORSO_TOL


def test_hard_noise_matches_mediapipe(hard_stats: dict[str, Any]) -> None:
    assert hard_stats["jitter"]["steps"] > 300
    assert _jitter_ok(hard_stats), (hard_stats["jitter"], REAL["jitter"])
    # confidence says nothing about occlusion: every head keypoint about 0.999 (the real
    # clips: 5th percentile 0.98 for face, ears, shoulders)
    for group in ("face", "ears", "shoulders"):
        assert hard_stats["confidence"][group][0] >= REAL["confidence"][group][0] - 0.02
        assert hard_stats["confidence"][group][1] >= 0.99
    # hidden hips: a low 5th percentile, as on the real clips (0.14)
    assert hard_stats["confidence"]["hips"][0] < 0.5
    # head keypoints are reported (real: 0.07 % missing; here also heads leaving the
    # image up close)
    assert hard_stats["head_keypoint_missing_frac"] < 0.03


def test_paper_profile_is_not_mediapipe(paper: list[Any]) -> None:
    """The statistics can fail: the paper profile's confidence follows occlusion."""
    stats = measure_episodes(paper)
    assert stats["confidence"]["ears"][0] < 0.5
    assert stats["head_keypoint_missing_frac"] > 0.03


def test_mirror_flips_come_with_back_views(hard: list[Any]) -> None:
    """Real: 8.5 left/right swaps per 100 s of back view, none from the front."""
    pr = next(p for sim in hard for p in sim.projected if np.isfinite(p.xy_px).all())
    n = len(pr.face_facing)

    def dx(xy: np.ndarray) -> np.ndarray:
        return np.asarray(xy[:, KP["left_shoulder"], 0] - xy[:, KP["right_shoulder"], 0])

    truth = dx(pr.xy_px)
    rates = {}
    for facing in (-1.0, 1.0):
        view = replace(pr, face_facing=np.full(n, facing))
        swaps = 0
        for seed in range(8):
            nk = add_noise(view, np.random.default_rng(seed), HARD)
            got = dx(nk.xy_px)
            mirrored = np.isfinite(got) & (np.sign(got) != np.sign(truth)) & nk.present
            # where the shoulders are well apart (side views swap by jitter alone)
            mirrored &= np.abs(truth) > 10
            swaps += int((np.diff(mirrored.astype(int)) == 1).sum())
        rates[facing] = 100 * swaps / (8 * n / 15.0)
    assert rates[1.0] == 0.0
    # mirrors per 100 s of back view: HARD.mirror_per_s, within a factor 2 (few events)
    assert 0.5 * 100 * HARD.mirror_per_s <= rates[-1.0] <= 2 * 100 * HARD.mirror_per_s


def test_gaze_shifts_are_as_slow_as_real_turns(hard_stats: dict[str, Any]) -> None:
    """Real turns toward the camera peak at 48-89 deg/s (10th-90th percentile); the
    paper profile's at 73-346. Measured the same way (yaw estimate from keypoints)."""
    sim = hard_stats["gaze_shifts"]
    real = REAL["turns_toward_camera"]
    assert sim["turns"] >= 10
    assert sim["peak_speed_dps"][1] < 2.0 * real["peak_speed_dps"][1]
    assert sim["rise_10_90_s"][1] >= 0.5 * real["rise_10_90_s"][1]


def _off_robot_deg(sim: Any, m: Any) -> np.ndarray:
    d = sim.timeline.robot_xy_m - m.xy_m
    bearing = np.arctan2(d[:, 1], d[:, 0])
    return np.asarray(np.degrees(np.abs((m.head_yaw_rad - bearing + np.pi) % (2 * np.pi) - np.pi)))


def _preamble_at(sim: Any, person_id: int, t_s: float) -> set[str]:
    a = sim.annotations
    rows = a[(a["person_id"] == person_id) & (a["t_start_s"] <= t_s) & (a["t_end_s"] > t_s)]
    return set(rows["preamble"])


def test_hard_glances_end_facing_the_camera(hard: list[Any]) -> None:
    """As frontal at their end as the real turns toward the camera (the paper profile:
    tests/test_sim_behaviour.py), slow turns included."""
    ends, behind = glance_ends_deg(hard)
    assert len(ends) > 20 and behind >= 3
    assert max(ends) <= max(REAL_TURN_ENDS_DEG), sorted(ends)[-5:]
    assert np.median(ends) <= np.median(REAL_TURN_ENDS_DEG)


def test_turn_away_is_negative_turn_toward_is_positive(hard: list[Any]) -> None:
    away, toward = 0, 0
    for sim in hard:
        for m in sim.motions:
            if not math.isfinite(m.t_gaze_turn_s):
                continue
            off = _off_robot_deg(sim, m)
            tg = m.events.t_gaze_s
            # the gaze-shift interval holds a turn toward the camera
            pre = _preamble_at(sim, m.plan.person_id, m.t_gaze_turn_s)
            assert pre == {"gaze-shift"}
            i0, i1 = int(tg * 15), min(len(off) - 1, int((2 * m.t_gaze_turn_s - tg) * 15) + 1)
            if off[i0] - off[i1] > 10:
                toward += 1
            # people facing the camera first, then turning away before they notice it
            if off[0] < 25 and tg > 1.5:
                before = off[: int(tg * 15)]
                rise = np.flatnonzero(before > 30)
                if len(rise):
                    t_away = rise[0] / 15.0
                    assert "gaze-shift" not in _preamble_at(sim, m.plan.person_id, t_away)
                    away += 1
    assert toward >= 10
    assert away >= 2


def _busy_before(sims: list[Any]) -> float:
    """Share of the paper's negatives (the 2 s before a gaze-shift interval) in which
    the head turns or pitches faster than 30 deg/s (the ground truth)."""
    busy = []
    for sim in sims:
        a = sim.annotations[sim.annotations["annotator"] == "merged"]
        for m in sim.motions:
            rows = a[(a["person_id"] == m.plan.person_id) & (a["preamble"] == "gaze-shift")]
            if not len(rows):
                continue
            t0 = float(rows["t_start_s"].iloc[0])
            if t0 < 2.0:
                continue
            i = slice(int((t0 - 2.0) * 15), int(t0 * 15))
            yaw = np.degrees(np.abs(np.gradient(np.unwrap(m.head_yaw_rad)))) * 15
            pitch = np.degrees(np.abs(np.gradient(m.head_pitch_rad))) * 15
            busy.append(max(yaw[i].max(), pitch[i].max()) > 30)
    return float(np.mean(busy))


def test_the_papers_negatives_are_hard(hard: list[Any], paper: list[Any]) -> None:
    assert _busy_before(hard) > _busy_before(paper) + 0.2


def test_gestures_roll_and_talk() -> None:
    t = np.arange(300) / 15.0
    _, pitch, roll = gestures(t, "talk", np.random.default_rng(3))
    assert np.degrees(np.abs(roll)).max() > 6  # a held tilt
    assert np.degrees(np.abs(pitch)).max() > 1.5  # talking-head nods
    assert (np.abs(np.diff(np.sign(pitch[pitch != 0]))) > 0).sum() > 4  # oscillating


def test_profile_option() -> None:
    assert SimConfig().profile == "paper"
    with pytest.raises(ConfigError, match="--profile"):
        SimConfig(profile="harder")


def test_cli_profile(tmp_path: Path) -> None:
    from readtheroom.cli.main import build_parser, main
    from readtheroom.sim.profiles import PROFILES

    parser = build_parser()
    sub = next(a for a in parser._actions if a.dest == "command")
    action = sub.choices["simulate"]._option_string_actions["--profile"]
    assert tuple(action.choices) == tuple(PROFILES)
    out = tmp_path / "sim"
    flags = ["--episodes", "2", "--days", "1", "--keypoints-only", "--jobs", "1"]
    rc = main(["simulate", "--out", str(out), *flags, "--profile", "hard"])
    assert rc == 0
    manifest = json.loads((out / "dataset.json").read_text())
    assert manifest["simulator"]["profile"] == "hard"
    with pytest.raises(SystemExit) as err:
        main(["simulate", "--out", str(out), "--profile", "harder"])
    assert err.value.code == 2
