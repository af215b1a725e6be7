"""The optional and recorded-skeleton backends, tested as far as they run here.

rtmlib and ultralytics cannot fetch weights offline, so their conversion of a raw model
output (arrays shaped like the real ones) is tested, and running a model is skipped.
The zed backend is tested on real ``zed_msgs/msg/ObjectsStamped`` messages built with the
recordings typestore and round-tripped through CDR, as they come out of a bag.
"""

from __future__ import annotations

import importlib.util
import sys
from types import SimpleNamespace
from typing import Any

import numpy as np
import pytest

from readtheroom.errors import ConfigError, MissingExtraError, PerceptionError
from readtheroom.perception import POSE_BACKENDS, ByteTracker, PoseBackend, create_backend
from readtheroom.perception.rtmlib_backend import people_from_rtmlib
from readtheroom.perception.ultralytics_backend import people_from_ultralytics
from readtheroom.perception.zed_backend import ZED_TO_COCO, people_from_zed
from readtheroom.records import KP, Frame, FramePeople
from registry_contract import (
    check_declares_its_name_and_options_once,
    check_options_are_refused_in_one_line,
)

# -- rtmlib ----------------------------------------------------------------------------


def _coco_person(cx: float, top: float, scale: float = 1.0) -> np.ndarray:
    """17 COCO keypoints of an upright person: head at ``top``, hips ~200 px lower."""
    rel = np.array(
        [[0, 0], [6, -5], [-6, -5], [12, 0], [-12, 0], [30, 50], [-30, 50], [40, 110],
         [-40, 110], [45, 170], [-45, 170], [20, 200], [-20, 200], [22, 290], [-22, 290],
         [22, 380], [-22, 380]],
        dtype=np.float32,
    )  # fmt: skip
    # COCO "left" is the person's left: on the image's right for a person facing us.
    return rel * scale + np.array([cx, top], np.float32)


def test_rtmlib_raw_output_to_tracked_coco() -> None:
    tracker = ByteTracker()
    ids_seen = []
    for step in range(5):
        kps = np.stack([_coco_person(200 + step, 50), _coco_person(600 - step, 60)])
        scores = np.full((2, 17), 0.9, np.float32)
        scores[0, KP["left_ear"]] = 0.1  # a hidden ear
        scores[1, :] *= 1.3  # SimCC peaks can exceed 1
        bboxes = np.array([[150, 30, 250, 440], [550, 40, 650, 450]], np.float32)
        people = people_from_rtmlib(bboxes, kps, scores, tracker, image_size=(800, 480))
        assert len(people) == 2
        ids_seen.append(tuple(p.track_id for p in people))
        a, b = people
        assert np.isnan(a.keypoints_xy_px[KP["left_ear"]]).all() and a.keypoint_conf[3] == 0
        assert b.keypoint_conf.max() <= 1.0
        assert b.keypoints_xy_px[KP["nose"], 0] == pytest.approx(600 - step)
    assert len(set(ids_seen)) == 1  # stable ids


def test_rtmlib_no_person_is_empty() -> None:
    people = people_from_rtmlib(
        np.zeros((0, 4)), np.zeros((0, 17, 2)), np.zeros((0, 17)), ByteTracker()
    )
    assert people == ()


@pytest.mark.skipif(
    importlib.util.find_spec("rtmlib") is None,
    reason="rtmlib extra not installed, and its ONNX weights cannot be downloaded here",
)
def test_rtmlib_backend_refuses_missing_local_models() -> None:
    from readtheroom.errors import ConfigError

    with pytest.raises(ConfigError, match="not found"):
        create_backend("rtmlib", det="/nonexistent/yolox.onnx", pose="/nonexistent/rtm.onnx")


# -- ultralytics -----------------------------------------------------------------------


def _ul_result(ids: list[int] | None, kps: np.ndarray, conf: np.ndarray | None) -> Any:
    n = len(kps)
    boxes = np.array(
        [
            [k[:, 0].min() - 10, k[:, 1].min() - 10, k[:, 0].max() + 10, k[:, 1].max() + 10]
            for k in kps
        ]
    )
    return SimpleNamespace(
        boxes=SimpleNamespace(
            xyxy=boxes, id=None if ids is None else np.array(ids, float), conf=np.full(n, 0.9)
        ),
        keypoints=SimpleNamespace(xy=kps, conf=conf),
    )


