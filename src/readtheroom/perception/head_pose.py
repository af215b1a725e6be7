"""A head-pose stream: yaw, pitch and roll of each tracked person's face, in degrees.

COCO head keypoints (nose, eyes, ears) give only a coarse yaw and no pitch a window can
trust (docs/stage1.md, "Real footage"). Here a face-landmark model runs on a square crop
around each person's head keypoints, and the pose comes from its 3-D landmarks: the
face's left-right axis (eye and mouth corners), its up-down axis (forehead to chin), and
their normal, the direction the face points (:func:`head_pose_from_landmarks`).

Estimators are plug-ins of :data:`HEAD_POSE_ESTIMATORS`; ``facemesh`` is MediaPipe's
468-point face mesh, its models shipped in the ``mediapipe==0.10.14`` wheel (nothing
downloaded) and run through LiteRT (:mod:`.face_models`) or MediaPipe's graph.
:class:`WithHeadPose` wraps any pose backend that reads pixels, so the head pose rides
on :class:`~readtheroom.records.PersonObservation` (``head_pose``) into the keypoints
table (:data:`HEAD_POSE_COLUMNS`) and the streaming gate. The crop is cut from the
frame's own pixels, whatever size the pose backend ran at.
"""

from __future__ import annotations

import dataclasses
import logging
import math
import queue
from collections.abc import Iterable
from concurrent.futures import ThreadPoolExecutor
from typing import Any, Protocol

import numpy as np
import numpy.typing as npt
import pandas as pd

from readtheroom.errors import ConfigError
from readtheroom.formats.keypoints import HEAD_POSE_COLUMNS, observations_from_table
from readtheroom.options import PluginOptions, option
from readtheroom.records import KP, Frame, FramePeople, HeadPose, ImageArray, PersonObservation
from readtheroom.registry import Registry

from .native_logs import import_mediapipe, quiet_native_logs

log = logging.getLogger(__name__)


_HEAD_KEYPOINTS = tuple(KP[k] for k in ("nose", "left_eye", "right_eye", "left_ear", "right_ear"))
# Crop side over the head keypoints' extent (ear to ear on a frontal face): the face
# detector inside the face mesh wants the whole face with a margin. Measured on the real
# clips: at 2.6 it finds a face on 98.6-100% of frontal-to-profile frames.
_CROP_PER_EXTENT = 2.6
_MIN_CROP_PX = 48.0
# The eyes sit above the face's centre: centre the crop a little lower.
_CROP_DROP = 0.15
# Face-mesh landmark indices: the outer eye corners and the mouth corners on the
# person's right and left, the top of the forehead and the chin.
_RIGHT = (33, 61)
_LEFT = (263, 291)
_FOREHEAD, _CHIN = 10, 152


class HeadPoseEstimator(Protocol):
    """What every head-pose estimator provides."""

    name: str

    def estimate(
        self, rgb: ImageArray, people: tuple[PersonObservation, ...]
    ) -> list[HeadPose | None]:
        """One pose per person (None where no face is found), from the frame's pixels."""
        ...

    def close(self) -> None: ...


HEAD_POSE_ESTIMATORS: Registry[HeadPoseEstimator] = Registry("head-pose estimator")


def head_pose_from_landmarks(points: npt.ArrayLike) -> HeadPose:
    """The pose of a face from its 468 face-mesh landmarks ``(468, 3)`` in pixels.

    ``x`` right, ``y`` down, ``z`` away from the camera (the mesh's depth is on the
    scale of ``x``). The face's normal is the cross product of its up-down and
    left-right axes; a frontal face's normal points at the camera (``-z``). Yaw is the
    normal's angle in the horizontal plane, pitch its elevation; roll is the tilt of the
    left-right axis in the image.
    """
    p = np.asarray(points, dtype=np.float64)
    across = p[list(_LEFT)].mean(axis=0) - p[list(_RIGHT)].mean(axis=0)
    across /= np.linalg.norm(across)
    down = p[_CHIN] - p[_FOREHEAD]
    down -= across * float(down @ across)
    down /= np.linalg.norm(down)
    n = np.cross(down, across)
    return HeadPose(
        yaw_deg=math.degrees(math.atan2(n[0], -n[2])),
        pitch_deg=math.degrees(math.atan2(n[1], math.hypot(n[0], n[2]))),
        roll_deg=math.degrees(math.atan2(across[1], across[0])),
    )


