"""Stage I on real footage (../shared/realdata, labels.csv there), scored as
`readtheroom eval realdata` scores it: a labelled turn toward the camera is hit when a
gaze event triggers within the 2 s after it (+-0.5 s); every other event of a labelled
person is a false alarm.

Keypoints come from the default pose backend (mediapipe) at each clip's native size,
and for two_girls_turns also at 640x360 (the robot camera's working size); they and the
simulated training set are cached in the pytest cache folder (never in the repository),
so later sessions skip that work. Pose estimation is the slow part (docs/stage1.md,
"Real footage": about 1-2 min per clip here on a cold cache).
"""

from __future__ import annotations

import os
from pathlib import Path

import pandas as pd
import pytest

from readtheroom.evaluation.realdata import ClipResult, labels_by_clip, read_labels, score_clip
from readtheroom.evaluation.realdata_keypoints import ResizedVideo, cache_path, clip_keypoints
from readtheroom.formats import read_keypoints, write_keypoints
from readtheroom.perception import extract_keypoints
from readtheroom.stage1 import GateConfig, GazeShiftDetector, load_detector, train_detector

pytestmark = [pytest.mark.realdata, pytest.mark.slow]

# The paper's best setting only: one fit per fold, no search (tests use tiny grids).
PAPER_BEST = {"learning_rate": [0.1], "max_depth": [7], "max_iter": [100], "min_samples_leaf": [8]}

CLIPS = {
    ("two_girls_turns.mp4", "native"),
    ("two_girls_turns.mp4", "640x360"),
    ("woman_frontal.mp4", "native"),
    ("couple_head_tilts.gif", "native"),
}


def _pose_cache() -> Path:
    """Where the real clips' keypoints are kept between runs: outside the checkout, so a
    clean clone (CI) does not pay minutes of pose estimation again. The file names carry
    the clip's size and content hash and the backend's revision (``cache_path``), so a
    changed clip or a fixed backend is estimated afresh. READTHEROOM_TEST_CACHE moves it."""
    root = os.environ.get("READTHEROOM_TEST_CACHE")
    base = Path(root) if root else Path.home() / ".cache" / "readtheroom" / "tests"
    folder = base / "stage1_realdata"
    folder.mkdir(parents=True, exist_ok=True)
    return folder


@pytest.fixture(scope="session")
def real_keypoints(realdata: Path) -> dict[tuple[str, str], pd.DataFrame]:
    cache = _pose_cache()
    return {(c, s): clip_keypoints(realdata / c, s, cache) for c, s in sorted(CLIPS)}


# webcam_man_turns.avi at its native 640x480, only from 12 s to 19.7 s: its two yaw turns
# toward the camera and the turns away around them (the whole 28 s clip costs minutes of
# pose estimation; this part about a quarter of that).
WEBCAM = "webcam_man_turns.avi"
WEBCAM_S = (12.0, 19.7)


@pytest.fixture(scope="session")
def webcam_turns(realdata: Path) -> pd.DataFrame:
    cache = _pose_cache()
    part = f"native_{WEBCAM_S[0]:g}-{WEBCAM_S[1]:g}s"
    cached = cache_path(realdata / WEBCAM, part, "mediapipe", cache)
    if not cached.is_file():
        df = extract_keypoints(
            ResizedVideo(realdata / WEBCAM, None),
            "mediapipe",
            start_s=WEBCAM_S[0],
            end_s=WEBCAM_S[1],
        )
        write_keypoints(cached, df)
    return read_keypoints(cached)


@pytest.fixture(scope="session")
def sim_detector(request: pytest.FixtureRequest) -> GazeShiftDetector:
    from readtheroom.sim import simulate

    root = Path(request.config.cache.mkdir("stage1_sim_default"))
    simulate(root, keypoints_only=True)  # resumable: a no-op once complete
    return train_detector(root, grid=PAPER_BEST, folds=2, extra_negatives=3).detector


def score(
    realdata: Path, kp: dict[tuple[str, str], pd.DataFrame], clip: str, size: str, det: object
) -> ClipResult:
    labels = labels_by_clip(read_labels(realdata / "labels.csv"))[clip]
    return score_clip(
        kp[(clip, size)], labels, det, GateConfig(), clip=clip, size=size, detector_name="d"
    )  # type: ignore[arg-type]


