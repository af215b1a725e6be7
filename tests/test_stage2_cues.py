"""The heuristic's keypoint cues on synthetic tracks (stage2/cues.py)."""

from __future__ import annotations

import numpy as np
import pandas as pd

from readtheroom.formats.keypoints import keypoint_arrays
from readtheroom.records import Intent
from readtheroom.stage2 import ClipContext, Reasoner, create_backend
from readtheroom.stage2.cues import FACING_DEG, cue_vector, head_yaw_deg, read_cues
from readtheroom.stage2.testing.tracks import synthetic_event, synthetic_track

FPS = 15.0


def turned(track: pd.DataFrame, yaw_deg: float, start: int = 0) -> pd.DataFrame:
    """The track with the nose slid along the eye line as a head turned by ``yaw_deg``
    would show it (offset / eye separation = 0.31 tan(yaw)), from frame ``start`` on."""
    out = track.copy()
    sep = (out["left_eye_x"] - out["right_eye_x"]).abs()
    mid = (out["left_eye_x"] + out["right_eye_x"]) / 2
    shifted = mid + 0.31 * np.tan(np.radians(yaw_deg)) * sep
    out.loc[out.index >= start, "nose_x"] = shifted[out.index >= start]
    return out


def test_head_yaw_from_nose_and_eyes() -> None:
    front = synthetic_track("facing", n_frames=30)
    xy, conf = keypoint_arrays(front)
    assert np.nanmax(np.abs(head_yaw_deg(xy, conf))) < 3.0
    xy, conf = keypoint_arrays(turned(front, 40.0))
    assert np.allclose(head_yaw_deg(xy, conf), 40.0, atol=3.0)
    xy, conf = keypoint_arrays(turned(front, -40.0))
    assert np.allclose(head_yaw_deg(xy, conf), -40.0, atol=3.0)
    xy, conf = keypoint_arrays(synthetic_track("away", n_frames=30))
    assert np.isnan(head_yaw_deg(xy, conf)).all()  # no face: not a yaw of 0


def test_cue_vectors_of_behaviours() -> None:
    facing, _ = cue_vector(synthetic_track("facing"), FPS)
    away, _ = cue_vector(synthetic_track("away"), FPS)
    wave, _ = cue_vector(synthetic_track("wave"), FPS)
    glance, _ = cue_vector(synthetic_track("glance"), FPS)
    assert facing.yaw_end_deg < FACING_DEG and away.yaw_end_deg == 90.0
    assert facing.longest_look_s > 5.0 and away.longest_look_s == 0.0
    assert 0.4 <= glance.longest_look_s <= 1.0 and glance.yaw_end_deg == 90.0
    assert wave.wave_s > 1.5 and facing.wave_s == 0.0
    # looking away mid-clip after facing: the end of the clip counts
    looked_away, _ = cue_vector(turned(synthetic_track("facing"), 60.0, start=45), FPS)
    assert looked_away.yaw_end_deg > 50.0 and looked_away.turn_toward_deg < -50.0
    # turning toward the camera during the clip
    came, _ = cue_vector(turned(synthetic_track("facing"), 60.0, start=0).iloc[:45], FPS)
    assert came.yaw_end_deg > 50.0
    walks, _ = cue_vector(synthetic_track("away", distance_m=(1.5, 3.5)), FPS)
    assert walks.retreat_mps > 0.3 and away.retreat_mps < 1e-6


def test_scores_order_the_behaviours() -> None:
    def score(behaviour: str, **kw: object) -> float:
        return read_cues(synthetic_track(behaviour, **kw), 0.0, FPS).score  # type: ignore[arg-type]

    assert score("wave") > score("facing") > score("glance")
    assert score("facing") > 0.0 > score("away")
    assert score("away", distance_m=(1.5, 3.5)) < score("away")
    turned_away = read_cues(turned(synthetic_track("facing"), 70.0, start=45), 0.0, FPS)
    assert turned_away.score < score("facing")
    texts = " ".join(c.text for c in turned_away.cues)
    assert "turns the head away" in texts


def test_missing_keypoints_and_tiny_tracks() -> None:
    track = synthetic_track("facing", n_frames=40)
    holes = track.copy()
    for name in ("nose", "left_eye", "left_wrist", "left_shoulder"):
        holes.loc[holes.index % 3 == 0, f"{name}_conf"] = 0.0
        holes.loc[holes.index % 3 == 0, [f"{name}_x", f"{name}_y"]] = np.nan
    s = read_cues(holes, 0.0, FPS)
    assert np.isfinite(s.score) and s.vector.yaw_end_deg < FACING_DEG
    empty = read_cues(track.iloc[:0], 0.0, FPS)
    assert not empty.vector_seen and empty.cues == ()
    two = read_cues(track.iloc[:2], 0.0, FPS)
    assert not two.vector_seen


async def test_samples_unanimous_when_clear_split_when_borderline() -> None:
    def ctx(track: pd.DataFrame) -> ClipContext:
        return ClipContext(synthetic_event(), track, FPS, (), 0.0, 6.0)

    from readtheroom.records import Clip, TriggerKind

    no_file = "0" * 64  # media_sha256 and frames_sha256 of a clip that is not there
    clip = Clip("ev1", "/nonexistent.mp4", TriggerKind.GAZE, 0.0, 6.0, FPS, no_file, no_file)
    reasoner = Reasoner(create_backend("heuristic"), k=5, seed=0)
    clear = await reasoner.reason(clip, ctx(synthetic_track("wave")))
    assert set(clear.analysis_intents) == {Intent.INTERACT} and clear.uncertainty == 0.0
    # a clip whose logit sits on the Interact threshold: the samples disagree
    backend = create_backend("heuristic")
    track = synthetic_track("facing")
    score = read_cues(track, 0.0, FPS).score
    edge = create_backend("heuristic", offset=backend.margin - score)  # type: ignore[attr-defined]
    split = await Reasoner(edge, k=5, seed=0).reason(clip, ctx(track))
    assert len(set(split.analysis_intents)) > 1 and split.uncertainty > 0.0