def head_crop(person: PersonObservation) -> tuple[int, int, int] | None:
    """The square ``(x0, y0, side)`` in frame pixels around a person's head keypoints
    (None with fewer than two of them)."""
    pts = np.asarray(person.keypoints_xy_px, dtype=np.float64)[list(_HEAD_KEYPOINTS)]
    pts = pts[~np.isnan(pts).any(axis=1)]
    if len(pts) < 2:
        return None
    cx, cy = pts.mean(axis=0)
    side = max(_CROP_PER_EXTENT * float(np.ptp(pts, axis=0).max()), _MIN_CROP_PX)
    cy += _CROP_DROP * side
    return round(cx - side / 2), round(cy - side / 2), round(side)


def cut_square(rgb: ImageArray, x0: int, y0: int, side: int) -> ImageArray:
    """The ``side x side`` square at (x0, y0), zero-padded where it leaves the image
    (a contiguous copy either way: the models read it from another thread)."""
    h, w = rgb.shape[:2]
    if x0 >= 0 and y0 >= 0 and x0 + side <= w and y0 + side <= h:
        return np.ascontiguousarray(rgb[y0 : y0 + side, x0 : x0 + side])
    out = np.zeros((side, side, 3), dtype=np.uint8)
    sx0, sy0 = max(x0, 0), max(y0, 0)
    sx1, sy1 = min(x0 + side, w), min(y0 + side, h)
    if sx1 > sx0 and sy1 > sy0:
        out[sy0 - y0 : sy1 - y0, sx0 - x0 : sx1 - x0] = rgb[sy0:sy1, sx0:sx1]
    return out


#: How :class:`FaceMeshHeadPose` runs the face mesh's models.
RUNTIMES = ("litert", "graph")


@dataclasses.dataclass(frozen=True)
class FaceMeshOptions(PluginOptions):
    min_face_score: float = option(
        0.3, "face detection threshold inside the head crop", min=0.0, max=1.0
    )
    num_threads: int = option(2, "people whose faces are meshed at once", min=1)
    runtime: str = option(
        "litert",
        "how the face mesh's two models run: litert calls them directly (face_models), "
        "graph through MediaPipe's solution graph (slower; the same faces)",
        choices=RUNTIMES,
    )
    tracking: bool = option(
        False,
        "keep each person's face landmarks from one frame to the next (one mesh per "
        "track id; its face detector runs only when the face is lost; runtime graph only)",
    )


@dataclasses.dataclass(frozen=True)
class FaceFound:
    """A face the mesh found in a person's head crop: its pose and where it is (the
    mean of its landmarks, frame pixels)."""

    pose: HeadPose
    centre_xy_px: tuple[float, float]