@pytest.mark.parametrize("size", ["native", "640x360"])
def test_geometric_hits_the_left_girls_turn_and_nothing_else(
    realdata: Path, real_keypoints: dict[tuple[str, str], pd.DataFrame], size: str
) -> None:
    res = score(realdata, real_keypoints, "two_girls_turns.mp4", size, load_detector("geometric"))
    assert res.turns == 2
    hits = [e for e in res.events if e.outcome == "hit"]
    assert [e.person for e in hits] == ["left girl"]  # her 50 deg turn back at 5.9-6.9 s
    assert res.false_alarms == 0, [e.event.t_trigger_s for e in res.events]
    # the right girl's slow return from about 16 deg (10 deg/s) is missed: docs/stage1.md
    assert [lab.person for lab in res.missed] == ["right girl"]


def test_geometric_hits_both_webcam_yaw_turns_at_native_size(
    realdata: Path, webcam_turns: pd.DataFrame
) -> None:
    labels = [
        lab
        for lab in labels_by_clip(read_labels(realdata / "labels.csv"))[WEBCAM]
        if lab.t_start_s < WEBCAM_S[1]
    ]
    res = score_clip(
        webcam_turns,
        labels,
        load_detector("geometric"),
        GateConfig(),
        clip=WEBCAM,
        size="native",
        detector_name="geometric",
    )
    assert (res.width_px, res.height_px) == (640, 480)
    # 15.2-15.7 s and 17.2-17.7 s; the turns away (13.7-14.1 s, 16.2-16.4 s) and the
    # look down (from 18.4 s) between and after them fire nothing
    assert (res.turns, res.hits) == (2, 2), [(e.event.t_trigger_s, e.outcome) for e in res.events]
    assert res.false_alarms == 0 and res.other_events == 0


def test_woman_frontal_is_one_person_at_native_size(
    real_keypoints: dict[tuple[str, str], pd.DataFrame],
) -> None:
    # a spurious face once gave her a second follower and a second track (the
    # mediapipe backend's _same_person); every track would be scored on its own
    kp = real_keypoints[("woman_frontal.mp4", "native")]
    assert kp["track_id"].nunique() == 1


@pytest.mark.parametrize("clip", ["woman_frontal.mp4", "couple_head_tilts.gif"])
def test_geometric_fires_nothing_on_frontal_faces_and_head_rolls(
    realdata: Path, real_keypoints: dict[tuple[str, str], pd.DataFrame], clip: str
) -> None:
    kp = real_keypoints[(clip, "native")]
    assert len(kp) > 100  # the people are tracked throughout
    res = score(realdata, real_keypoints, clip, "native", load_detector("geometric"))
    assert res.events == ()


def test_sim_trained_boosting_fires_nothing_on_frontal_faces_and_head_rolls(
    realdata: Path,
    real_keypoints: dict[tuple[str, str], pd.DataFrame],
    sim_detector: GazeShiftDetector,
) -> None:
    # On two_girls_turns it still fires on the turns away and at the first window of a
    # track, depending on the training run: docs/stage1.md, "Real footage".
    for clip in ("woman_frontal.mp4", "couple_head_tilts.gif"):
        assert score(realdata, real_keypoints, clip, "native", sim_detector).events == ()


# -- with the head-pose stream (perception.head_pose: the face mesh on each head crop) --


# Scored with the head-pose stream only: the clip of the second first-window event.
POSED_ONLY = ("seated_woman_companion.mp4",)


@pytest.fixture(scope="session")
def posed_keypoints(realdata: Path) -> dict[tuple[str, str], pd.DataFrame]:
    """The clips' keypoints with the head-pose columns; the poses are cached beside the
    keypoints (a sidecar per clip and size), so the pose backend does not re-run."""
    cache = _pose_cache()
    native = sorted({c for c, s in CLIPS if s == "native"} | set(POSED_ONLY))
    return {
        (c, "native"): clip_keypoints(realdata / c, "native", cache, head_pose="facemesh")
        for c in native
    }


