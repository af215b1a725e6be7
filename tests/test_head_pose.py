"""The head-pose stream: geometry from face landmarks, crops, the table columns, and how
Stage I windows use it (perception.head_pose, features.window_features)."""

from __future__ import annotations

import math
import sys

import numpy as np
import pandas as pd
import pytest

from readtheroom.errors import MissingExtraError
from readtheroom.formats.keypoints import (
    HEAD_POSE_COLUMNS,
    observations_from_table,
    table_from_observations,
)
from readtheroom.perception.head_pose import (
    HEAD_POSE_ESTIMATORS,
    WithHeadPose,
    cut_square,
    head_crop,
    head_pose_from_landmarks,
    with_head_pose_columns,
)
from readtheroom.records import KP, Frame, FramePeople, HeadPose, PersonObservation
from readtheroom.stage1.features import N_PAPER, N_PX, off_axis_deg, window_features


def _face(yaw_deg: float, pitch_deg: float, roll_deg: float) -> np.ndarray:
    """468 landmarks of a schematic face (only the six the pose uses are placed), turned
    by yaw (toward image right), then pitch (chin down), then roll (clockwise)."""
    p = np.zeros((468, 3))
    # x right, y down, z away from the camera; the face looks at -z
    p[33], p[61] = (-3.0, -1.0, 0.0), (-2.0, 3.0, 0.5)  # person's right: image left
    p[263], p[291] = (3.0, -1.0, 0.0), (2.0, 3.0, 0.5)
    p[10], p[152] = (0.0, -6.0, 1.0), (0.0, 6.0, 1.0)
    y, t, r = (math.radians(a) for a in (yaw_deg, pitch_deg, roll_deg))
    # yaw: about the vertical axis, the nose (-z) toward +x
    ry = np.array([[math.cos(y), 0, -math.sin(y)], [0, 1, 0], [math.sin(y), 0, math.cos(y)]])
    # pitch: the nose (-z) toward +y (down)
    rx = np.array([[1, 0, 0], [0, math.cos(t), -math.sin(t)], [0, math.sin(t), math.cos(t)]])
    rz = np.array([[math.cos(r), -math.sin(r), 0], [math.sin(r), math.cos(r), 0], [0, 0, 1]])
    return (ry @ rx @ rz @ p.T).T * 10.0 + np.array([100.0, 100.0, 0.0])


@pytest.mark.parametrize(
    ("yaw", "pitch", "roll"),
    [(0, 0, 0), (30, 0, 0), (-45, 0, 0), (0, 25, 0), (0, -20, 0), (0, 0, 30), (20, 15, -10)],
)
def test_pose_from_landmarks_recovers_the_rotation(yaw: float, pitch: float, roll: float) -> None:
    hp = head_pose_from_landmarks(_face(yaw, pitch, roll))
    # the schematic face's up-down axis leans back by atan(1/12) at rest
    rest = head_pose_from_landmarks(_face(0, 0, 0))
    assert abs(rest.yaw_deg) < 1e-9 and abs(rest.roll_deg) < 1e-9
    assert float(off_axis_deg(hp.yaw_deg, hp.pitch_deg - rest.pitch_deg)) == pytest.approx(
        math.degrees(math.acos(math.cos(math.radians(yaw)) * math.cos(math.radians(pitch)))),
        abs=0.5,
    )
    if pitch == 0 and roll == 0:
        assert hp.yaw_deg == pytest.approx(yaw, abs=1e-6)
    if yaw == 0 and roll == 0:
        assert hp.pitch_deg - rest.pitch_deg == pytest.approx(pitch, abs=1e-6)
    if yaw == 0 and pitch == 0:
        assert hp.roll_deg == pytest.approx(roll, abs=1e-6)


def test_off_axis_ignores_roll_and_the_sign_of_a_turn() -> None:
    a = head_pose_from_landmarks(_face(25, 10, 0))
    b = head_pose_from_landmarks(_face(25, 10, 40))
    assert float(off_axis_deg(a.yaw_deg, a.pitch_deg)) == pytest.approx(
        float(off_axis_deg(b.yaw_deg, b.pitch_deg)), abs=1e-6
    )
    assert float(off_axis_deg(-20.0, 0.0)) == pytest.approx(20.0)
    assert float(off_axis_deg(0.0, -20.0)) == pytest.approx(20.0)