@HEAD_POSE_ESTIMATORS.register(
    "facemesh",
    options=FaceMeshOptions,
    extra="mediapipe",
    requires=("mediapipe", "ai_edge_litert"),
)
class FaceMeshHeadPose:
    """MediaPipe's face mesh on each head crop; the people of a frame are meshed in
    parallel threads (LiteRT and MediaPipe release the GIL).

    By default each mesh sees one image at a time (static mode: no state, so what a
    person's mesh finds does not depend on the frames before), and its two models run
    through LiteRT (``runtime="litert"``, :class:`~.face_models.LiteFaceMesh`): the
    graph's steps written out, 8.6 instead of 13.8 ms of CPU a face in ``run`` on
    two_girls_turns.mp4, the same landmarks to a fraction of a pixel (bench/RESULTS.md,
    issue 17 session 9). Each thread meshes with one of ``num_threads`` meshes made at
    the start (an interpreter is used by one thread at a time). ``runtime="graph"`` runs
    MediaPipe's solution graph instead, one per track id.

    With ``tracking`` (graph only) a person's mesh places the face from the last
    frame's landmarks and runs its face detector only when the face is lost: 10.2
    instead of 14.6 ms of CPU per face on the two_girls_turns.mp4 crops, and the crop
    following the head keypoints does not lose the face (207 of 214 found, against 210
    in static mode), but its poses differ by up to 3 deg and the geometric detector then
    missed a turn there (bench/RESULTS.md, issue 17 session 7): off by default.
    """

    name = "facemesh"
    # Bumped whenever the same frames and keypoints would give other poses (the
    # real-clip caches key on it: evaluation.realdata_keypoints). 2: LiteRT by default.
    revision = 2

    def __init__(self, options: FaceMeshOptions | None = None) -> None:
        o = options or FaceMeshOptions()
        if o.tracking and o.runtime != "graph":
            raise ConfigError(
                f"facemesh tracking runs on MediaPipe's graph, not {o.runtime}: "
                "add runtime=graph, or drop tracking"
            )
        self.runtime = o.runtime
        self.tracking = o.tracking
        self._min_face_score = o.min_face_score
        self._meshes: dict[int, Any] = {}  # graph: track id -> its mesh
        self._spare: list[Any] = []
        self._free: queue.SimpleQueue[Any] = queue.SimpleQueue()  # litert: idle meshes
        if self.runtime == "litert":
            from .face_models import LiteFaceMesh

            for _ in range(o.num_threads):
                self._free.put(LiteFaceMesh(self._min_face_score))
        else:
            # started now, so TFLite prints before any frame
            self._spare.append(GraphFaceMesh(self.tracking, self._min_face_score))
        self._pool = ThreadPoolExecutor(max_workers=o.num_threads, thread_name_prefix="facemesh")

    def _mesh_for(self, track_id: int) -> Any:
        if track_id not in self._meshes:
            self._meshes[track_id] = (
                self._spare.pop()
                if self._spare
                else GraphFaceMesh(self.tracking, self._min_face_score)
            )
        return self._meshes[track_id]

    def _find_with_a_free_mesh(
        self, rgb: ImageArray, person: PersonObservation
    ) -> FaceFound | None:
        mesh = self._free.get()
        try:
            return _find_face(mesh, rgb, person)
        finally:
            self._free.put(mesh)

    def find_faces(
        self, rgb: ImageArray, people: tuple[PersonObservation, ...]
    ) -> list[FaceFound | None]:
        """One face per person (None where no face is found), from the frame's pixels."""
        if self.runtime == "litert":
            if len(people) < 2:
                return [self._find_with_a_free_mesh(rgb, p) for p in people]
            jobs = [self._pool.submit(self._find_with_a_free_mesh, rgb, p) for p in people]
            return [job.result() for job in jobs]
        ids = [p.track_id for p in people]
        for tid in set(self._meshes) - set(ids):
            # a person no longer seen lets go of their mesh: a tracking mesh restarts
            # from its face detector if they return, a static one is reused as it is
            mesh = self._meshes.pop(tid)
            if self.tracking:
                mesh.close()
            else:
                self._spare.append(mesh)
        meshes = [self._mesh_for(tid) for tid in ids]
        if len(people) < 2 or len(set(ids)) < len(ids):  # a mesh is never shared by threads
            return [_find_face(m, rgb, p) for m, p in zip(meshes, people, strict=True)]
        jobs = [
            self._pool.submit(_find_face, m, rgb, p) for m, p in zip(meshes, people, strict=True)
        ]
        return [job.result() for job in jobs]

    def estimate(
        self, rgb: ImageArray, people: tuple[PersonObservation, ...]
    ) -> list[HeadPose | None]:
        return [None if f is None else f.pose for f in self.find_faces(rgb, people)]

    def close(self) -> None:
        self._pool.shutdown(wait=True)
        for mesh in [*self._meshes.values(), *self._spare]:
            mesh.close()
        self._meshes, self._spare = {}, []
        while not self._free.empty():
            self._free.get()  # LiteRT interpreters are freed with their last reference


class GraphFaceMesh:
    """MediaPipe's face-mesh solution graph on one image at a time (``tracking``: on a
    video's frames, the face placed from the last frame's landmarks), returning what
    :class:`~.face_models.LiteFaceMesh` returns."""

    def __init__(self, tracking: bool, min_face_score: float) -> None:
        face_mesh = import_mediapipe(
            "the facemesh head-pose estimator", "mediapipe.python.solutions.face_mesh"
        )
        with quiet_native_logs():
            self._mesh = face_mesh.FaceMesh(
                static_image_mode=not tracking,
                max_num_faces=1,
                refine_landmarks=False,
                min_detection_confidence=min_face_score,
            )
            self._mesh.process(np.zeros((64, 64, 3), dtype=np.uint8))  # starts TFLite quietly

    def process(self, rgb: ImageArray) -> npt.NDArray[np.float64] | None:
        """The face's 468 landmarks ``(468, 3)``, x and y over the image's width and
        height, z over its width; None where no face is found."""
        result = self._mesh.process(rgb)
        if not result.multi_face_landmarks:
            return None
        return landmarks_xyz(result.multi_face_landmarks[0])

    def close(self) -> None:
        self._mesh.close()