# webcam_man_turns.avi from 18 to 23.7 s: the look down (18.4-20.3 s), the return to the
# camera (20.4-20.9 s), the chin-up (21.5-22.4 s) and the return from it (22.5-23.0 s).
WEBCAM_PITCH_S = (18.0, 23.7)


def _webcam_part(realdata: Path, span: tuple[float, float]) -> pd.DataFrame:
    from readtheroom.evaluation.realdata_keypoints import clip_head_pose
    from readtheroom.perception.head_pose import with_head_pose_columns

    cache = _pose_cache()
    cached = cache_path(realdata / WEBCAM, f"native_{span[0]:g}-{span[1]:g}s", "mediapipe", cache)
    if not cached.is_file():
        df = extract_keypoints(
            ResizedVideo(realdata / WEBCAM, None), "mediapipe", start_s=span[0], end_s=span[1]
        )
        write_keypoints(cached, df)
    kp = read_keypoints(cached)
    return with_head_pose_columns(
        kp, clip_head_pose(realdata / WEBCAM, None, kp, "facemesh", cached)
    )


def _webcam_labels(realdata: Path, span: tuple[float, float]) -> list[object]:
    return [
        lab
        for lab in labels_by_clip(read_labels(realdata / "labels.csv"))[WEBCAM]
        if lab.t_end_s > span[0] + 1.0 and lab.t_start_s < span[1]
    ]


def test_head_pose_hits_both_girls_turns_and_fires_only_on_the_left_girls_first_look_up(
    realdata: Path, posed_keypoints: dict[tuple[str, str], pd.DataFrame]
) -> None:
    res = score(
        realdata, posed_keypoints, "two_girls_turns.mp4", "native", load_detector("geometric")
    )
    assert res.turns == res.hits == 2, [(e.event.t_trigger_s, e.outcome) for e in res.events]
    # The one false alarm by the labels: the first complete window (1.93 s) of the left
    # girl, who looks down at her drawing until 0.7 s and up at the camera by 1.0 s (the
    # frames show it; the labels call 0-2.5 s frontal). docs/stage1.md, "Real footage".
    fa = [
        (e.person, round(e.event.t_trigger_s, 2)) for e in res.events if e.outcome == "false_alarm"
    ]
    assert fa == [("left girl", 1.93)]


def test_head_pose_fires_on_the_seated_womans_lift_toward_the_camera_and_nothing_else(
    realdata: Path, posed_keypoints: dict[tuple[str, str], pd.DataFrame]
) -> None:
    clip = "seated_woman_companion.mp4"
    res = score(realdata, posed_keypoints, clip, "native", load_detector("geometric"))
    # The labels call the whole clip "looks 25-35 deg left and down at a companion": a
    # false alarm by them. Her frames show her lifting her head from down-left and
    # looking into the camera at 1.0-1.3 s, her eyes on the companion again from 1.5 s
    # (docs/stage1.md, "Session 7").
    assert [(e.outcome, round(e.event.t_trigger_s, 2)) for e in res.events] == [
        ("false_alarm", 1.93)
    ]


# The two events of the first complete window of a track (1.93 s; main 913e143).
FIRST_WINDOW = [("two_girls_turns.mp4", 1), ("seated_woman_companion.mp4", 1)]


@pytest.mark.parametrize(("clip", "track_id"), FIRST_WINDOW)
def test_the_first_window_events_are_the_heads_own_turn_not_its_birth(
    posed_keypoints: dict[tuple[str, str], pd.DataFrame], clip: str, track_id: int
) -> None:
    from bench.bench_track_births import settle_steps, stream_settled, track_signals

    from readtheroom.stage1.gate import detect_events

    kp = posed_keypoints[(clip, "native")]
    cfg, det = GateConfig(), load_detector("geometric")

    def events(df: pd.DataFrame) -> list[tuple[float, float]]:
        return [
            (e.t_trigger_s, e.score) for e in detect_events(df, det, cfg) if e.track_id == track_id
        ]

    fired = events(kp)
    assert [round(t, 2) for t, _ in fired if t < 3.0] == [1.93]
    # The keypoints settle (the ears' yaw steps 2-3 times more in the first 0.6 s than
    # over the next 1.9 s), the face mesh does not: its angle from the camera steps less
    # there than later.
    steps = {r["signal"]: r for r in settle_steps(kp, cfg) if r["track_id"] == track_id}
    assert steps["ear_yaw_deg"]["settle_median"] > 1.5 * steps["ear_yaw_deg"]["after_median"]
    off = steps["off_axis_deg"]
    assert off["settle_median"] <= off["after_median"] and off["settle_max"] <= off["after_max"]
    # Blanking the stream over the settle, like the keypoints, changes nothing: the turn
    # is after it, from >= 25 deg off the camera before 0.6 s to <= 10 deg by 1.9 s.
    assert events(stream_settled(kp, track_id, cfg)) == fired
    s = track_signals(kp[kp["track_id"] == track_id].sort_values("t_s"))
    early, late = s["t_s"] < cfg.settle_s, (s["t_s"] > 1.6) & (s["t_s"] < 1.95)
    assert s["off_axis_deg"][early].min() >= 25.0 and s["off_axis_deg"][late].max() <= 10.0


