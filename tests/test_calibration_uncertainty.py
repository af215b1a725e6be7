"""The ECE's resolution at a sample size, and ECE with each group held out."""

from __future__ import annotations

import numpy as np
import pytest

from readtheroom.decisions.calibration import choose_calibrator, expected_calibration_error
from readtheroom.decisions.calibration_uncertainty import ece_floor, leave_one_group_out
from readtheroom.errors import ConfigError


def test_floor_of_one_clip_is_its_distance_from_the_bin_rate() -> None:
    # Every answer 0.5, half the labels 1: the bin's rate is 0.5, so a sample of one
    # one-clip person always scores |y - 0.5| = 0.5.
    p, y = np.full(10, 0.5), np.tile([0.0, 1.0], 5)
    floor = ece_floor(p, y, np.arange(10), n_groups=1, n_boot=50)
    assert (floor.p05, floor.median, floor.p95) == (0.5, 0.5, 0.5)


def test_floor_grows_when_a_persons_clips_share_a_label() -> None:
    # The same 400 clips and labels; 100 clips per sample either way. Grouped in tens
    # that share a label, a sample holds 10 independent labels instead of 100.
    p = np.full(400, 0.5)
    y = np.repeat(np.tile([0.0, 1.0], 20), 10)
    alone = ece_floor(p, y, np.arange(400), n_groups=100, n_boot=300)
    grouped = ece_floor(p, y, np.arange(400) // 10, n_groups=10, n_boot=300)
    assert grouped.median > 2 * alone.median
    # and more people shrink it
    assert ece_floor(p, y, np.arange(400) // 10, n_groups=40, n_boot=300).median < grouped.median


def test_floor_is_zero_on_the_reference_when_every_label_is_in_its_own_bin() -> None:
    p = np.array([0.05, 0.05, 0.95, 0.95])
    y = np.array([0.0, 0.0, 1.0, 1.0])  # bin rates 0 and 1: the map is exact on every sample
    assert ece_floor(p, y, np.arange(4), n_groups=3, n_boot=20).p95 == 0.0


def test_leave_one_group_out_calibrates_each_group_without_it() -> None:
    rng = np.random.default_rng(0)
    p = rng.choice([0.0, 0.2, 0.4, 0.6, 0.8, 1.0], size=400)
    y = (rng.random(400) < 0.2 + 0.6 * p).astype(float)  # raw p overstates extremes
    days = np.repeat(np.arange(4), 100)
    held = leave_one_group_out(p, y, days)
    for d in range(4):
        rest = days != d
        expect = choose_calibrator(p[rest], y[rest], groups=days[rest]).calibrator
        np.testing.assert_allclose(held.q[days == d], expect.calibrate(p[days == d]))
    assert len(held.chosen) == 4
    assert held.ece == pytest.approx(expected_calibration_error(held.q, y))
    assert held.ece < held.ece_raw and held.brier < held.brier_raw


def test_leave_one_group_out_needs_two_groups() -> None:
    with pytest.raises(ConfigError, match="two groups"):
        leave_one_group_out([0.2, 0.8], [0.0, 1.0], ["d1", "d1"])
    with pytest.raises(ConfigError, match="one label and one group"):
        ece_floor([0.2, 0.8], [0.0, 1.0], ["a"], n_groups=1)
