"""Stage I features against hand-computed values; gaps, windows and the time grid."""

from __future__ import annotations

import math

import numpy as np
import pytest

import stage1_synth
from readtheroom.errors import StageOneError
from readtheroom.records import KP
from readtheroom.stage1 import (
    FEATURE_NAMES,
    VIEW_FEATURE_NAMES,
    GateConfig,
    head_features,
    window_features,
)
from readtheroom.stage1.features import fill_gaps, head_pixel_features, head_yaw_deg
from readtheroom.stage1.windows import resample_track, track_windows


def one_person() -> np.ndarray:
    xy = np.full((1, 17, 2), np.nan)
    pts = {
        "left_shoulder": (110, 200),
        "right_shoulder": (90, 200),
        "left_hip": (108, 240),
        "right_hip": (92, 240),
        "nose": (100, 150),
        "left_eye": (104, 146),
        "right_eye": (96, 146),
        "left_ear": (112, 150),
        "right_ear": (92, 152),
    }
    for name, p in pts.items():
        xy[0, KP[name]] = p
    return xy


def test_head_features_by_hand() -> None:
    f = head_features(one_person())[0]
    torso = 40.0  # shoulder midpoint (100, 200) to hip midpoint (100, 240)
    assert f[0] == pytest.approx(12 / torso)  # left ear - nose, x
    assert f[1] == pytest.approx(0.0)
    assert f[2] == pytest.approx(-8 / torso)  # right ear - nose
    assert f[3] == pytest.approx(2 / torso)
    assert f[4] == pytest.approx(8 / torso)  # eye separation
    assert f[5] == pytest.approx(math.hypot(20, -2) / torso)  # ear separation
    assert f[6] == pytest.approx(math.hypot(8, 2) / 12)  # min/max ear-to-nose length


def test_scale_invariance_and_recentring() -> None:
    xy = one_person()
    moved = xy * 2.5 + np.array([300.0, -40.0])
    np.testing.assert_allclose(head_features(moved), head_features(xy))


def test_missing_keypoints_are_per_feature() -> None:
    xy = one_person()
    xy[0, KP["right_ear"]] = np.nan
    f = head_features(xy)[0]
    assert np.isfinite(f[[0, 1, 4]]).all()  # left ear and eyes still usable
    assert np.isnan(f[[2, 3, 5, 6]]).all()


def test_low_confidence_counts_as_missing() -> None:
    xy = one_person()
    conf = np.full((1, 17), 0.9)
    conf[0, KP["left_eye"]] = 0.1
    assert np.isnan(head_features(xy, conf, min_conf=0.3)[0, 4])
    assert np.isfinite(head_features(xy, conf, min_conf=0.0)[0, 4])


def test_hip_fallbacks() -> None:
    xy = one_person()
    xy[0, KP["left_hip"]] = np.nan  # one hip: the other one is the hip point
    px = head_pixel_features(xy)[0]
    assert px[7] == pytest.approx(math.hypot(8, 40))
    xy[0, KP["right_hip"]] = np.nan  # no hips (close-up): 1.35 shoulder widths
    assert head_pixel_features(xy)[0, 7] == pytest.approx(1.35 * 20)


def test_bad_shape() -> None:
    with pytest.raises(StageOneError, match=r"\(N, 17, 2\)"):
        head_features(np.zeros((3, 13, 2)))


def test_window_features_by_hand() -> None:
    w = np.zeros((1, 4, 7))
    w[0, :, 0] = [0.0, 1.0, 3.0, 6.0]  # velocities 1, 2, 3
    w[0, :, 4] = [0.0, -1.0, -1.0, 1.0]  # velocities -1, 0, 2
    x = window_features(w)[0]
    assert len(x) == len(FEATURE_NAMES) == 21 + len(VIEW_FEATURE_NAMES)
    names = dict(zip(FEATURE_NAMES, x, strict=True))
    assert names["left_ear_nose_x_vel_max"] == 3.0
    assert names["left_ear_nose_x_vel_min"] == 1.0
    assert names["left_ear_nose_x_vel_std"] == pytest.approx(np.std([1, 2, 3]))
    assert names["eye_separation_vel_max"] == 2.0
    assert names["eye_separation_vel_min"] == -1.0
    assert names["ear_symmetry_vel_std"] == 0.0


def head_windows(yaw_deg: np.ndarray, pitch: np.ndarray, back: bool = False) -> np.ndarray:
    """(1, W, 7) head features of a head with ears 0.75 to each side of its centre and
    the nose 1.0 in front, at the given yaws; pitch is the ear-to-nose height."""
    th = np.radians(yaw_deg)
    side = -1.0 if back else 1.0  # seen from behind, the left ear is on the image's left
    le = side * 0.75 * np.cos(th)
    nose = np.sin(th)
    w = np.zeros((1, len(th), 7))
    w[0, :, 0], w[0, :, 2] = le - nose, -le - nose
    w[0, :, 1] = w[0, :, 3] = pitch
    w[0, :, 5] = np.abs(2 * le)
    return w


def test_head_yaw_estimate_and_its_direction_features() -> None:
    toward = np.r_[np.full(15, 40.0), np.linspace(40.0, 2.0, 5), np.full(10, 2.0)]
    flat = np.full(30, -0.3)
    w = np.concatenate((head_windows(toward, flat), head_windows(toward[::-1], flat)))
    assert head_yaw_deg(w[0])[[0, -1]] == pytest.approx([40.0, 2.0])
    names = [dict(zip(FEATURE_NAMES, x, strict=True)) for x in window_features(w)]
    assert names[0]["head_yaw_end_deg"] == pytest.approx(2.0)
    assert names[0]["head_yaw_turn_deg"] == pytest.approx(38.0)
    assert names[0]["head_yaw_fast_turn_deg"] == pytest.approx(38.0)  # 5 samples < 0.33 s
    assert names[1]["head_yaw_end_deg"] == pytest.approx(40.0)
    assert names[1]["head_yaw_turn_deg"] == pytest.approx(0.0)  # never above its end
    assert names[0]["pitch_excursion"] == pytest.approx(0.0)
    # seen from behind the same nose offset is a head turned away: 180 - yaw
    assert np.abs(head_yaw_deg(head_windows(np.array([5.0]), np.array([0.0]), back=True)[0])) == (
        pytest.approx([175.0])
    )


