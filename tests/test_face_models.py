"""The face mesh through LiteRT (perception.face_models) is MediaPipe's graph's face mesh.

The real crops are the two girls' head crops of two_girls_turns.mp4 (native size) at
three frames, as ``head_crop`` cut them from the keypoints of ``eval realdata``: both
faces frontal (1.0 s), the left girl turned away (3.3 s), and the right girl's crop
running off the top of the frame (5.0 s, zero-padded).
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

from readtheroom.errors import ConfigError, MissingExtraError
from readtheroom.perception.face_models import FULL_RANGE, FaceDetector, LiteFaceMesh, RotatedRect
from readtheroom.perception.head_pose import (
    HEAD_POSE_ESTIMATORS,
    RUNTIMES,
    FaceMeshOptions,
    cut_square,
    head_pose_from_landmarks,
)
from readtheroom.perception.litert import ssd_anchor_centres
from readtheroom.recordings import open_recording

pytest.importorskip("mediapipe")
pytest.importorskip("ai_edge_litert")

# frame index -> the (x0, y0, side) head crops of the left and right girl
CROPS = {
    30: [(248, 91, 337), (736, 99, 389)],
    100: [(298, 117, 274), (729, 97, 377)],
    150: [(324, 139, 286), (746, -16, 358)],
}
# bench/RESULTS.md, issue 17 session 9: over the 5,943 real crops where both find a face
# (every clip, native and 640x360) the two runtimes' landmarks differ by 0.02-0.03 px
# (median) and 0.07-0.13 px (95th percentile); their poses by 0.03 deg (median) and at
# most 2.1 deg, under 0.3 deg on two_girls_turns' 142 faces (every third frame, native).
# The ROI is the graph's to a few tenths of a pixel (the test below); the rest is, most
# likely, rounding inside the two builds (OpenCV, TFLite). Fifteen times the median and
# a max well above the p95 leave room for another CPU's rounding, yet catch any step
# done otherwise (a wrong ROI scale, rotation or letterbox moves landmarks by pixels).
MEDIAN_PX, WORST_PX, POSE_DEG = 0.5, 3.0, 1.5


@pytest.fixture(scope="module")
def crops(realdata: Path) -> list[np.ndarray]:
    out = []
    with open_recording(realdata / "two_girls_turns.mp4") as rec:
        for frame in rec.frames(start_s=0.9, end_s=5.1):
            for box in CROPS.get(frame.index, []):
                out.append(cut_square(frame.rgb, *box))
    assert len(out) == 6
    return out


@pytest.fixture(scope="module")
def lite() -> LiteFaceMesh:
    return LiteFaceMesh(min_face_score=0.3)


@pytest.mark.realdata
def test_litert_and_graph_find_the_same_faces_and_landmarks(
    crops: list[np.ndarray], lite: LiteFaceMesh
) -> None:
    from readtheroom.perception.head_pose import GraphFaceMesh

    graph = GraphFaceMesh(tracking=False, min_face_score=0.3)
    try:
        for crop in crops:
            side = crop.shape[0]
            want, got = graph.process(crop), lite.process(crop)
            assert want is not None and got is not None  # every one of these holds a face
            want, got = want * side, got * side
            dist = np.linalg.norm(want[:, :2] - got[:, :2], axis=1)
            assert np.median(dist) < MEDIAN_PX and dist.max() < WORST_PX, (
                np.median(dist),
                dist.max(),
            )
            a, b = head_pose_from_landmarks(want), head_pose_from_landmarks(got)
            for x, y in (
                (a.yaw_deg, b.yaw_deg),
                (a.pitch_deg, b.pitch_deg),
                (a.roll_deg, b.roll_deg),
            ):
                assert abs(x - y) < POSE_DEG, (a, b)
    finally:
        graph.close()


@pytest.mark.realdata
def test_the_landmark_roi_is_the_graphs_on_turned_faces(
    crops: list[np.ndarray], lite: LiteFaceMesh
) -> None:
    # A face turned a quarter makes the ROI turn (by about 60-70 deg: the detector's
    # eyes are not the true ones there): the graph's own ROI, read from its
    # face_rects_from_detections stream, is the one to match, in place, size and angle.
    # Measured: 0.08 px and 0.25 deg apart; a wrong sign of the angle, scale or centre
    # is pixels or degrees off.
    from readtheroom.perception.face_models import landmarks_roi
    from readtheroom.perception.native_logs import import_mediapipe

    solution_base = import_mediapipe("the test", "mediapipe.python.solution_base")
    face_mesh = import_mediapipe("the test", "mediapipe.python.solutions.face_mesh")

    graph = solution_base.SolutionBase(
        binary_graph_path=face_mesh._BINARYPB_FILE_PATH,
        side_inputs={"num_faces": 1, "with_attention": False, "use_prev_landmarks": False},
        calculator_params={
            "facedetectionshortrangecpu__facedetectionshortrange__facedetection__"
            "TensorsToDetectionsCalculator.min_score_thresh": 0.3
        },
        outputs=["face_rects_from_detections"],
    )
    try:
        for turns in (-1, 1):
            img = np.ascontiguousarray(np.rot90(crops[0], k=turns))
            side = img.shape[0]
            rect = graph.process({"image": img}).face_rects_from_detections[0]
            face = lite.detector.detect(img)
            assert face is not None
            roi = landmarks_roi(face)
            assert abs(np.rad2deg(roi.rotation_rad)) > 45  # the turned path is exercised
            assert abs(roi.centre_x_px - rect.x_center * side) < 0.5
            assert abs(roi.centre_y_px - rect.y_center * side) < 0.5
            assert abs(roi.width_px - rect.width * side) < 1.0
            assert abs(np.rad2deg(roi.rotation_rad - rect.rotation)) < 1.0
    finally:
        graph.close()


def test_no_face_on_a_blank_or_flat_crop(lite: LiteFaceMesh) -> None:
    assert lite.process(np.zeros((200, 200, 3), dtype=np.uint8)) is None
    assert lite.process(np.full((300, 300, 3), 128, dtype=np.uint8)) is None


def test_the_short_range_detector_has_896_anchors_on_two_grids() -> None:
    anchors = ssd_anchor_centres((8, 16, 16, 16), 128)
    assert anchors.shape == (896, 2)
    # stride 8: 16x16 cells, two anchors each; then stride 16: 8x8 cells, six each
    assert np.allclose(anchors[:2], [0.5 / 16, 0.5 / 16])
    assert np.allclose(anchors[511], [15.5 / 16, 15.5 / 16])
    assert np.allclose(anchors[512:518], [0.5 / 8, 0.5 / 8])
    assert np.allclose(anchors[-1], [7.5 / 8, 7.5 / 8])


def test_a_rotated_rect_maps_its_corners_where_opencv_puts_them() -> None:
    cv2 = pytest.importorskip("cv2")
    rect = RotatedRect(50.0, 40.0, 30.0, 20.0, np.deg2rad(25.0))
    want = cv2.boxPoints(((50.0, 40.0), (30.0, 20.0), 25.0))
    assert np.allclose(rect.corners(), want, atol=1e-4)
    uv = np.array([[0.0, 1.0], [0.0, 0.0], [1.0, 0.0], [1.0, 1.0]])
    assert np.allclose(rect.to_image(uv), want, atol=1e-4)


def test_litert_missing_names_the_pip_extra(monkeypatch: pytest.MonkeyPatch) -> None:
    for module in ("ai_edge_litert", "ai_edge_litert.interpreter"):
        monkeypatch.setitem(sys.modules, module, None)  # as if not installed
    with pytest.raises(MissingExtraError, match=r"ai-edge-litert.*readtheroom\[mediapipe\]"):
        HEAD_POSE_ESTIMATORS.create("facemesh")


def test_the_runtime_option_has_its_choices_and_tracking_needs_the_graph() -> None:
    assert RUNTIMES == ("litert", "graph") and FaceMeshOptions().runtime == "litert"
    with pytest.raises(ConfigError, match="runtime='onnx': choose one of litert, graph"):
        HEAD_POSE_ESTIMATORS.create("facemesh", runtime="onnx")
    with pytest.raises(ConfigError, match="runtime=graph"):
        HEAD_POSE_ESTIMATORS.create("facemesh", tracking=True)


@pytest.mark.realdata
def test_the_full_range_detector_finds_the_graphs_faces(realdata: Path) -> None:
    """The mediapipe backend's person finder: MediaPipe's FaceDetection(model_selection=1)
    against ours at its effective threshold, 0.6 (its subgraph's own, whatever
    min_detection_confidence says). Over every 10th frame of the real clips at 640 px the
    two found the same number of faces on 304 of 304 frames, corners a median 0.05 px
    and at most 3 px apart (bench/RESULTS.md, issue 17 session 9 (lead))."""
    cv2 = pytest.importorskip("cv2")
    from mediapipe.python.solutions import face_detection

    ours = FaceDetector(FULL_RANGE, 0.6, "test")
    graph = face_detection.FaceDetection(model_selection=1, min_detection_confidence=0.5)
    found = 0
    try:
        with open_recording(realdata / "two_girls_turns.mp4") as rec:
            for frame in rec.frames(end_s=4.0):
                if frame.index % 20:
                    continue
                rgb = np.ascontiguousarray(
                    cv2.resize(frame.rgb, (640, 360), interpolation=cv2.INTER_AREA)
                )
                want = graph.process(rgb).detections or []
                got = ours.detect_all(rgb)
                assert len(got) == len(want), f"frame {frame.index}"
                for mine, theirs in zip(got, want, strict=True):
                    b = theirs.location_data.relative_bounding_box
                    corners = (
                        b.xmin * 640,
                        b.ymin * 360,
                        (b.xmin + b.width) * 640,
                        (b.ymin + b.height) * 360,
                    )
                    assert np.allclose(mine.box_px, corners, atol=WORST_PX)
                    assert mine.score == pytest.approx(theirs.score[0], abs=0.01)
                found += len(got)
    finally:
        graph.close()
    assert found >= 10  # both girls on most of the 6 frames


def test_the_full_range_anchors_are_one_a_cell() -> None:
    anchors = ssd_anchor_centres(
        FULL_RANGE.strides, FULL_RANGE.input_px, FULL_RANGE.anchors_per_layer
    )
    assert anchors.shape == (2304, 2)  # FaceDetectionFullRange's num_boxes: 48 x 48 cells
    assert np.allclose(anchors[:2], [[0.5 / 48, 0.5 / 48], [1.5 / 48, 0.5 / 48]])