def _find_face(mesh: Any, rgb: ImageArray, person: PersonObservation) -> FaceFound | None:
    box = head_crop(person)
    if box is None:
        return None
    x0, y0, side = box
    landmarks = mesh.process(cut_square(rgb, *box))
    if landmarks is None:
        return None
    pts = landmarks * side
    cx, cy = pts[:, :2].mean(axis=0)
    return FaceFound(head_pose_from_landmarks(pts), (x0 + float(cx), y0 + float(cy)))


# One landmark as a NormalizedLandmarkList's bytes hold it: field 1, 15 bytes long,
# holding x, y and z as float32 fields 1, 2 and 3 (no visibility or presence).
_LANDMARK_BYTES = np.dtype(
    [
        ("field", "u1"),
        ("size", "u1"),
        ("x_tag", "u1"),
        ("x", "<f4"),
        ("y_tag", "u1"),
        ("y", "<f4"),
        ("z_tag", "u1"),
        ("z", "<f4"),
    ]
)
_LANDMARK_TAGS = {"field": 0x0A, "size": 15, "x_tag": 0x0D, "y_tag": 0x15, "z_tag": 0x1D}


def landmarks_xyz(landmarks: Any) -> npt.NDArray[np.float64]:
    """A face mesh's ``NormalizedLandmarkList`` as an ``(n, 3)`` float64 array of x, y, z.

    Read from the message's bytes: reading 1,404 attributes one by one cost about 1 ms a
    face, on every face of every pose frame. The values are the same (each float32 held
    as a float64, exactly); a message laid out otherwise is read attribute by attribute.
    """
    raw = landmarks.SerializeToString()
    n = len(landmarks.landmark)
    if n and len(raw) == n * _LANDMARK_BYTES.itemsize:
        rows = np.frombuffer(raw, dtype=_LANDMARK_BYTES)
        if all((rows[name] == tag).all() for name, tag in _LANDMARK_TAGS.items()):
            return np.stack([rows["x"], rows["y"], rows["z"]], axis=1).astype(np.float64)
    return np.array([[m.x, m.y, m.z] for m in landmarks.landmark], dtype=np.float64)


#: The head-pose estimator each pose backend gets by default (none: keypoints only).
DEFAULT_ESTIMATORS = {"mediapipe": "facemesh"}


def default_estimator(backend: str) -> str | None:
    """The head-pose estimator a ``backend``'s keypoints get unless told otherwise: the
    one rule shared by ``run``, ``detect`` and ``keypoints``, so a detector trained on a
    user's keypoints sees the features it will see at run time."""
    return DEFAULT_ESTIMATORS.get(backend)


def body_rate(estimator: str | None, body_fps: float | None = None) -> float:
    """The whole body's rate in Hz for keypoints with the head-pose stream ``estimator``
    (0: the body on every pose frame), the one rule of ``run``, ``keypoints``, ``detect``,
    ``eval realdata`` and the ROS node. ``body_fps`` None is the default:
    :data:`~.head_led.DEFAULT_BODY_FPS` where the estimator finds the faces that carry
    the body between body frames, else every pose frame; a rate given is kept (a stream
    that cannot carry it refuses it when built, :func:`with_head_pose`)."""
    if body_fps is not None:
        if body_fps < 0:
            raise ConfigError(f"body at {body_fps:g} fps: use a rate in Hz, or 0 for every frame")
        return float(body_fps)
    from .head_led import DEFAULT_BODY_FPS

    if estimator is None or not hasattr(HEAD_POSE_ESTIMATORS.factory(estimator), "find_faces"):
        return 0.0
    return DEFAULT_BODY_FPS


def estimator_identity(name: str | None) -> dict[str, Any] | None:
    """What a keypoints file's head-pose columns depend on: the estimator and its
    ``revision`` (None: no stream)."""
    if name is None:
        return None
    return {
        "estimator": name,
        "revision": getattr(HEAD_POSE_ESTIMATORS.factory(name), "revision", 1),
    }


def create_estimator(name: str = "facemesh", /, **options: object) -> HeadPoseEstimator:
    return HEAD_POSE_ESTIMATORS.create(name, **options)


