"""The default pose backend: MediaPipe BlazePose, run top-down so it sees several people.

BlazePose's own detector is face-based and returns one person per call; the Tasks
PoseLandmarker's ``num_poses`` re-runs that detector on the whole frame every frame and
still misses small or crowded people. So, top-down:

1. every ``detect_every`` frames (every frame while nobody is tracked), MediaPipe's
   full-range face detector (shipped in the wheel) finds faces in the whole frame;
2. each face not yet followed starts a *follower*: its own PoseLandmarker (VIDEO mode,
   one pose) on a square crop window around that person. Inside the window BlazePose
   tracks its ROI from the previous frame's landmarks, so its detector only runs when a
   person is first seen or lost. The window follows the landmarks with hysteresis and a
   capped step, so the landmarker's tracked ROI never jumps;
3. followers run in parallel threads (MediaPipe releases the GIL): two people cost about
   one person's time on two cores;
4. the followers' boxes go through :class:`~readtheroom.perception.tracking.ByteTracker`,
   which gives the stable ids and bridges short occlusions (a follower that loses its
   person is dropped; when the face is found again ByteTrack gives back the old id).

Models come from the mediapipe wheel (see :mod:`.task_bundle`); nothing is downloaded.
"""

from __future__ import annotations

import logging
import math
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

from readtheroom.errors import MissingExtraError, PerceptionError
from readtheroom.options import PluginOptions, option
from readtheroom.records import FloatArray, Frame, FramePeople, ImageArray, PersonObservation

from .base import POSE_BACKENDS
from .coco import blazepose_to_coco
from .distance import DEFAULT_RADIUS_PX, shoulder_distance_m
from .face_models import FULL_RANGE, FaceDetector
from .head_pose import cut_square
from .litert import mediapipe_modules_dir
from .native_logs import ignore_mediapipe_protobuf_warning, import_mediapipe, quiet_native_logs
from .pose_models import LitePoseTracker, PoseModels, read_models
from .task_bundle import pose_landmarker_bundle
from .tracking import ByteTracker, iou_matrix

log = logging.getLogger(__name__)


_HEAD = slice(0, 11)  # BlazePose face landmarks: nose, eyes, ears, mouth
_WINDOW_SCALE = 1.6  # crop side / landmark extent
_FACE_TO_WINDOW = 6.0  # crop side / face size, for a person seen only by the face detector
_MAX_STEP = 0.08  # largest window move per frame, as a fraction of its side
_HYSTERESIS = 0.12  # the window moves only once it is this far (fraction of side) off
_MIN_IOU_STEP = 0.3  # a follower's skeleton overlapping its last one less than this is lost
_COOLDOWN = 30  # frames a face with no body found is not tried again
_SAME_EXTENT_IOU = 0.6  # two skeletons overlapping this much are one person...
_SAME_HEAD_IOU = 0.5  # ...and so are two heads overlapping this much


@dataclass
class _Follower:
    landmarker: Any
    window: npt.NDArray[np.float64]  # x0, y0, side (pixels, full frame; may leave the frame)
    face: tuple[float, float, float] = (0.0, 0.0, 0.0)  # the face that started it
    last_ms: int = -1
    misses: int = 0
    xy_px: FloatArray | None = None  # 33 x 2, full-frame pixels
    vis: FloatArray | None = None  # 33


RUNTIMES = ("graph", "litert")


@dataclass(frozen=True)
class MediaPipeOptions(PluginOptions):
    detect_every: int = option(5, "frames between face-detector runs", min=1)
    max_people: int = option(8, "most people tracked at once", min=1)
    # 0.6: the threshold the graph runtime's full-range face detector always applies
    # (its subgraph's own, whatever it is given): the litert runtime's, the same faces
    min_face_score: float = option(
        0.6,
        "face detection threshold (litert runtime; the graph's is always 0.6)",
        min=0.0,
        max=1.0,
    )
    min_pose_score: float = option(
        0.5, "BlazePose detection / presence / tracking threshold", min=0.0, max=1.0
    )
    min_keypoint_conf: float = option(
        0.0, "visibility below which a keypoint is dropped", min=0.0, max=1.0
    )
    num_threads: int = option(2, "worker threads", min=1)
    max_lost_frames: int = option(30, "frames a hidden person keeps their track id", min=0)
    depth_radius_px: float = option(DEFAULT_RADIUS_PX, "depth sampling radius", unit="px", min=0.0)
    cache_dir: str | None = option(None, "where the .task bundle is built (graph runtime)")
    runtime: str = option(
        "graph",
        "how each follower runs BlazePose: graph (MediaPipe's PoseLandmarker) or litert "
        "(the two models through ai-edge-litert, without the graph)",
        choices=RUNTIMES,
    )