def test_ultralytics_result_to_coco() -> None:
    kps = np.stack([_coco_person(200, 50), _coco_person(500, 50)])
    kps[1, KP["right_ankle"]] = 0.0  # ultralytics writes unseen keypoints as (0, 0)
    conf = np.full((2, 17), 0.8, np.float32)
    people = people_from_ultralytics(_ul_result([7, 3], kps, conf), image_size=(800, 480))
    assert [p.track_id for p in people] == [3, 7]
    p7 = people[1]
    np.testing.assert_allclose(p7.keypoints_xy_px[KP["nose"]], [200, 50])
    p3 = people[0]
    assert np.isnan(p3.keypoints_xy_px[KP["right_ankle"]]).all() and p3.keypoint_conf[16] == 0
    # Before the tracker confirms anyone, ids are None: nobody is reported yet.
    assert people_from_ultralytics(_ul_result(None, kps, conf)) == ()
    # Models without keypoint confidences: seen keypoints count as confident.
    (p,) = people_from_ultralytics(_ul_result([1], kps[:1], None))
    assert (p.keypoint_conf == 1.0).all()


def test_ultralytics_refuses_a_model_name_it_would_download() -> None:
    if importlib.util.find_spec("ultralytics") is None:
        pytest.skip("ultralytics extra not installed (its missing-extra error is tested elsewhere)")
    from readtheroom.errors import ConfigError

    with pytest.raises(ConfigError, match="not a local file"):
        create_backend("ultralytics", weights="yolo11n-pose.pt")


# -- zed -------------------------------------------------------------------------------


def _zed_objects(
    body_format: int, people: list[tuple[int, np.ndarray]], legacy: bool = False
) -> Any:
    """A real zed_msgs/msg/ObjectsStamped (typestore classes), through CDR and back."""
    from readtheroom.recordings.typestore import default_typestore, deserialize_zed_objects

    st = default_typestore()
    types = st.types
    kp2f = types["zed_msgs/msg/Keypoint2Df"]
    kp2i = types["zed_msgs/msg/Keypoint2Di"]
    kp3 = types["zed_msgs/msg/Keypoint3D"]
    objects = []
    for track_id, skel in people:
        pts = np.full((70, 2), -1.0, np.float32)
        pts[: len(skel)] = skel
        lo, hi = skel.min(axis=0), skel.max(axis=0)
        corners = [(lo[0], lo[1]), (hi[0], lo[1]), (hi[0], hi[1]), (lo[0], hi[1])]
        conf = np.full(70, np.nan, np.float32)
        conf[: len(skel)] = 80.0
        zero3 = types["zed_msgs/msg/BoundingBox3D"](corners=[kp3(kp=np.zeros(3, np.float32))] * 8)
        objects.append(
            types["zed_msgs/msg/Object"](
                label="Person", label_id=track_id, sublabel="", confidence=90.0,
                position=np.array([0.5, 0.0, 2.0], np.float32),
                position_covariance=np.zeros(6, np.float32), velocity=np.zeros(3, np.float32),
                tracking_available=True, tracking_state=1, action_state=0,
                bounding_box_2d=types["zed_msgs/msg/BoundingBox2Di"](
                    corners=[kp2i(kp=np.array(c, np.uint32)) for c in corners]
                ),
                bounding_box_3d=zero3, dimensions_3d=np.zeros(3, np.float32),
                skeleton_available=True, body_format=body_format,
                head_bounding_box_2d=types["zed_msgs/msg/BoundingBox2Df"](
                    corners=[kp2f(kp=np.zeros(2, np.float32))] * 4
                ),
                head_bounding_box_3d=zero3, head_position=np.zeros(3, np.float32),
                skeleton_2d=types["zed_msgs/msg/Skeleton2D"](keypoints=[kp2f(kp=p) for p in pts]),
                skeleton_3d=types["zed_msgs/msg/Skeleton3D"](
                    keypoints=[kp3(kp=np.zeros(3, np.float32))] * 70
                ),
                skeleton_keypoint_confidence=conf,
            )
        )  # fmt: skip
    header = types["std_msgs/msg/Header"](
        stamp=types["builtin_interfaces/msg/Time"](sec=1, nanosec=0), frame_id="zed_left"
    )
    msg = types["zed_msgs/msg/ObjectsStamped"](header=header, objects=objects)
    return deserialize_zed_objects(bytes(st.serialize_cdr(msg, "zed_msgs/msg/ObjectsStamped")))