def _person(tid: int, nose_xy: tuple[float, float], ear_px: float, pose: HeadPose | None = None):
    xy = np.full((17, 2), np.nan, dtype=np.float32)
    nx, ny = nose_xy
    xy[KP["nose"]] = (nx, ny)
    xy[KP["left_eye"]], xy[KP["right_eye"]] = (
        (nx + 0.3 * ear_px, ny - 5),
        (nx - 0.3 * ear_px, ny - 5),
    )
    xy[KP["left_ear"]], xy[KP["right_ear"]] = (nx + ear_px / 2, ny), (nx - ear_px / 2, ny)
    conf = np.where(np.isnan(xy[:, 0]), 0.0, 1.0).astype(np.float32)
    return PersonObservation(tid, (0.0, 0.0, 10.0, 10.0), xy, conf, head_pose=pose)


def test_facemesh_without_mediapipe_names_the_pip_extra(monkeypatch: pytest.MonkeyPatch) -> None:
    for module in ("mediapipe", "mediapipe.python.solutions.face_mesh"):
        monkeypatch.setitem(sys.modules, module, None)  # as if not installed
    with pytest.raises(
        MissingExtraError, match=r"facemesh.*pip install 'readtheroom\[mediapipe\]'"
    ):
        HEAD_POSE_ESTIMATORS.create("facemesh")


def test_head_crop_holds_the_head_and_is_padded_at_the_edge() -> None:
    box = head_crop(_person(1, (50.0, 40.0), 40.0))
    assert box is not None
    x0, y0, side = box
    assert side == round(2.6 * 40.0)
    assert x0 < 30 and x0 + side > 70 and y0 < 35 and y0 + side > 40
    rgb = np.full((60, 80, 3), 7, dtype=np.uint8)
    crop = cut_square(rgb, x0, y0, side)
    assert crop.shape == (side, side, 3)
    assert x0 < 0  # the crop leaves the image on the left: zeros there
    assert crop[0, 0].tolist() == [0, 0, 0] and crop[30 - y0, 40 - x0].tolist() == [7, 7, 7]
    nose_only = _person(1, (50.0, 40.0), 40.0)
    nose_only.keypoints_xy_px[1:] = np.nan
    assert head_crop(nose_only) is None


def test_table_carries_head_pose_only_when_present_and_round_trips() -> None:
    plain = [FramePeople(0, 0.0, (_person(1, (50, 40), 40),))]
    assert not set(HEAD_POSE_COLUMNS) & set(table_from_observations(plain).columns)
    posed = [
        FramePeople(
            0, 0.0, (_person(1, (50, 40), 40, HeadPose(10.0, -5.0, 2.0)), _person(2, (90, 40), 40))
        ),
    ]
    df = table_from_observations(posed)
    assert df[list(HEAD_POSE_COLUMNS)].iloc[0].tolist() == [10.0, -5.0, 2.0]
    assert df[list(HEAD_POSE_COLUMNS)].iloc[1].isna().all()
    back = observations_from_table(df)[0].people
    assert back[0].head_pose == HeadPose(10.0, -5.0, 2.0) and back[1].head_pose is None
    poses = pd.DataFrame({"frame": [0], "track_id": [2], **{c: [1.0] for c in HEAD_POSE_COLUMNS}})
    merged = with_head_pose_columns(df, poses)
    assert merged[HEAD_POSE_COLUMNS[0]].isna().tolist() == [True, False]


class _Fixed:
    name = "fixed"

    def __init__(self) -> None:
        self.closed = False

    def estimate(
        self, rgb: np.ndarray, people: tuple[PersonObservation, ...]
    ) -> list[HeadPose | None]:
        return [HeadPose(float(p.track_id), 0.0, 0.0) for p in people]

    def close(self) -> None:
        self.closed = True