@POSE_BACKENDS.register(
    "mediapipe", options=MediaPipeOptions, extra="mediapipe", requires=("mediapipe",)
)
class MediaPipeBackend:
    """Multi-person BlazePose from the models inside ``mediapipe==0.10.14``.

    Options: ``detect_every`` (frames between face-detector runs), ``max_people``,
    ``min_face_score``, ``min_pose_score`` (BlazePose detection / presence / tracking
    thresholds), ``min_keypoint_conf`` (visibility below which a keypoint is dropped),
    ``num_threads``, ``max_lost_frames`` (how long ByteTrack keeps a hidden person's id),
    ``depth_radius_px``, ``cache_dir`` (where the .task bundle is built), ``runtime``
    (``graph``: a Tasks PoseLandmarker per follower; ``litert``: :mod:`.pose_models` runs
    the two models without MediaPipe's graph).
    """

    name = "mediapipe"
    # Bumped whenever the same frames would give other keypoints (caches of real-clip
    # keypoints key on it: evaluation.realdata_keypoints). 2: one follower per head.
    # (runtime=litert, opt-in: BlazePose and the full-range face detector through LiteRT,
    # other keypoints; kept keypoints key on the options too.)
    revision = 2

    def __init__(self, options: MediaPipeOptions | None = None) -> None:
        o = options or MediaPipeOptions()
        self.detect_every = o.detect_every
        self.max_people = o.max_people
        self.min_pose_score = o.min_pose_score
        self.min_keypoint_conf = o.min_keypoint_conf
        self.depth_radius_px = o.depth_radius_px
        self.runtime = o.runtime
        self._lite: PoseModels | None = None
        self._lite_faces: FaceDetector | None = None
        self._faces: Any = None
        self._bundle = ""
        if o.runtime == "litert":
            # Nothing of MediaPipe but its model files: no import, no graph.
            feature = "the mediapipe pose backend's litert runtime"
            models = read_models(mediapipe_modules_dir(feature))
            # One pair of interpreters per worker thread: the followers run in parallel.
            self._lite = PoseModels(*models, o.min_pose_score, copies=o.num_threads)
            # The full-range detector runs on the caller's thread only.
            self._lite_faces = FaceDetector(FULL_RANGE, o.min_face_score, feature)
        else:
            self._start_graphs(o)
        self._pool = ThreadPoolExecutor(max_workers=o.num_threads, thread_name_prefix="mediapipe")
        self._tracker = ByteTracker(max_lost_frames=o.max_lost_frames)
        self._followers: list[_Follower] = []
        self._frames_seen = 0
        self._lost_one = False
        self._cooldown: list[tuple[npt.NDArray[np.float64], int]] = []
        self._closed = False

    def _start_graphs(self, o: MediaPipeOptions) -> None:
        mp = import_mediapipe("the mediapipe pose backend")  # without pyplot (native_logs)
        try:
            from mediapipe.python.solutions import face_detection
            from mediapipe.tasks.python import BaseOptions, vision
        except ImportError as err:
            raise MissingExtraError(
                "the mediapipe pose backend", "mediapipe", "mediapipe==0.10.14"
            ) from err
        ignore_mediapipe_protobuf_warning()
        self._mp = mp
        self._vision = vision
        self._base_options = BaseOptions
        self._bundle = str(pose_landmarker_bundle(o.cache_dir))
        # model_selection=1 is the full-range (up to ~5 m) model, shipped in the wheel.
        # Its subgraph keeps its own threshold, 0.6, whatever min_detection_confidence
        # says (measured, bench/RESULTS.md issue 17 session 9 (lead)): min_face_score
        # counts in the litert runtime only.
        with quiet_native_logs():
            self._faces = face_detection.FaceDetection(
                model_selection=1, min_detection_confidence=o.min_face_score
            )
            # Its TFLite interpreter starts (and prints) on the first image, not here.
            self._faces.process(np.zeros((64, 64, 3), dtype=np.uint8))

    # -- streaming API ---------------------------------------------------------------

    def process(self, frame: Frame) -> FramePeople:
        if self._closed:
            raise PerceptionError("mediapipe backend: process() after close(); create a new one")
        rgb = np.ascontiguousarray(frame.rgb)
        if rgb.ndim != 3 or rgb.shape[2] != 3 or rgb.dtype != np.uint8:
            raise PerceptionError(
                f"frame {frame.index}: rgb must be H x W x 3 uint8, got {rgb.shape} {rgb.dtype}"
            )
        h, w = rgb.shape[:2]
        t_ms = round(frame.t_s * 1000.0)
        # Also look again right after losing someone: they may only have been hidden.
        detect = not self._followers or self._lost_one or self._frames_seen % self.detect_every == 0
        self._frames_seen += 1

        jobs = [self._pool.submit(self._follow, f, rgb, t_ms) for f in self._followers]
        # The face detector runs here while the followers run in the pool.
        faces = self._detect_faces(rgb) if detect else None
        kept = [f for f, job in zip(self._followers, jobs, strict=True) if job.result()]
        self._lost_one = len(kept) < len(self._followers)
        for f in self._followers:
            if f not in kept:
                f.landmarker.close()
        self._followers = kept
        if faces is not None:
            new = self._spawn(faces)
            for job in [self._pool.submit(self._follow, f, rgb, t_ms) for f in new]:
                job.result()
            for f in new:
                # A face BlazePose finds no body for (a poster, a head at the image
                # edge), or a spurious face whose large window finds a person already
                # followed: do not pay for a new landmarker on it at every detection.
                if f.xy_px is not None and not any(_same_person(f, k) for k in self._followers):
                    self._followers.append(f)
                else:
                    f.landmarker.close()
                    self._cooldown.append((_face_box(f.face), self._frames_seen + _COOLDOWN))
        self._drop_duplicates()

        people = self._observations(frame, w, h)
        return FramePeople(frame_index=frame.index, t_s=frame.t_s, people=people)

    def reset(self) -> None:
        for f in self._followers:
            f.landmarker.close()
        self._followers = []
        self._tracker.reset()
        self._frames_seen = 0
        self._lost_one = False
        self._cooldown = []

    def close(self) -> None:
        if self._closed:
            return
        self.reset()
        if self._faces is not None:
            self._faces.close()
        self._pool.shutdown(wait=True)
        self._closed = True

    def __enter__(self) -> MediaPipeBackend:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- steps -----------------------------------------------------------------------

    def _detect_faces(self, rgb: ImageArray) -> list[tuple[float, float, float]]:
        """Faces as (centre x, centre y, size) in pixels."""
        h, w = rgb.shape[:2]
        if self._lite_faces is not None:
            out: list[tuple[float, float, float]] = []
            for face in self._lite_faces.detect_all(rgb):
                x0, y0, x1, y1 = face.box_px
                out.append(((x0 + x1) / 2, (y0 + y1) / 2, max(x1 - x0, y1 - y0)))
            return out
        result = self._faces.process(rgb)
        out = []
        for det in result.detections or ():
            box = det.location_data.relative_bounding_box
            size = max(box.width * w, box.height * h)
            out.append(((box.xmin + box.width / 2) * w, (box.ymin + box.height / 2) * h, size))
        return out

    def _spawn(self, faces: list[tuple[float, float, float]]) -> list[_Follower]:
        new: list[_Follower] = []
        heads = [_head_box(f) for f in self._followers if f.xy_px is not None]
        self._cooldown = [(b, until) for b, until in self._cooldown if until > self._frames_seen]
        for face in sorted(faces, key=lambda f: -f[2]):
            if len(self._followers) + len(new) >= self.max_people:
                break
            cx, cy, size = face
            box = _face_box(face)
            if any(_covers(hb, cx, cy, box) for hb in heads):
                continue
            if any(float(iou_matrix(b, box)[0, 0]) > 0.3 for b, _ in self._cooldown):
                continue
            side = _FACE_TO_WINDOW * size
            # The body hangs below the face: centre the window lower than the face.
            window = np.array([cx - side / 2, cy + 1.5 * size - side / 2, side])
            new.append(_Follower(landmarker=self._new_landmarker(), window=window, face=face))
            heads.append(box)
        return new

    def _new_landmarker(self) -> Any:
        if self._lite is not None:
            return LitePoseTracker(self._lite)
        v = self._vision
        opts = v.PoseLandmarkerOptions(
            base_options=self._base_options(model_asset_path=self._bundle),
            running_mode=v.RunningMode.VIDEO,
            num_poses=1,
            min_pose_detection_confidence=self.min_pose_score,
            min_pose_presence_confidence=self.min_pose_score,
            min_tracking_confidence=self.min_pose_score,
        )
        with quiet_native_logs():  # each graph start prints 3-4 lines of TFLite / absl
            return v.PoseLandmarker.create_from_options(opts)

    def _follow(self, f: _Follower, rgb: ImageArray, t_ms: int) -> bool:
        """Run one follower on this frame; False when it has lost its person."""
        x0, y0, side = f.window
        crop = cut_square(rgb, round(x0), round(y0), max(round(side), 16))
        n = crop.shape[0]
        f.last_ms = max(t_ms, f.last_ms + 1)  # VIDEO mode wants strictly rising stamps
        found = self._landmarks(f, crop, f.last_ms)
        if found is None:
            f.misses += 1
            f.xy_px = f.vis = None
            return f.misses <= 1  # one miss may be a blink of the tracker; two drop it
        xy = found[0] * n + np.array([round(x0), round(y0)], dtype=np.float32)
        vis = found[1]
        if f.xy_px is not None and iou_matrix(_extent(xy), _extent(f.xy_px))[0, 0] < _MIN_IOU_STEP:
            # A skeleton that jumps between frames is the tracker clinging to something
            # else (the person walked out or was covered), not the person.
            f.misses += 1
            f.xy_px = f.vis = None
            return f.misses <= 1
        f.xy_px, f.vis, f.misses = xy, vis, 0
        f.window = _follow_window(f.window, xy, vis)
        return True

    def _landmarks(
        self, f: _Follower, crop: ImageArray, t_ms: int
    ) -> tuple[FloatArray, FloatArray] | None:
        """The follower's pose on its crop: x, y normalized to the crop (33 x 2) and
        visibility (33), or None when BlazePose finds no one."""
        if self._lite is not None:
            pose = f.landmarker.detect_for_video(crop, t_ms)
            return None if pose is None else (pose.xy, pose.visibility)
        image = self._mp.Image(image_format=self._mp.ImageFormat.SRGB, data=crop)
        result = f.landmarker.detect_for_video(image, t_ms)
        if not result.pose_landmarks:
            return None
        marks = result.pose_landmarks[0]
        xy = np.array([[m.x, m.y] for m in marks], dtype=np.float32)
        return xy, np.array([m.visibility or 0.0 for m in marks], dtype=np.float32)

    def _drop_duplicates(self) -> None:
        """Two followers that have locked on the same person: keep the older one."""
        keep: list[_Follower] = []
        for f in self._followers:
            if any(_same_person(f, k) for k in keep):
                f.landmarker.close()
                continue
            keep.append(f)
        self._followers = keep

    def _observations(self, frame: Frame, w: int, h: int) -> tuple[PersonObservation, ...]:
        cands: list[tuple[FloatArray, FloatArray, tuple[float, float, float, float], float]] = []
        for f in self._followers:
            if f.xy_px is None or f.vis is None:
                continue
            xy, vis = f.xy_px, f.vis
            inside = (xy[:, 0] >= 0) & (xy[:, 0] < w) & (xy[:, 1] >= 0) & (xy[:, 1] < h)
            if not inside.any():
                continue
            # Landmarks BlazePose extrapolates outside the image are not observations.
            conf = np.where(inside, vis, 0.0).astype(np.float32)
            kp_xy, kp_conf = blazepose_to_coco(
                np.where(inside[:, None], xy, np.nan), conf, min_conf=self.min_keypoint_conf
            )
            pts = xy[inside]
            x1, y1 = pts.min(axis=0)
            x2, y2 = pts.max(axis=0)
            pad = 0.05 * max(float(x2 - x1), float(y2 - y1))
            # Landmarks stop at the eyes; the person's box should hold the whole head.
            head = xy[_HEAD][inside[_HEAD]]
            head_px = float(np.ptp(head, axis=0).max()) if len(head) >= 2 else 0.0
            box = (
                max(float(x1) - pad, 0.0),
                max(float(y1) - max(pad, head_px), 0.0),
                min(float(x2) + pad, float(w)),
                min(float(y2) + pad, float(h)),
            )
            # BlazePose has passed its own presence threshold; the score only ranks.
            score = float(np.clip(np.mean(vis[:13]), 0.0, 1.0)) * 0.5 + 0.5
            cands.append((kp_xy, kp_conf, box, score))
        if not cands:
            self._tracker.update(np.zeros((0, 4)), np.zeros(0))
            return ()
        ids = self._tracker.update(np.array([c[2] for c in cands]), np.array([c[3] for c in cands]))
        people = []
        for (kp_xy, kp_conf, box, _), tid in zip(cands, ids, strict=True):
            if tid < 0:
                continue
            dist = shoulder_distance_m(frame.depth_m, kp_xy, kp_conf, (w, h), self.depth_radius_px)
            people.append(
                PersonObservation(
                    track_id=int(tid),
                    bbox_xyxy_px=box,
                    keypoints_xy_px=kp_xy,
                    keypoint_conf=kp_conf,
                    distance_m=dist,
                )
            )
        return tuple(sorted(people, key=lambda p: p.track_id))