def _zed_skeleton(fmt: str, coco: np.ndarray, n_points: int) -> np.ndarray:
    """A skeleton in ZED layout ``fmt`` whose COCO keypoints are ``coco``."""
    skel = np.full((n_points, 2), -1.0, np.float32)
    for i, j in enumerate(ZED_TO_COCO[fmt]):
        skel[j] = coco[i]
    return skel


@pytest.mark.parametrize(
    ("fmt", "value", "n"), [("BODY_18", 0, 18), ("BODY_34", 1, 34), ("BODY_38", 2, 38)]
)
def test_zed_objects_to_coco(fmt: str, value: int, n: int) -> None:
    a, b = _coco_person(300, 80), _coco_person(700, 90)
    b[KP["left_ear"]] = -1  # the SDK's "not seen"
    msg = _zed_objects(value, [(4, _zed_skeleton(fmt, a, n)), (9, _zed_skeleton(fmt, b, n))])
    people = people_from_zed(msg, image_size=(1280, 720))
    assert [p.track_id for p in people] == [4, 9]
    pa, pb = people
    np.testing.assert_allclose(pa.keypoints_xy_px, a, atol=1e-4)
    assert pa.keypoint_conf == pytest.approx(np.full(17, 0.8))
    assert np.isnan(pb.keypoints_xy_px[KP["left_ear"]]).all() and pb.keypoint_conf[3] == 0
    # No depth image: the ZED's own 3D position gives the distance.
    assert pa.distance_m == pytest.approx(np.hypot(0.5, 2.0), rel=1e-5)
    x1, y1, x2, y2 = pa.bbox_xyxy_px
    assert (
        x1 <= a[:, 0].min() and x2 >= a[:, 0].max() and y1 <= a[:, 1].min() and y2 >= a[:, 1].max()
    )


def test_zed_depth_beats_the_sdk_position_and_legacy_layout_works() -> None:
    a = _coco_person(300, 80)
    skel = _zed_skeleton("BODY_34", a, 34)
    obj = SimpleNamespace(  # the pre-4.2.5 Object layout: no keypoint confidences
        label="Person", label_id=2, confidence=70.0, tracking_state=1,
        position=np.array([0.0, 0.0, 3.0]), skeleton_available=True, body_format=1,
        skeleton_2d=SimpleNamespace(keypoints=[SimpleNamespace(kp=p) for p in skel]),
        bounding_box_2d=SimpleNamespace(
            corners=[SimpleNamespace(kp=np.array(c)) for c in ((250, 60), (350, 60), (350, 480), (250, 480))]
        ),
    )  # fmt: skip
    depth = np.full((720, 1280), 1.75, np.float32)
    (p,) = people_from_zed(SimpleNamespace(objects=[obj]), depth_m=depth, image_size=(1280, 720))
    assert p.distance_m == pytest.approx(1.75)
    assert p.keypoint_conf[KP["nose"]] == pytest.approx(0.7)  # the object's confidence


def test_zed_backend_needs_a_bag() -> None:
    from readtheroom.errors import ConfigError

    with pytest.raises(ConfigError, match="recording=PATH"):
        create_backend("zed")


