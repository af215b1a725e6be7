"""The body at a lower rate, carried by the face between (perception.head_led)."""

from __future__ import annotations

import numpy as np
import pytest

from readtheroom.cli.main import main
from readtheroom.errors import ConfigError
from readtheroom.perception.head_led import HeadLedPose
from readtheroom.perception.head_pose import FaceFound, head_crop, with_default_head_pose
from readtheroom.records import KP, Frame, FramePeople, HeadPose, ImageArray, PersonObservation


def _person(tid: int, nose_x: float, nose_y: float = 40.0) -> PersonObservation:
    xy = np.full((17, 2), np.nan, dtype=np.float32)
    xy[KP["nose"]] = (nose_x, nose_y)
    xy[KP["left_ear"]], xy[KP["right_ear"]] = (nose_x + 10, nose_y), (nose_x - 10, nose_y)
    xy[KP["left_shoulder"]] = (nose_x + 20, nose_y + 30)
    conf = np.where(np.isnan(xy[:, 0]), 0.0, 0.9).astype(np.float32)
    box = (nose_x - 25, nose_y - 20, nose_x + 25, nose_y + 60)
    return PersonObservation(tid, box, xy, conf, distance_m=2.0)


class _Body:
    """A body backend whose person stands at x = 100 + 10 * frame index."""

    name = "body"

    def __init__(self) -> None:
        self.calls: list[int] = []
        self.closed = self.was_reset = False

    def process(self, frame: Frame) -> FramePeople:
        self.calls.append(frame.index)
        return FramePeople(frame.index, frame.t_s, (_person(7, 100.0 + 10 * frame.index),))

    def reset(self) -> None:
        self.was_reset = True

    def close(self) -> None:
        self.closed = True


class _Faces:
    """A face finder: the face at the true position of frame ``index`` (set per frame),
    none on the frames in ``hidden``; it records the crops it was asked about."""

    def __init__(self, hidden: tuple[int, ...] = ()) -> None:
        self.index = 0
        self.hidden = hidden
        self.crops: list[tuple[int, int, int] | None] = []
        self.closed = False

    def find_faces(
        self, rgb: ImageArray, people: tuple[PersonObservation, ...]
    ) -> list[FaceFound | None]:
        self.crops.extend(head_crop(p) for p in people)
        if self.index in self.hidden:
            return [None for _ in people]
        x = 100.0 + 10 * self.index
        return [FaceFound(HeadPose(float(self.index), 0.0, 0.0), (x + 3.0, 35.0)) for _ in people]

    def close(self) -> None:
        self.closed = True


def _frames(n: int, fps: float = 15.0) -> list[Frame]:
    return [Frame(i, i / fps, np.zeros((120, 400, 3), np.uint8)) for i in range(n)]


def _run(pose: HeadLedPose, faces: _Faces, n: int) -> list[FramePeople]:
    out = []
    for frame in _frames(n):
        faces.index = frame.index
        out.append(pose.process(frame))
    return out


def test_the_body_runs_at_its_rate_and_the_face_carries_it_between() -> None:
    body, faces = _Body(), _Faces()
    seen = _run(HeadLedPose(body, faces, body_fps=5.0), faces, 7)
    assert body.calls == [0, 3, 6]  # 15 fps frames, the body at 5 fps
    for fp in seen:
        (p,) = fp.people
        assert p.track_id == 7 and p.head_pose == HeadPose(float(fp.frame_index), 0.0, 0.0)
        # carried or fresh, the nose is where this frame's person is
        nose = p.keypoints_xy_px[KP["nose"]]
        assert nose[0] == pytest.approx(100.0 + 10 * fp.frame_index)
        assert p.bbox_xyxy_px[0] == pytest.approx(75.0 + 10 * fp.frame_index)
        assert np.isnan(p.keypoints_xy_px[KP["left_eye"]]).all()  # missing stays missing
        assert p.distance_m == 2.0
    # the mesh's crop on a carried frame follows the last frame's carried head
    assert faces.crops[1] == head_crop(seen[0].people[0])
    assert faces.crops[2] == head_crop(seen[1].people[0])


def test_a_face_not_found_keeps_the_last_body_until_the_next_body_frame() -> None:
    body, faces = _Body(), _Faces(hidden=(1, 2))
    seen = _run(HeadLedPose(body, faces, body_fps=5.0), faces, 5)
    noses = [fp.people[0].keypoints_xy_px[KP["nose"], 0] for fp in seen]
    assert noses[:4] == pytest.approx([100.0, 100.0, 100.0, 130.0])  # frame 3: a body frame
    assert [fp.people[0].head_pose is None for fp in seen] == [False, True, True, False, False]
    # frame 4 moves from frame 3's face, not from the lost one's
    assert noses[4] == pytest.approx(140.0)


def test_reset_runs_the_body_on_the_next_frame_and_close_closes_both() -> None:
    body, faces = _Body(), _Faces()
    pose = HeadLedPose(body, faces, body_fps=5.0)
    _run(pose, faces, 2)
    pose.reset()
    assert body.was_reset
    pose.process(_frames(1)[0])
    assert body.calls == [0, 0]
    pose.close()
    assert body.closed and faces.closed


def test_a_body_rate_needs_a_positive_rate_and_a_backend_with_a_head_stream() -> None:
    with pytest.raises(ValueError, match="above 0"):
        HeadLedPose(_Body(), _Faces(), body_fps=0.0)
    with pytest.raises(ConfigError, match="no head stream"):
        with_default_head_pose(_Body(), "precomputed", body_fps=5.0)
    plain = _Body()
    assert with_default_head_pose(plain, "precomputed") is plain


def test_run_refuses_a_negative_body_rate_in_one_line(tmp_path, capsys) -> None:
    argv = ["run", str(tmp_path / "absent.mp4"), "--detector", "geometric"]
    assert main([*argv, "--out", str(tmp_path / "o"), "--body-fps", "-1"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--body-fps -1" in err[0]


def test_with_the_body_on_every_frame_the_people_are_the_head_pose_streams() -> None:
    from readtheroom.perception.head_pose import WithHeadPose

    class _Both(_Faces):
        def estimate(
            self, rgb: ImageArray, people: tuple[PersonObservation, ...]
        ) -> list[HeadPose | None]:
            return [None if f is None else f.pose for f in self.find_faces(rgb, people)]

        name = "both"

    led_faces, plain_faces = _Both(hidden=(2,)), _Both(hidden=(2,))
    led = _run(HeadLedPose(_Body(), led_faces, body_fps=15.0), led_faces, 5)
    plain = []
    with_head = WithHeadPose(_Body(), plain_faces)
    for frame in _frames(5):
        plain_faces.index = frame.index
        plain.append(with_head.process(frame))
    for a, b in zip(led, plain, strict=True):
        (pa,), (pb,) = a.people, b.people
        assert pa.head_pose == pb.head_pose and pa.bbox_xyxy_px == pb.bbox_xyxy_px
        assert np.array_equal(pa.keypoints_xy_px, pb.keypoints_xy_px, equal_nan=True)


def test_eval_realdata_refuses_a_body_rate_without_the_head_pose_stream(tmp_path) -> None:
    from readtheroom.evaluation.realdata import evaluate_realdata

    with pytest.raises(ConfigError, match="drop --head-pose none"):
        evaluate_realdata(tmp_path, {}, labels=[], head_pose=None, body_fps=5.0)