# -- geometry helpers ----------------------------------------------------------------


def _face_box(face: tuple[float, float, float]) -> npt.NDArray[np.float64]:
    cx, cy, size = face
    return np.array([cx - size / 2, cy - size / 2, cx + size / 2, cy + size / 2])


def _extent(xy: FloatArray | None) -> npt.NDArray[np.float64]:
    assert xy is not None
    return np.array([*xy.min(axis=0), *xy.max(axis=0)], dtype=np.float64)


def _same_person(a: _Follower, b: _Follower) -> bool:
    """Whether two followers' skeletons on this frame are one person.

    The whole-skeleton extent alone misses it: BlazePose extrapolates the legs of a
    person cut by the frame's edge, and two followers extrapolate them differently (on
    woman_frontal.mp4 at 640x360 a second follower's skeleton has the same head, IoU
    0.94, and a whole-body IoU of 0.57), so the head boxes are compared too.
    """
    if a.xy_px is None or b.xy_px is None:
        return False
    if float(iou_matrix(_extent(a.xy_px), _extent(b.xy_px))[0, 0]) > _SAME_EXTENT_IOU:
        return True
    return float(iou_matrix(_head_box(a), _head_box(b))[0, 0]) > _SAME_HEAD_IOU


def _head_box(f: _Follower) -> npt.NDArray[np.float64]:
    assert f.xy_px is not None
    head = f.xy_px[_HEAD]
    x1, y1 = head.min(axis=0)
    x2, y2 = head.max(axis=0)
    pad = 0.5 * max(float(x2 - x1), float(y2 - y1), 4.0)
    return np.array([x1 - pad, y1 - pad, x2 + pad, y2 + pad], dtype=np.float64)


