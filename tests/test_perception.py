"""Perception units: registry and extras, COCO mapping, distance, tracking, the .task
bundle, the precomputed backend, extract_keypoints and the CLI."""

from __future__ import annotations

import json
import sys
import zipfile
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from readtheroom.cli.main import main
from readtheroom.errors import ConfigError, MissingExtraError
from readtheroom.formats import read_keypoints, table_from_observations, write_keypoints
from readtheroom.perception import (
    POSE_BACKENDS,
    ByteTracker,
    PoseBackend,
    create_backend,
    extract_keypoints,
    shoulder_distance_m,
)
from readtheroom.perception.coco import BLAZEPOSE_TO_COCO, bbox_from_keypoints, blazepose_to_coco
from readtheroom.records import KP, Frame, FramePeople, PersonObservation

# -- registry and extras ---------------------------------------------------------------


def test_registry_names_every_backend() -> None:
    assert {"mediapipe", "rtmlib", "ultralytics", "zed", "precomputed"} <= set(
        POSE_BACKENDS.names()
    )


def test_unknown_backend_lists_known_names() -> None:
    with pytest.raises(ConfigError, match=r"unknown pose backend 'openpose'.*mediapipe.*zed"):
        create_backend("openpose")


@pytest.mark.parametrize(("name", "module"), [("rtmlib", "rtmlib"), ("ultralytics", "ultralytics")])
def test_missing_optional_extra_names_the_pip_extra(
    name: str, module: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setitem(sys.modules, module, None)  # as if not installed
    with pytest.raises(MissingExtraError, match=rf"pip install 'readtheroom\[{name}\]'"):
        create_backend(name)


def test_missing_mediapipe_names_the_pip_extra(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(sys.modules, "mediapipe", None)
    with pytest.raises(MissingExtraError, match=r"readtheroom\[mediapipe\]"):
        create_backend("mediapipe")


# -- COCO mapping ------------------------------------------------------------------------


def test_blazepose_indices_map_to_coco() -> None:
    xy = np.stack([np.arange(33), np.arange(33) + 100], axis=1).astype(np.float32)
    vis = np.full(33, 0.9, np.float32)
    vis[8] = 0.05  # right ear barely visible
    kp, conf = blazepose_to_coco(xy, vis, min_conf=0.1)
    assert kp[KP["nose"], 0] == 0 and kp[KP["left_eye"], 0] == 2 and kp[KP["right_eye"], 0] == 5
    assert kp[KP["left_ear"], 0] == 7 and kp[KP["left_shoulder"], 0] == 11
    assert kp[KP["left_hip"], 0] == 23 and kp[KP["right_ankle"], 0] == 28
    assert np.isnan(kp[KP["right_ear"]]).all() and conf[KP["right_ear"]] == 0
    assert len(BLAZEPOSE_TO_COCO) == 17 and len(set(BLAZEPOSE_TO_COCO)) == 17


def test_bbox_from_keypoints_holds_them() -> None:
    xy = np.array([[10, 20], [30, 80], [np.nan, np.nan]] + [[np.nan, np.nan]] * 14, np.float32)
    conf = np.array([1, 1, 0] + [0] * 14, np.float32)
    box = bbox_from_keypoints(xy, conf, margin=0.1)
    assert box is not None and box[0] < 10 and box[1] < 20 and box[2] > 30 and box[3] > 80
    assert bbox_from_keypoints(xy, np.zeros(17, np.float32)) is None


# -- distance --------------------------------------------------------------------------


def _shoulders(x: float, y: float, half_w: float = 20.0) -> tuple[np.ndarray, np.ndarray]:
    xy = np.full((17, 2), np.nan, np.float32)
    conf = np.zeros(17, np.float32)
    xy[KP["left_shoulder"]] = (x + half_w, y)
    xy[KP["right_shoulder"]] = (x - half_w, y)
    conf[[KP["left_shoulder"], KP["right_shoulder"]]] = 0.9
    return xy, conf


def test_distance_is_mean_valid_depth_at_shoulder_midpoint() -> None:
    depth = np.full((360, 640), 5.0, np.float32)
    depth[90:111, 190:211] = 2.0  # the person
    depth[100, 200] = np.nan  # a hole
    depth[101, 200] = 0.0  # 16UC1 zero = no reading
    xy, conf = _shoulders(200, 100)
    assert shoulder_distance_m(depth, xy, conf, (640, 360), radius_px=8) == pytest.approx(2.0)


def test_distance_scales_to_a_smaller_depth_image() -> None:
    depth = np.full((180, 320), 5.0, np.float32)  # half-size depth, as the ZED often records
    depth[45:56, 95:106] = 1.5
    xy, conf = _shoulders(200, 100)  # RGB pixels of a 640x360 image
    assert shoulder_distance_m(depth, xy, conf, (640, 360), radius_px=8) == pytest.approx(1.5)
    # Without the RGB size the keypoints would be read as depth pixels: another place.
    assert shoulder_distance_m(depth, xy, conf, None, radius_px=8) == pytest.approx(5.0)


def test_distance_nan_without_valid_depth_or_shoulders() -> None:
    xy, conf = _shoulders(200, 100)
    holes = np.full((360, 640), np.nan, np.float32)
    assert np.isnan(shoulder_distance_m(holes, xy, conf, (640, 360)))
    assert np.isnan(shoulder_distance_m(None, xy, conf, (640, 360)))
    assert np.isnan(shoulder_distance_m(np.ones((360, 640), np.float32), xy, conf * 0, (640, 360)))
    far, _ = _shoulders(900, 100)
    assert np.isnan(shoulder_distance_m(np.ones((360, 640), np.float32), far, conf, (640, 360)))


def test_distance_uses_one_shoulder_when_only_one_is_seen() -> None:
    depth = np.full((360, 640), 4.0, np.float32)
    depth[95:106, 215:226] = 3.0
    xy, conf = _shoulders(200, 100)
    conf[KP["right_shoulder"]] = 0.0  # only the left one, at x=220
    assert shoulder_distance_m(depth, xy, conf, (640, 360), radius_px=4) == pytest.approx(3.0)


# -- tracking --------------------------------------------------------------------------


def _box(cx: float, cy: float = 200, w: float = 100, h: float = 250) -> list[float]:
    return [cx - w / 2, cy - h / 2, cx + w / 2, cy + h / 2]


def test_tracker_keeps_ids_for_moving_people() -> None:
    tr = ByteTracker()
    first = tr.update([_box(100), _box(400)], [0.9, 0.9])
    assert len(set(first)) == 2 and (first > 0).all()
    for step in range(1, 30):
        ids = tr.update([_box(400 - 3 * step), _box(100 + 4 * step)], [0.9, 0.9])
        assert list(ids) == [first[1], first[0]]  # order of detections does not matter


def test_tracker_ids_survive_a_short_occlusion_not_a_long_one() -> None:
    tr = ByteTracker(max_lost_frames=15)
    a, b = tr.update([_box(100), _box(400)], [0.9, 0.9])
    for _ in range(10):  # b hidden for 10 frames
        (ida,) = tr.update([_box(100)], [0.9])
        assert ida == a
    assert list(tr.update([_box(100), _box(405)], [0.9, 0.9])) == [a, b]
    for _ in range(16):  # now hidden longer than max_lost_frames
        tr.update([_box(100)], [0.9])
    new = tr.update([_box(100), _box(400)], [0.9, 0.9])
    assert new[0] == a and new[1] not in (a, b)


def test_tracker_weak_detection_keeps_a_track_but_starts_none() -> None:
    tr = ByteTracker()
    (a,) = tr.update([_box(100)], [0.9])
    (same,) = tr.update([_box(102)], [0.3])  # partly occluded: weak but overlapping
    assert same == a
    (none,) = tr.update([_box(500)], [0.3])
    assert none == -1
    tr.reset()
    assert tr.update([_box(100)], [0.9])[0] == 1


# -- the .task bundle ------------------------------------------------------------------


def test_task_bundle_built_once_with_normalization_metadata(tmp_path: Path) -> None:
    pytest.importorskip("mediapipe")
    from mediapipe.tasks.python.metadata import metadata

    from readtheroom.perception.task_bundle import pose_landmarker_bundle

    path = pose_landmarker_bundle(tmp_path)
    stamp = path.stat().st_mtime_ns
    assert pose_landmarker_bundle(tmp_path) == path and path.stat().st_mtime_ns == stamp
    with zipfile.ZipFile(path) as zf:
        assert set(zf.namelist()) == {"pose_detector.tflite", "pose_landmarks_detector.tflite"}
        for member, mean, std in (
            ("pose_detector.tflite", 127.5, 127.5),
            ("pose_landmarks_detector.tflite", 0.0, 255.0),
        ):
            shown = metadata.MetadataDisplayer.with_model_buffer(zf.read(member))
            md = json.loads(shown.get_metadata_json())
            norm = md["subgraph_metadata"][0]["input_tensor_metadata"][0]["process_units"][0]
            assert norm["options"]["mean"] == [mean] and norm["options"]["std"] == [std]


# -- precomputed backend and extract_keypoints -----------------------------------------


def _person(tid: int, x: float, dist: float = float("nan")) -> PersonObservation:
    xy = np.full((17, 2), np.nan, np.float32)
    conf = np.zeros(17, np.float32)
    xy[:7] = [
        [x, 50],
        [x + 5, 45],
        [x - 5, 45],
        [x + 10, 48],
        [x - 10, 48],
        [x + 20, 80],
        [x - 20, 80],
    ]
    conf[:7] = 0.9
    return PersonObservation(tid, (x - 30, 30, x + 30, 200), xy, conf, dist)


class _Synthetic:
    """Grey frames with a depth image: what extract needs of a recording."""

    fps = 10.0
    duration_s = 0.5
    width_px, height_px = 320, 240

    def frames(self, start_s: float | None = None, end_s: float | None = None) -> Iterator[Frame]:
        for i in range(5):
            t = i / self.fps
            if (start_s is None or t >= start_s) and (end_s is None or t <= end_s):
                depth = np.full((120, 160), 2.5, np.float32)
                yield Frame(i, t, np.full((240, 320, 3), 127, np.uint8), depth_m=depth)


@pytest.fixture
def kp_file(tmp_path: Path) -> Path:
    frames = [
        FramePeople(0, 0.0, (_person(1, 100, 3.0), _person(2, 220))),
        FramePeople(1, 0.1, (_person(1, 102, 3.0),)),
        FramePeople(3, 0.3, (_person(2, 225),)),
    ]
    path = tmp_path / "kp.parquet"
    write_keypoints(path, table_from_observations(frames), {"fps": 10.0, "source": "sim"})
    return path


def test_precomputed_serves_stored_people_by_frame(kp_file: Path) -> None:
    backend = create_backend("precomputed", path=kp_file)
    assert isinstance(backend, PoseBackend)
    frames = list(_Synthetic().frames())
    out = [backend.process(f) for f in frames]
    assert [len(o.people) for o in out] == [2, 1, 0, 1, 0]  # frames 2, 4: nobody
    p1 = out[0].people[0]
    assert p1.track_id == 1 and p1.distance_m == pytest.approx(3.0)  # stored distance kept
    # A stored NaN distance is filled from the frame's depth (2.5 m everywhere).
    assert out[0].people[1].distance_m == pytest.approx(2.5)
    np.testing.assert_allclose(p1.keypoints_xy_px[:7, 0], [100, 105, 95, 110, 90, 120, 80])


def test_extract_keypoints_table_and_metadata(kp_file: Path) -> None:
    df = extract_keypoints(_Synthetic(), "precomputed", path=kp_file, start_s=0.05)
    assert list(df["frame"]) == [1, 3] and list(df["track_id"]) == [1, 2]
    assert df.attrs["source"] == "precomputed" and df.attrs["frames"] == 4
    assert df.attrs["width_px"] == 320 and df.attrs["fps"] == 10.0
    assert df["distance_m"].tolist() == pytest.approx([3.0, 2.5])


def test_extract_keypoints_empty_recording_is_an_empty_table(kp_file: Path) -> None:
    df = extract_keypoints(_Synthetic(), "precomputed", path=kp_file, start_s=0.35)
    assert isinstance(df, pd.DataFrame) and len(df) == 0 and "nose_x" in df.columns


# -- CLI -------------------------------------------------------------------------------


@pytest.mark.realdata
def test_cli_keypoints_writes_the_schema(
    realdata: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "kp.parquet"
    video = realdata / "two_girls_turns.mp4"
    code = main(["keypoints", str(video), "--out", str(out), "--start", "1.0", "--end", "1.4"])
    assert code == 0
    df = read_keypoints(out)
    assert df.attrs["source"] == "mediapipe" and df.attrs["width_px"] == 1280
    assert df.attrs["height_px"] == 720 and df.attrs["fps"] == pytest.approx(30.0)
    assert df["t_s"].min() >= 1.0 - 1e-6 and df["t_s"].max() <= 1.4 + 1e-6
    assert df["track_id"].nunique() == 2
    err = capsys.readouterr().err
    assert "frame" in err  # the tqdm progress bar went to stderr


def test_cli_keypoints_bad_input_is_one_line_exit_2(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    missing = tmp_path / "nope.mp4"
    assert main(["keypoints", str(missing), "--out", str(tmp_path / "o.parquet")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "nope.mp4" in err
    assert main(["keypoints", str(missing), "--pose", "nope", "--out", "o.parquet"]) == 2
    assert "choose one of" in capsys.readouterr().err
    assert main(["keypoints", str(missing), "--option", "novalue", "--out", "o.parquet"]) == 2
    assert "KEY=VALUE" in capsys.readouterr().err


def test_bad_backend_options_are_config_errors_naming_the_options() -> None:
    with pytest.raises(ConfigError, match=r"'precomputed'.*unexpected.*options are: path"):
        create_backend("precomputed", paht="kp.parquet")
    with pytest.raises(ConfigError, match=r"path=KP\.parquet"):
        create_backend("precomputed")


def test_crop_window_pads_outside_the_image() -> None:
    pytest.importorskip("mediapipe")
    from readtheroom.perception.head_pose import cut_square as _crop  # the backend's crop
    from readtheroom.perception.mediapipe_backend import _follow_window

    img = np.arange(20 * 30 * 3, dtype=np.uint8).reshape(20, 30, 3)
    inner = _crop(img, 5, 2, 10)
    np.testing.assert_array_equal(inner, img[2:12, 5:15])
    edge = _crop(img, -4, 15, 10)  # leaves the image on the left and the bottom
    assert edge.shape == (10, 10, 3)
    np.testing.assert_array_equal(edge[:5, 4:], img[15:20, 0:6])
    assert (edge[5:] == 0).all() and (edge[:, :4] == 0).all()
    # The window follows a person who moved, in capped steps, not in one jump.
    window = np.array([0.0, 0.0, 100.0])
    pts = np.array([[150, 40], [170, 60]], np.float32)  # far right, and much smaller
    moved = _follow_window(window, pts, np.ones(2, np.float32))
    centre = moved[:2] + moved[2] / 2
    np.testing.assert_allclose(centre, [58.0, 50.0])  # 8% of the side per frame, x only
    assert moved[2] == pytest.approx(100.0 * np.exp(-0.08))


def _skeleton(head_x: float, feet: tuple[float, float]) -> np.ndarray:
    """33 BlazePose landmarks: the 11 face points around ``head_x``, the rest spread
    from the shoulders down to the extrapolated ``feet`` (x of the two lowest points)."""
    xy = np.zeros((33, 2), np.float32)
    xy[:11] = np.column_stack((head_x + np.linspace(-20, 20, 11), np.linspace(90, 110, 11)))
    xy[11:31] = np.column_stack(
        (np.linspace(head_x - 60, head_x + 60, 20), np.linspace(150, 600, 20))
    )
    xy[31:] = [[feet[0], 760], [feet[1], 770]]
    return xy


def test_two_followers_on_one_head_are_one_person() -> None:
    """woman_frontal.mp4 at 640x360: a spurious face's window found the woman already
    followed; the two skeletons shared the head (IoU 0.94) but extrapolated the legs
    below the frame differently (whole-body IoU 0.57), and a second track was born."""
    pytest.importorskip("mediapipe")
    from readtheroom.perception.mediapipe_backend import _extent, _Follower, _same_person
    from readtheroom.perception.tracking import iou_matrix

    window = np.zeros(3)
    old = _Follower(landmarker=None, window=window, xy_px=_skeleton(220.0, (110.0, 300.0)))
    dup = _Follower(landmarker=None, window=window, xy_px=_skeleton(222.0, (360.0, 380.0)))
    assert float(iou_matrix(_extent(old.xy_px), _extent(dup.xy_px))[0, 0]) < 0.6
    assert _same_person(old, dup) and _same_person(dup, old)
    # a second person beside her (heads a head-width apart) is not merged
    other = _Follower(landmarker=None, window=window, xy_px=_skeleton(300.0, (200.0, 380.0)))
    assert not _same_person(old, other)
    assert not _same_person(old, _Follower(landmarker=None, window=window))  # no skeleton
