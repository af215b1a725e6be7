"""The preamble gate: its rules, streaming equals batch, bad input."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

import stage1_synth
from readtheroom.errors import ConfigError, StageOneError
from readtheroom.formats.keypoints import observations_from_table
from readtheroom.records import TriggerKind
from readtheroom.stage1 import (
    GateConfig,
    GazeShiftDetector,
    PreambleGate,
    detect_events,
    distance_only_events,
    every_2s_calls,
    score_frames,
)
from readtheroom.stage1.windows import track_windows


class TurnScorer:
    """A stand-in detector: probability 1 when an ear-to-nose x velocity is large."""

    fps = 15.0
    window_s = 2.0

    def score_windows(self, x: np.ndarray) -> np.ndarray:
        v = np.nan_to_num(np.abs(x[:, [0, 2, 7, 9]]), nan=0.0).max(axis=1)
        return (v > 0.03).astype(float)


def stream(df: pd.DataFrame, detector: object, cfg: GateConfig) -> tuple[list, PreambleGate]:
    gate = PreambleGate(detector, cfg, recording="r")  # type: ignore[arg-type]
    events = []
    for fp in observations_from_table(df):
        events += gate.update(fp)
    return events, gate


def test_rules_on_a_scene() -> None:
    df = stage1_synth.scene()
    events = detect_events(df, TurnScorer(), GateConfig(), recording="r")
    by = {}
    for e in events:
        by.setdefault(e.track_id, []).append(e)
    # person 1 turns at 3 s (within 4 m): a gaze event, its window covering the turn;
    # the robot reaches 1.2 m at 7.2 s, long after that window: a proxemic event then
    g, p1 = by[1]
    assert g.kind is TriggerKind.GAZE and 3.0 <= g.t_trigger_s <= 3.6
    assert g.t_end_s - g.t_start_s == pytest.approx(2.0) and g.t_end_s == g.t_trigger_s
    assert p1.kind is TriggerKind.PROXEMIC and p1.t_trigger_s == pytest.approx(7.2, abs=0.07)
    # person 2 turns but stays at 5 m: excluded
    assert 2 not in by
    # person 3 never turns; the robot enters 1.2 m at 5 s: one proxemic event
    (p,) = by[3]
    assert p.kind is TriggerKind.PROXEMIC and p.t_trigger_s == pytest.approx(5.0, abs=0.07)
    assert p.t_start_s == p.t_trigger_s and p.t_end_s == pytest.approx(p.t_trigger_s + 2.0)
    assert p.score == 1.0 and p.distance_m <= 1.2
    assert len({e.event_id for e in events}) == len(events)


def test_proxemic_entry_suppressed_by_a_gaze_in_the_same_window() -> None:
    df = stage1_synth.scene()
    cfg = GateConfig(near_m=2.0)  # person 1 enters at 4 s, while the glance still fires
    evs = [e for e in detect_events(df, TurnScorer(), cfg) if e.track_id == 1]
    assert [e.kind for e in evs] == [TriggerKind.GAZE]


def test_far_threshold_is_configurable() -> None:
    df = stage1_synth.scene()
    evs = detect_events(df, TurnScorer(), GateConfig(far_m=6.0))
    assert any(e.track_id == 2 and e.kind is TriggerKind.GAZE for e in evs)


def test_merge_window() -> None:
    df = stage1_synth.scene()
    # person 2 turns away at 6 s and back at 7.5 s: with far_m 6 and merging off, the
    # run of positive windows becomes many events; with 1 s merging, one per run
    many = [
        e
        for e in detect_events(df, TurnScorer(), GateConfig(far_m=6, merge_s=0))
        if e.track_id == 2
    ]
    one = [e for e in detect_events(df, TurnScorer(), GateConfig(far_m=6)) if e.track_id == 2]
    assert len(many) > 5 and len(one) == 1


def test_baselines() -> None:
    df = stage1_synth.scene()
    evs = distance_only_events(df, GateConfig(), recording="r")
    # person 3 enters at 5 s, person 1 at 7.2 s; person 2 never comes near
    assert [(e.track_id, e.kind) for e in evs] == [
        (3, TriggerKind.PROXEMIC),
        (1, TriggerKind.PROXEMIC),
    ]
    assert evs[1].t_trigger_s == pytest.approx(7.2, abs=0.07)
    assert every_2s_calls(df) == 3 * 5  # 3 people seen in each of five 2 s slots


@pytest.mark.parametrize("fps", [15.0, 25.0, 30.0])
def test_streaming_equals_batch(fps: float) -> None:
    df = stage1_synth.scene(fps=fps, seed=3)
    # drop some rows (a lost track) and some keypoints (an occluded ear)
    rng = np.random.default_rng(1)
    df = df.drop(index=df.index[(df["track_id"] == 1) & df["t_s"].between(4.0, 4.6)])
    df = df.drop(index=rng.choice(df.index, 25, replace=False)).reset_index(drop=True)
    df.loc[rng.choice(len(df), 40, replace=False), ["left_ear_x", "left_ear_y"]] = np.nan
    x = np.vstack([tw.X for tw in track_windows(df, GateConfig())])
    x = x[~np.isnan(x).all(axis=1)]
    y = (np.nan_to_num(np.abs(x[:, 0])) > np.nanmedian(np.abs(x[:, 0]))).astype(int)
    det = GazeShiftDetector(max_iter=20, min_samples_leaf=2).fit(x, y)
    cfg = GateConfig(far_m=6.0)
    batch = detect_events(df, det, cfg, recording="r")
    live, gate = stream(df, det, cfg)
    assert len(batch) > 2
    key = lambda e: (e.t_trigger_s, e.track_id)  # noqa: E731
    assert [e.to_dict() for e in sorted(live, key=key)] == [e.to_dict() for e in batch]
    # the latest score per track equals the batch per-frame score of its last frame
    scores = score_frames(df, det, cfg)
    last = scores.dropna().groupby("track_id")["p_gaze"].last()
    assert gate.scores == pytest.approx(last.to_dict())
    gate.reset()
    assert gate.scores == {}


def test_streaming_emits_when_the_window_completes() -> None:
    df = stage1_synth.scene()
    gate = PreambleGate(TurnScorer(), GateConfig(), recording="r")  # type: ignore[arg-type]
    for fp in observations_from_table(df):
        for e in gate.update(fp):
            assert e.t_trigger_s == pytest.approx(fp.t_s)  # emitted on the frame it ends


def test_score_frames_shape() -> None:
    df = stage1_synth.scene()
    s = score_frames(df, TurnScorer(), GateConfig())
    assert list(s.columns) == ["frame", "t_s", "track_id", "p_gaze"] and len(s) == len(df)
    assert s.loc[s["t_s"] < 1.9, "p_gaze"].isna().all()  # no complete window yet
    assert s.loc[s["t_s"] > 2.0, "p_gaze"].notna().all()


def test_bad_input() -> None:
    df = stage1_synth.scene()
    with pytest.raises(StageOneError, match="distance_m"):
        detect_events(df.drop(columns=["distance_m"]), TurnScorer(), recording="ep1")
    bad = df.copy()
    bad.loc[3, "track_id"] = np.nan
    with pytest.raises(StageOneError, match=r"track_id.*NaN"):
        detect_events(bad, TurnScorer())
    with pytest.raises(StageOneError, match="keypoint columns"):
        detect_events(df.drop(columns=["nose_x"]), TurnScorer())
    with pytest.raises(StageOneError, match="fps"):
        PreambleGate(TurnScorer(), GateConfig(fps=25.0))  # type: ignore[arg-type]
    with pytest.raises(ConfigError, match="near_m"):
        GateConfig(near_m=5.0)
    assert detect_events(df.iloc[:0], TurnScorer()) == []
