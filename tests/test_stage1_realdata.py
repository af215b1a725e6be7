"""A detector trained on simulated data, on real footage (../shared/realdata, README
there): it fires near the left girl's head turns (about 2.75-5.9 s, +-0.5 s) in
two_girls_turns.mp4 and never on woman_frontal.mp4 (near-frontal throughout).

Keypoints come from the mediapipe backend at 640x360 (the robot camera's working size,
and the simulator's); they and the simulated training set are cached in the pytest
cache folder (never in the repository), so later sessions skip that work.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import cv2
import pandas as pd
import pytest

from readtheroom.formats import read_keypoints, write_keypoints
from readtheroom.records import Frame, TriggerKind
from readtheroom.stage1 import GateConfig, GazeShiftDetector, detect_events, train_detector

pytestmark = [pytest.mark.realdata, pytest.mark.slow]

# The paper's best setting only: one fit per fold, no search (tests use tiny grids).
PAPER_BEST = {"learning_rate": [0.1], "max_depth": [7], "max_iter": [100], "min_samples_leaf": [8]}


class Downscaled:
    """A video's frames resized to 640x360."""

    def __init__(self, path: Path) -> None:
        from readtheroom.recordings import open_recording

        self.path = path
        with open_recording(path) as rec:
            self.fps = rec.fps
            self.duration_s = rec.duration_s

    def frames(self, start_s: float | None = None, end_s: float | None = None) -> Iterator[Frame]:
        from readtheroom.recordings import open_recording

        with open_recording(self.path) as rec:
            for frame in rec.frames(start_s=start_s, end_s=end_s):
                rgb = cv2.resize(frame.rgb, (640, 360), interpolation=cv2.INTER_AREA)
                yield Frame(index=frame.index, t_s=frame.t_s, rgb=rgb)


@pytest.fixture(scope="session")
def real_keypoints(realdata: Path, request: pytest.FixtureRequest) -> dict[str, pd.DataFrame]:
    from readtheroom.perception import extract_keypoints

    cache = Path(request.config.cache.mkdir("stage1_realdata"))
    out = {}
    for name in ("two_girls_turns", "woman_frontal"):
        path = cache / f"{name}.640x360.mediapipe.parquet"
        if not path.is_file():
            write_keypoints(
                path, extract_keypoints(Downscaled(realdata / f"{name}.mp4"), "mediapipe")
            )
        out[name] = read_keypoints(path)
    return out


@pytest.fixture(scope="session")
def sim_detector(request: pytest.FixtureRequest) -> GazeShiftDetector:
    from readtheroom.sim import simulate

    root = Path(request.config.cache.mkdir("stage1_sim_default"))
    simulate(root, keypoints_only=True)  # resumable: a no-op once complete
    return train_detector(root, grid=PAPER_BEST, folds=2, extra_negatives=3).detector


def test_fires_near_the_left_girls_turns(
    real_keypoints: dict[str, pd.DataFrame], sim_detector: GazeShiftDetector
) -> None:
    df = real_keypoints["two_girls_turns"]
    left = int(df.groupby("track_id")["nose_x"].median().idxmin())
    events = [e for e in detect_events(df, sim_detector, GateConfig()) if e.track_id == left]
    assert events, "no event for the left girl"
    lo, hi = 2.75 - 0.5, 5.9 + 0.5
    assert all(e.kind is TriggerKind.GAZE for e in events)
    assert any(lo <= e.t_trigger_s <= hi for e in events)
    # every event's 2 s window overlaps the turns: nothing fires while she faces the camera
    assert all(e.t_end_s >= lo and e.t_start_s <= hi for e in events)


def test_fires_nothing_on_a_frontal_face(
    real_keypoints: dict[str, pd.DataFrame], sim_detector: GazeShiftDetector
) -> None:
    df = real_keypoints["woman_frontal"]
    assert df["track_id"].nunique() >= 1 and len(df) > 300  # she is tracked throughout
    assert detect_events(df, sim_detector, GateConfig()) == []