def _covers(
    head_box: npt.NDArray[np.float64], cx: float, cy: float, face_box: npt.NDArray[np.float64]
) -> bool:
    inside = head_box[0] <= cx <= head_box[2] and head_box[1] <= cy <= head_box[3]
    return inside or float(iou_matrix(head_box, face_box)[0, 0]) > 0.3


def _follow_window(
    window: npt.NDArray[np.float64], xy: FloatArray, vis: FloatArray
) -> npt.NDArray[np.float64]:
    """Move the crop window toward the landmarks' extent, with hysteresis and a capped step."""
    pts = xy[vis > 0.5] if (vis > 0.5).sum() >= 4 else xy
    lo, hi = pts.min(axis=0).astype(np.float64), pts.max(axis=0).astype(np.float64)
    want_side = max(float((hi - lo).max()) * _WINDOW_SCALE, 32.0)
    want_c = (lo + hi) / 2.0
    x0, y0, side = window
    c = np.array([x0 + side / 2, y0 + side / 2])
    off = want_c - c
    if np.abs(off).max() > _HYSTERESIS * side:
        c = c + np.clip(off, -_MAX_STEP * side, _MAX_STEP * side)
    ratio = want_side / side
    if not (1 - 2 * _HYSTERESIS) <= ratio <= (1 + 2 * _HYSTERESIS):
        side *= math.exp(np.clip(math.log(ratio), -_MAX_STEP, _MAX_STEP))
    return np.array([c[0] - side / 2, c[1] - side / 2, side])