def with_default_head_pose(pose: Any, backend: str, body_fps: float | None = None) -> Any:
    """``pose`` with the head-pose stream of :func:`default_estimator` for ``backend``
    (apply outside the working size, so the crops come from the frame's own pixels).
    ``body_fps``: the whole body at that rate only, the body carried by the face mesh
    between (:class:`~.head_led.HeadLedPose`; None or 0: the body on every frame)."""
    name = default_estimator(backend)
    if name is None:
        if body_fps:
            raise ConfigError(
                f"body at {body_fps:g} fps: the {backend} backend has no head stream to "
                "carry the body between; drop --body-fps or use --pose mediapipe"
            )
        return pose
    return with_head_pose(pose, name, body_fps)


def with_head_pose(pose: Any, estimator: str, body_fps: float | None = None) -> Any:
    """``pose`` whose people carry ``head_pose`` from ``estimator``; with ``body_fps``
    the body runs at that rate and the head leads between (:mod:`.head_led`)."""
    if not body_fps:
        return WithHeadPose(pose, create_estimator(estimator))
    from .head_led import HeadLedPose

    faces: Any = create_estimator(estimator)  # static: tracking lost a turn (head_led)
    if not hasattr(faces, "find_faces"):
        faces.close()
        raise ConfigError(
            f"body at {body_fps:g} fps needs a head-pose estimator that locates faces "
            f"(facemesh), not {estimator}; drop --body-fps"
        )
    return HeadLedPose(pose, faces, body_fps)


class WithHeadPose:
    """A pose backend whose people carry ``head_pose`` from ``estimator``."""

    def __init__(self, inner: Any, estimator: HeadPoseEstimator) -> None:
        self.inner = inner
        self.estimator = estimator
        self.name = inner.name

    def process(self, frame: Frame) -> FramePeople:
        seen: FramePeople = self.inner.process(frame)
        if not seen.people:
            return seen
        poses = self.estimator.estimate(frame.rgb, seen.people)
        people = tuple(
            dataclasses.replace(p, head_pose=hp) for p, hp in zip(seen.people, poses, strict=True)
        )
        return dataclasses.replace(seen, people=people)

    def reset(self) -> None:
        self.inner.reset()

    def close(self) -> None:
        self.inner.close()
        self.estimator.close()


def head_pose_table(
    frames: Iterable[Frame], keypoints: pd.DataFrame, estimator: HeadPoseEstimator
) -> pd.DataFrame:
    """The stream for an existing keypoints table: ``frame, track_id`` and
    :data:`HEAD_POSE_COLUMNS`, one row per keypoints row (the frames must be the ones
    the keypoints were estimated on, at the same size)."""
    by_frame = {fp.frame_index: fp for fp in observations_from_table(keypoints)}
    rows: list[tuple[int, int, float, float, float]] = []
    for frame in frames:
        fp = by_frame.get(frame.index)
        if fp is None or not fp.people:
            continue
        for person, hp in zip(fp.people, estimator.estimate(frame.rgb, fp.people), strict=True):
            angles = (hp.yaw_deg, hp.pitch_deg, hp.roll_deg) if hp else (math.nan,) * 3
            rows.append((frame.index, person.track_id, *angles))
    out = pd.DataFrame(rows, columns=["frame", "track_id", *HEAD_POSE_COLUMNS])
    return out.astype(
        {"frame": "int64", "track_id": "int64", **dict.fromkeys(HEAD_POSE_COLUMNS, "float32")}
    )


def with_head_pose_columns(keypoints: pd.DataFrame, poses: pd.DataFrame) -> pd.DataFrame:
    """``keypoints`` with the :data:`HEAD_POSE_COLUMNS` of ``poses`` (NaN where absent)."""
    base = keypoints.drop(columns=[c for c in HEAD_POSE_COLUMNS if c in keypoints.columns])
    merged = base.merge(poses, on=["frame", "track_id"], how="left", validate="one_to_one")
    merged.attrs = dict(keypoints.attrs)
    return merged


__all__ = [
    "DEFAULT_ESTIMATORS",
    "HEAD_POSE_COLUMNS",
    "HEAD_POSE_ESTIMATORS",
    "RUNTIMES",
    "FaceFound",
    "FaceMeshHeadPose",
    "FaceMeshOptions",
    "GraphFaceMesh",
    "HeadPoseEstimator",
    "WithHeadPose",
    "body_rate",
    "create_estimator",
    "cut_square",
    "default_estimator",
    "estimator_identity",
    "head_crop",
    "head_pose_from_landmarks",
    "head_pose_table",
    "landmarks_xyz",
    "with_default_head_pose",
    "with_head_pose",
    "with_head_pose_columns",
]