class _Inner:
    name = "inner"

    def process(self, frame: Frame) -> FramePeople:
        return FramePeople(frame.index, frame.t_s, (_person(3, (20, 20), 20),))

    def reset(self) -> None: ...

    def close(self) -> None: ...


def test_with_head_pose_attaches_the_estimate_to_each_person() -> None:
    est = _Fixed()
    backend = WithHeadPose(_Inner(), est)
    out = backend.process(Frame(0, 0.0, np.zeros((40, 40, 3), np.uint8)))
    assert out.people[0].head_pose == HeadPose(3.0, 0.0, 0.0)
    backend.close()
    assert est.closed


def _windows(off_axis: np.ndarray | None, torso: float = 100.0) -> np.ndarray:
    """One 30-sample window of a still frontal head (ears and nose fixed)."""
    w = np.zeros((1, 30, N_PX + 1))
    w[0, :, :] = (-20.0, -5.0, 20.0, -5.0, 24.0, 40.0, 1.0, torso, np.nan)
    if off_axis is not None:
        w[0, :, N_PX] = off_axis
    return w


def test_turn_features_come_from_the_head_pose_where_present() -> None:
    still = window_features(_windows(None)[:, :, :N_PX])
    assert np.array_equal(window_features(_windows(None)), still, equal_nan=True)
    turn = np.r_[np.full(15, 40.0), np.linspace(40.0, 3.0, 5), np.full(10, 3.0)]
    x = window_features(_windows(turn))
    assert x[0, N_PAPER] == pytest.approx(3.0)  # head_yaw_end_deg
    assert x[0, N_PAPER + 1] == pytest.approx(37.0)  # head_yaw_turn_deg
    assert np.array_equal(x[0, :N_PAPER], still[0, :N_PAPER], equal_nan=True)
    # too little of the stream in the window: back to the ears' yaw
    sparse = turn.copy()
    sparse[::3] = np.nan
    sparse[1::3] = np.nan
    assert np.array_equal(window_features(_windows(sparse)), still, equal_nan=True)


def test_a_close_up_without_shoulders_is_scaled_by_its_ears_with_the_stream() -> None:
    frontal = np.full(30, 3.0)
    x = window_features(_windows(frontal, torso=np.nan))
    assert not np.isnan(x).any()
    assert x[0, N_PAPER] == pytest.approx(3.0)
    # without the stream such a window stays unscored, as before it existed
    assert np.isnan(window_features(_windows(None, torso=np.nan))).all()
    no_ears = _windows(frontal, torso=np.nan)
    no_ears[:, :, 5] = np.nan
    assert np.isnan(window_features(no_ears)).all()


def _landmark_list(xyz: np.ndarray, visibility: float | None = None) -> object:
    landmark_pb2 = pytest.importorskip("mediapipe.framework.formats.landmark_pb2")
    out = landmark_pb2.NormalizedLandmarkList()
    for x, y, z in xyz:
        mark = out.landmark.add(x=float(x), y=float(y), z=float(z))
        if visibility is not None:
            mark.visibility = visibility
    return out


def _by_attribute(marks: object) -> np.ndarray:
    return np.array([[m.x, m.y, m.z] for m in marks.landmark], dtype=np.float64)  # type: ignore[attr-defined]


def test_landmarks_read_from_bytes_equal_reading_each_attribute() -> None:
    from readtheroom.perception.head_pose import landmarks_xyz

    rng = np.random.default_rng(7)
    xyz = rng.normal(0.5, 0.3, (468, 3)).astype(np.float32)
    xyz[0] = 0.0  # zeros are written like any other value
    marks = _landmark_list(xyz)
    got = landmarks_xyz(marks)
    assert got.shape == (468, 3) and got.dtype == np.float64
    assert np.array_equal(got, _by_attribute(marks))  # bit for bit
    with_visibility = _landmark_list(xyz, visibility=0.9)  # another layout: read one by one
    assert np.array_equal(landmarks_xyz(with_visibility), _by_attribute(with_visibility))