@pytest.mark.parametrize("clip", ["two_girls_turns.mp4", "woman_frontal.mp4"])
def test_a_track_lost_and_found_again_fires_nothing_its_whole_track_does_not(
    posed_keypoints: dict[tuple[str, str], pd.DataFrame], clip: str
) -> None:
    from bench.bench_track_births import rebirth_events

    # Every track cut every 0.5 s: 0.4 s of it dropped, the rest under its own id or a
    # new one. No event appears in the first 2 s after a re-birth that the whole track
    # lacks (gap filling and window starts make no turn).
    cuts, found = rebirth_events(
        posed_keypoints[(clip, "native")], load_detector("geometric"), GateConfig()
    )
    assert cuts >= 20 and found == [], found


@pytest.mark.parametrize("clip", ["woman_frontal.mp4", "couple_head_tilts.gif"])
def test_head_pose_fires_nothing_on_frontal_faces_and_head_rolls(
    realdata: Path, posed_keypoints: dict[tuple[str, str], pd.DataFrame], clip: str
) -> None:
    kp = posed_keypoints[(clip, "native")]
    assert kp["head_yaw_deg"].notna().mean() > 0.95  # a face found on the head crops
    assert score(realdata, posed_keypoints, clip, "native", load_detector("geometric")).events == ()


@pytest.mark.parametrize("span", [WEBCAM_S, WEBCAM_PITCH_S], ids=["yaw", "pitch"])
def test_head_pose_hits_the_webcam_mans_turns_and_returns(
    realdata: Path, span: tuple[float, float]
) -> None:
    kp = _webcam_part(realdata, span)
    res = score_clip(
        kp,
        _webcam_labels(realdata, span),  # type: ignore[arg-type]
        load_detector("geometric"),
        GateConfig(),
        clip=WEBCAM,
        size="native",
        detector_name="geometric",
    )
    # yaw: 15.2-15.7 s and 17.2-17.7 s; pitch: back from the look down (20.4-20.9 s) and
    # from the chin-up (22.5-23.0 s). The turns away, the look down and the chin-up fire
    # nothing.
    assert (res.turns, res.hits) == (2, 2), [(e.event.t_trigger_s, e.outcome) for e in res.events]
    assert res.false_alarms == 0 and res.other_events == 0


def test_streaming_gate_reads_the_head_pose_like_the_batch_path(
    posed_keypoints: dict[tuple[str, str], pd.DataFrame],
) -> None:
    from readtheroom.formats.keypoints import observations_from_table
    from readtheroom.stage1.gate import PreambleTrigger, detect_events

    kp = posed_keypoints[("two_girls_turns.mp4", "native")]
    det = load_detector("geometric")
    batch = detect_events(kp, det, GateConfig())
    gate = PreambleTrigger(det, GateConfig())
    stream = [ev for fp in observations_from_table(kp) for ev in gate.update(fp)]
    key = [(e.track_id, e.t_trigger_s, e.score) for e in batch]
    assert sorted(key) == sorted((e.track_id, e.t_trigger_s, e.score) for e in stream)
    # and the stream changed the events: without it the right girl's turn is missed
    plain = detect_events(kp.drop(columns=["head_yaw_deg", "head_pitch_deg", "head_roll_deg"]), det)
    assert len(plain) < len(batch)