def test_a_mirrored_skeleton_is_not_a_turn() -> None:
    # seen from behind (yaw 170 deg), then the estimator swaps left and right in one
    # frame and the head reads 5 deg: no head turns 165 deg in 1/15 s
    back = head_windows(np.full(15, 10.0), np.full(15, -0.3), back=True)
    front = head_windows(np.full(15, 5.0), np.full(15, -0.3))
    x = dict(zip(FEATURE_NAMES, window_features(np.concatenate((back, front), 1))[0], strict=True))
    assert x["head_yaw_end_deg"] == pytest.approx(5.0)
    assert x["head_yaw_turn_deg"] == 0.0 and x["head_yaw_fast_turn_deg"] == 0.0


def test_pitch_features_measure_a_held_look_down() -> None:
    pitch = np.full(30, -0.3)
    pitch[5:20] = -0.7  # looked down for a second, then back
    row = window_features(head_windows(np.zeros(30), pitch))[0]
    x = dict(zip(FEATURE_NAMES, row, strict=True))
    assert x["pitch_excursion"] == pytest.approx(0.4)
    assert x["pitch_away_frac"] == pytest.approx(15 / 30)
    assert x["head_yaw_turn_deg"] == pytest.approx(0.0)


def test_window_torso_scaling_uses_the_median() -> None:
    w = np.zeros((1, 4, 8))
    w[0, :, 0] = [0.0, 2.0, 4.0, 6.0]
    w[0, :, 7] = [2.0, 2.0, 40.0, 2.0]  # one torso outlier: the median ignores it
    assert window_features(w)[0, 0] == pytest.approx(1.0)
    w[0, :, 7] = np.nan
    assert np.isnan(window_features(w)).all()  # no scale at all: invalid


def test_fill_gaps_interpolates_inside_and_holds_edges() -> None:
    w = np.array([[[np.nan], [1.0], [np.nan], [np.nan], [4.0], [np.nan]]])
    filled, valid = fill_gaps(w)
    np.testing.assert_allclose(filled[0, :, 0], [1, 1, 2, 3, 4, 4])
    assert valid[0, :, 0].tolist() == [False, True, False, False, True, False]


def test_window_validity_rules() -> None:
    rng = np.random.default_rng(0)
    w = rng.normal(size=(3, 30, 7))
    w[1, :20, 0] = np.nan  # feature 0 two-thirds missing: its stats are NaN, window kept
    w[2, :, [0, 1, 2, 3, 5]] = np.nan  # only two features left: invalid window
    x = window_features(w)
    assert np.isfinite(x[0]).all()
    assert np.isnan(x[1, [0, 7, 14]]).all() and np.isfinite(x[1, [1, 4]]).all()
    assert np.isnan(x[2]).all()
    with pytest.raises(StageOneError, match="shape"):
        window_features(np.zeros((2, 30, 5)))


def test_resample_passthrough_at_the_grid_rate() -> None:
    t = np.arange(45) / 15.0
    v = np.arange(45, dtype=float)[:, None]
    ks, out = resample_track(t, v, 15.0, 0.3)
    assert ks.tolist() == list(range(45))
    np.testing.assert_array_equal(out[:, 0], v[:, 0])


def test_resample_25fps_to_15fps_by_hand() -> None:
    t = np.arange(0, 1.0, 1 / 25.0)
    v = (10 * t)[:, None]  # linear: interpolation is exact
    ks, out = resample_track(t, v, 15.0, 0.3)
    assert ks[0] == 0 and ks[-1] == 14
    np.testing.assert_allclose(out[:, 0], 10 * ks / 15.0, atol=1e-12)


def test_resample_leaves_lost_track_gaps_empty() -> None:
    t = np.r_[np.arange(0, 1, 1 / 15), np.arange(2, 3, 1 / 15)]
    ks, out = resample_track(t, np.ones((len(t), 1)), 15.0, 0.3)
    gap = (ks > 14) & (ks < 30)
    assert np.isnan(out[gap]).all() and np.isfinite(out[~gap]).all()


def test_windows_are_defined_in_seconds() -> None:
    cfg = GateConfig()
    a = {tw.track_id: tw for tw in track_windows(stage1_synth.scene(15.0, jitter_px=0), cfg)}
    b = {tw.track_id: tw for tw in track_windows(stage1_synth.scene(25.0, jitter_px=0), cfg)}
    assert cfg.window_len == 30
    for tid in a:
        assert np.isnan(a[tid].X[:29]).all()  # no complete window before 2 s
        # same seconds, same grid: the 25 fps recording lands on the same 15 fps points
        assert a[tid].ks[-1] == b[tid].ks[-1] == 149
    # A window over person 1's turn: the smooth features agree after resampling.
    i = 3 * 15 + 10
    cols = [0, 1, 4, 7, 8, 11]  # left ear to nose and eye separation, max and min
    assert np.abs(a[1].X[i, cols]).max() > 0.02  # the turn is in there
    np.testing.assert_allclose(b[1].X[i, cols], a[1].X[i, cols], atol=0.01)