def test_zed_index_maps_match_the_sdk_names() -> None:
    # Indices from the ZED SDK's BODY_18 / BODY_34 / BODY_38 keypoint enums.
    sdk = {
        "BODY_18": {"nose": 0, "left_eye": 15, "right_ear": 16, "left_shoulder": 5, "right_hip": 8},
        "BODY_34": {"nose": 27, "left_eye": 28, "left_ear": 29, "right_eye": 30, "left_hip": 18},
        "BODY_38": {
            "nose": 5,
            "right_eye": 7,
            "left_ear": 8,
            "right_shoulder": 13,
            "left_ankle": 22,
        },
    }
    for fmt, names in sdk.items():
        for name, index in names.items():
            assert ZED_TO_COCO[fmt][KP[name]] == index, (fmt, name)


class _FakeBag:
    """Stands in for an open bag recording: the backend reads ``messages(topic)``."""

    path = "fake_bag"
    fps = 15.0

    def __init__(self, msgs: list[tuple[float, Any]]) -> None:
        self._msgs = msgs

    def info(self) -> Any:
        topic = SimpleNamespace(
            name="/zed/body_trk/skeletons", msgtype="zed_msgs/msg/ObjectsStamped"
        )
        return SimpleNamespace(topics=(topic,))

    def messages(self, topic: str) -> list[tuple[float, Any]]:
        assert topic == "/zed/body_trk/skeletons"
        return self._msgs


def test_zed_backend_serves_the_message_nearest_in_time() -> None:
    from readtheroom.records import Frame

    msgs = [
        (i / 15.0, _zed_objects(1, [(5, _zed_skeleton("BODY_34", _coco_person(300 + i, 80), 34))]))
        for i in (0, 1, 3)
    ]
    backend = create_backend("zed", recording=_FakeBag(msgs))
    rgb = np.zeros((720, 1280, 3), np.uint8)
    got = [backend.process(Frame(i, i / 15.0 + 0.01, rgb)) for i in range(5)]
    assert [len(g.people) for g in got] == [1, 1, 0, 1, 0]  # frames 2, 4: no message near
    assert got[3].people[0].keypoints_xy_px[KP["nose"], 0] == pytest.approx(303)
    backend.close()


# -- contract: every registered backend, built in or added as a module or entry point ---

REGISTERED = POSE_BACKENDS.names()


@pytest.mark.parametrize("name", REGISTERED)
def test_contract_declares_its_name_and_options_once(name: str) -> None:
    check_declares_its_name_and_options_once(POSE_BACKENDS, name)


@pytest.mark.parametrize("name", REGISTERED)
def test_contract_options_are_checked_with_one_line_naming_them(name: str) -> None:
    check_options_are_refused_in_one_line(POSE_BACKENDS, name, create_backend)


@pytest.mark.parametrize("name", REGISTERED)
def test_contract_missing_extra_names_the_pip_extra(
    name: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    plugin = POSE_BACKENDS.plugin(name)
    if not plugin.requires:
        pytest.skip(f"{name} needs no optional dependency")
    for module in plugin.requires:
        monkeypatch.setitem(sys.modules, module, None)  # as if not installed
    with pytest.raises(MissingExtraError, match=rf"pip install 'readtheroom\[{plugin.extra}\]'"):
        create_backend(name)


@pytest.mark.parametrize("name", REGISTERED)
def test_contract_streams_frames(name: str) -> None:
    """``process`` on frames in time order, ``reset``, ``close`` twice. Backends that
    cannot run here on their defaults (an input file to name, an extra or weights not
    installed) skip; their own tests above cover them."""
    try:
        backend = create_backend(name)
    except (ConfigError, PerceptionError) as err:
        pytest.skip(f"{name} needs more than its defaults here: {err}")
    assert isinstance(backend, PoseBackend) and backend.name == name
    blank = np.zeros((120, 160, 3), np.uint8)
    try:
        got = [backend.process(Frame(i, i / 15.0, blank)) for i in range(3)]
        backend.reset()
        again = backend.process(Frame(0, 0.0, blank))
    finally:
        backend.close()
    backend.close()  # idempotent
    assert [g.frame_index for g in got] == [0, 1, 2] and again.frame_index == 0
    assert all(isinstance(g, FramePeople) and g.people == () for g in [*got, again])
