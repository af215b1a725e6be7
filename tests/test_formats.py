import numpy as np
import pandas as pd
import pytest

from readtheroom.errors import FormatError
from readtheroom.formats import (
    observations_from_table,
    read_annotations,
    read_keypoints,
    table_from_observations,
    write_annotations,
    write_keypoints,
)
from readtheroom.records import FramePeople, PersonObservation


def _obs(tid, x):
    xy = np.full((17, 2), x, dtype=np.float32)
    xy[3] = np.nan
    conf = np.ones(17, dtype=np.float32)
    conf[3] = 0.0
    return PersonObservation(tid, (x - 10, 0.0, x + 10, 50.0), xy, conf, 1.5)


def test_keypoints_roundtrip(tmp_path):
    frames = [FramePeople(i, i / 15, (_obs(1, 10.0 + i), _obs(2, 100.0))) for i in range(3)]
    df = table_from_observations(frames)
    write_keypoints(tmp_path / "kp.parquet", df, {"fps": 15})
    back = read_keypoints(tmp_path / "kp.parquet")
    assert back.attrs["fps"] == 15
    again = observations_from_table(back)
    assert [f.frame_index for f in again] == [0, 1, 2]
    assert again[2].people[0].keypoints_xy_px[0, 0] == pytest.approx(12.0)
    assert np.isnan(again[2].people[0].keypoints_xy_px[3, 0])


def test_keypoints_missing_column_names_file(tmp_path):
    frames = [FramePeople(0, 0.0, (_obs(1, 10.0),))]
    df = table_from_observations(frames).drop(columns=["left_ear_x"])
    df.to_parquet(tmp_path / "bad.parquet")
    with pytest.raises(FormatError, match=r"bad\.parquet.*left_ear_x"):
        read_keypoints(tmp_path / "bad.parquet")


def test_annotations_unknown_value_and_episode(tmp_path):
    row = {
        "episode_id": "e1",
        "person_id": 1,
        "annotator": "a",
        "t_start_s": 0,
        "t_end_s": 2,
        "preamble": "gaze-shift",
        "cue": "wave",
        "signal": "request",
        "decision": "approach",
    }
    write_annotations(tmp_path / "a.csv", pd.DataFrame([row]))
    assert len(read_annotations(tmp_path / "a.csv", known_episodes={"e1"})) == 1
    with pytest.raises(FormatError, match="not in the dataset: e1"):
        read_annotations(tmp_path / "a.csv", known_episodes={"e2"})
    pd.DataFrame([{**row, "cue": "dance"}]).to_csv(tmp_path / "b.csv", index=False)
    with pytest.raises(FormatError, match=r"cue.*dance"):
        read_annotations(tmp_path / "b.csv")
