"""BlazePose through LiteRT (perception.pose_models) against MediaPipe's own graph.

Agreement is checked on real frames (../shared/realdata). The two cannot agree to the
bit: the warps round differently, and the tracked ROI feeds back, so a pixel of
difference on one frame moves the next frame's crop. Measured (bench/RESULTS.md, issue 17
session 9): one frame from a fresh start (detector path, no smoothing) differs by a
median 0.4-0.5 px on a 640 px crop; MediaPipeBackend at 640x360 and 3 Hz, over whole
clips, by a median 0.3-5 px on the head keypoints, no more than the graph's own jitter
between two identical frames (2-8 px). The tolerances sit above those figures and below
what a missing step gives: without the heatmap refinement the first frame below is off by
a median 3.5 px; the best detection instead of NMS's weighted one gave 4.4 px on another.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

from readtheroom.errors import MissingExtraError
from readtheroom.options import OptionError, option_specs
from readtheroom.records import Frame, ImageArray

pytest.importorskip("mediapipe")
pytest.importorskip("ai_edge_litert")

from readtheroom.perception.litert import mediapipe_modules_dir
from readtheroom.perception.mediapipe_backend import (
    MediaPipeBackend,
    MediaPipeOptions,
)
from readtheroom.perception.native_logs import quiet_native_logs
from readtheroom.perception.pose_models import (
    LitePoseTracker,
    PoseModels,
    read_models,
)
from readtheroom.perception.task_bundle import pose_landmarker_bundle


def _frames(path: Path, every: int, count: int, width: int = 640) -> list[tuple[float, ImageArray]]:
    import av
    import cv2

    out: list[tuple[float, ImageArray]] = []
    with av.open(str(path)) as c:
        for i, f in enumerate(c.decode(c.streams.video[0])):
            if i % every:
                continue
            rgb = f.to_ndarray(format="rgb24")
            h = round(width * rgb.shape[0] / rgb.shape[1])
            out.append((float(f.time), cv2.resize(rgb, (width, h), interpolation=cv2.INTER_AREA)))
            if len(out) == count:
                break
    return out


def _square(rgb: ImageArray) -> ImageArray:
    side = max(rgb.shape[:2])
    out = np.zeros((side, side, 3), dtype=np.uint8)
    out[: rgb.shape[0], : rgb.shape[1]] = rgb
    return out


def test_first_frame_matches_the_graph(realdata: Path) -> None:
    """Detector, ROI, warp, landmarks and heatmap refinement, as the graph's first call."""
    import mediapipe as mp
    from mediapipe.tasks.python import BaseOptions, vision

    _, rgb = _frames(realdata / "woman_frontal.mp4", every=100, count=2)[1]
    crop = _square(rgb)
    opts = vision.PoseLandmarkerOptions(
        base_options=BaseOptions(model_asset_path=str(pose_landmarker_bundle())),
        running_mode=vision.RunningMode.IMAGE,
        num_poses=1,
    )
    with quiet_native_logs():
        graph = vision.PoseLandmarker.create_from_options(opts)
    try:
        result = graph.detect(mp.Image(image_format=mp.ImageFormat.SRGB, data=crop))
    finally:
        graph.close()
    assert result.pose_landmarks, "the graph finds the woman: the frame is a fair test"
    want = np.array([[m.x, m.y] for m in result.pose_landmarks[0]])
    want_vis = np.array([m.visibility for m in result.pose_landmarks[0]])
    got = LitePoseTracker(PoseModels(*read_models(mediapipe_modules_dir("test")), 0.5))
    pose = got.detect_for_video(crop, 0)
    assert pose is not None
    err_px = np.linalg.norm((pose.xy - want) * crop.shape[0], axis=1)
    assert np.median(err_px) < 1.5, err_px
    assert np.abs(pose.visibility - want_vis).max() < 0.1


def test_backend_runtimes_agree_on_a_clip(realdata: Path) -> None:
    """MediaPipeBackend both ways on the same 3 Hz frames: same people, close heads."""
    frames = _frames(realdata / "woman_frontal.mp4", every=8, count=8)
    results = {}
    for runtime in ("graph", "litert"):
        with MediaPipeBackend(MediaPipeOptions(runtime=runtime)) as backend:
            results[runtime] = [
                backend.process(Frame(index=i, t_s=t, rgb=rgb)) for i, (t, rgb) in enumerate(frames)
            ]
    head_err = []
    for g, lite in zip(results["graph"], results["litert"], strict=True):
        assert [p.track_id for p in g.people] == [p.track_id for p in lite.people]
        for a, b in zip(g.people, lite.people, strict=True):
            e = np.linalg.norm(a.keypoints_xy_px[:5] - b.keypoints_xy_px[:5], axis=1)
            head_err.extend(e[np.isfinite(e)])
    assert len(head_err) >= 5 * 6
    assert np.median(head_err) < 5.0, head_err


def test_runtime_choices() -> None:
    spec = {s.name: s for s in option_specs(MediaPipeOptions)}["runtime"]
    assert spec.choices == ("graph", "litert")
    assert (
        spec.default == "graph"
    )  # bench/RESULTS.md, issue 17 session 9 (lead): why not litert yet
    with pytest.raises(OptionError, match="runtime='tflite': choose one of graph, litert"):
        MediaPipeOptions(runtime="tflite")


def test_litert_runtime_without_the_package(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(sys.modules, "ai_edge_litert", None)
    monkeypatch.setitem(sys.modules, "ai_edge_litert.interpreter", None)
    with pytest.raises(MissingExtraError, match=r"ai-edge-litert.*readtheroom\[mediapipe\]"):
        MediaPipeBackend(MediaPipeOptions(runtime="litert"))


def test_no_pose_in_a_blank_image_and_the_detector_runs_again() -> None:
    tracker = LitePoseTracker(PoseModels(*read_models(mediapipe_modules_dir("test")), 0.5))
    blank = np.zeros((256, 256, 3), dtype=np.uint8)
    assert tracker.detect_for_video(blank, 0) is None
    assert tracker.detect_for_video(blank, 333) is None
