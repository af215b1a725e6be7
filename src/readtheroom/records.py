"""Frozen records at the stage boundaries, with units in their field names.

recordings -> :class:`Frame`
perception -> :class:`PersonObservation` (one person in one frame), :class:`FramePeople`
stage one  -> :class:`PreambleEvent`
stage two  -> :class:`Clip`, :class:`VLMCall`, :class:`ReasoningResult`
decisions  -> :class:`Decision`

Images are numpy arrays in RGB order (``H x W x 3``, uint8); depth is ``H x W`` float32
metres with NaN for "no reading". Times ``t_s`` are seconds from the recording's start.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float32]
ImageArray = npt.NDArray[np.uint8]


@dataclass(frozen=True, slots=True)
class Twist:
    """The wizard's (or planner's) last velocity command, geometry_msgs/Twist."""

    linear_x_mps: float = 0.0
    linear_y_mps: float = 0.0
    linear_z_mps: float = 0.0
    angular_x_radps: float = 0.0
    angular_y_radps: float = 0.0
    angular_z_radps: float = 0.0


@dataclass(frozen=True, slots=True)
class AudioChunk:
    """One audio message: interleaved int16 PCM samples."""

    t_s: float
    samples: npt.NDArray[np.int16]
    sample_rate_hz: int = 16000
    channels: int = 1


@dataclass(frozen=True, slots=True)
class Frame:
    """One synchronized camera frame with the latest other streams."""

    index: int
    t_s: float
    rgb: ImageArray
    depth_m: FloatArray | None = None
    twist: Twist | None = None
    audio: tuple[AudioChunk, ...] = ()

    @property
    def width_px(self) -> int:
        return int(self.rgb.shape[1])

    @property
    def height_px(self) -> int:
        return int(self.rgb.shape[0])


# COCO-17 keypoint order, used everywhere keypoints are stored.
COCO17: tuple[str, ...] = (
    "nose",
    "left_eye",
    "right_eye",
    "left_ear",
    "right_ear",
    "left_shoulder",
    "right_shoulder",
    "left_elbow",
    "right_elbow",
    "left_wrist",
    "right_wrist",
    "left_hip",
    "right_hip",
    "left_knee",
    "right_knee",
    "left_ankle",
    "right_ankle",
)
KP = {name: i for i, name in enumerate(COCO17)}


@dataclass(frozen=True, slots=True)
class HeadPose:
    """A head's rotation seen from the camera, in degrees (perception.head_pose).

    ``yaw_deg`` > 0: the face turned toward the image's right (the person's left);
    ``pitch_deg`` > 0: chin down; ``roll_deg`` > 0: the head tilted clockwise in the
    image. All 0: the face looks straight into the camera.
    """

    yaw_deg: float
    pitch_deg: float
    roll_deg: float


@dataclass(frozen=True, slots=True)
class PersonObservation:
    """One tracked person in one frame.

    ``keypoints_xy_px`` is ``17 x 2`` in COCO-17 order, pixels, NaN where missing;
    ``keypoint_conf`` is ``17`` in [0, 1], 0 where missing.
    """

    track_id: int
    bbox_xyxy_px: tuple[float, float, float, float]
    keypoints_xy_px: FloatArray
    keypoint_conf: FloatArray
    distance_m: float = float("nan")
    head_pose: HeadPose | None = None  # None: no head-pose stream, or no face found


@dataclass(frozen=True, slots=True)
class FramePeople:
    """Everyone perceived in one frame."""

    frame_index: int
    t_s: float
    people: tuple[PersonObservation, ...] = ()


class TriggerKind(enum.StrEnum):
    GAZE = "gaze"
    PROXEMIC = "proxemic"


@dataclass(frozen=True, slots=True)
class PreambleEvent:
    """A Stage I trigger: the moment a person becomes worth a VLM call.

    ``t_start_s``/``t_end_s`` bound the 2 s window that fired; ``t_trigger_s`` is when the
    event was emitted (the end of the first window that fired, for gaze; the entry time
    for proxemic). ``score`` is the detector probability (1.0 for proxemic).
    """

    event_id: str
    track_id: int
    kind: TriggerKind
    t_start_s: float
    t_end_s: float
    t_trigger_s: float
    score: float
    distance_m: float = float("nan")
    recording: str = ""

    def to_dict(self) -> dict[str, Any]:
        return {
            "event_id": self.event_id,
            "track_id": self.track_id,
            "kind": self.kind.value,
            "t_start_s": self.t_start_s,
            "t_end_s": self.t_end_s,
            "t_trigger_s": self.t_trigger_s,
            "score": self.score,
            "distance_m": None if np.isnan(self.distance_m) else self.distance_m,
            "recording": self.recording,
        }

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> PreambleEvent:
        dist = d.get("distance_m")
        return cls(
            event_id=str(d["event_id"]),
            track_id=int(d["track_id"]),
            kind=TriggerKind(d["kind"]),
            t_start_s=float(d["t_start_s"]),
            t_end_s=float(d["t_end_s"]),
            t_trigger_s=float(d["t_trigger_s"]),
            score=float(d["score"]),
            distance_m=float("nan") if dist is None else float(dist),
            recording=str(d.get("recording", "")),
        )


@dataclass(frozen=True, slots=True)
class Clip:
    """A video clip cut around an event, the focal person highlighted.

    ``media_sha256`` is the hash of the file's bytes (integrity, metadata);
    ``frames_sha256`` the hash of what the clip shows: the pictures handed to the encoder
    and the encoder's settings (:class:`~readtheroom.stage2.clips.ClipEncoder`). The
    response cache keys a clip by the latter: the same pictures can come out of x264 as
    other bytes.
    """

    event_id: str
    path: str
    kind: TriggerKind
    t_start_s: float
    t_end_s: float
    fps: float
    media_sha256: str
    frames_sha256: str
    mime_type: str = "video/mp4"

    @property
    def duration_s(self) -> float:
        return self.t_end_s - self.t_start_s


class Intent(enum.StrEnum):
    INTERACT = "Interact"
    NO_INTENT = "No Intent to Interact"
    INCONCLUSIVE = "Inconclusive"


class Action(enum.StrEnum):
    APPROACH = "approach"
    LEAVE = "leave"
    PROBE = "probe"


class ReasoningStatus(enum.StrEnum):
    """How Stage II ended for one event. Only ``deferred`` is the paper's uncertainty
    deferral; ``failed`` is a backend or an unreadable reply (``ReasoningResult.failure``
    says which), also ending in Probe but counted apart."""

    ANSWERED = "answered"
    DEFERRED = "deferred"
    FAILED = "failed"


@dataclass(frozen=True, slots=True)
class VLMCall:
    """One request to a VLM backend and its reply, with what it cost."""

    backend: str
    model: str
    purpose: str  # "analysis", "contradictions", "synthesis", "action"
    text: str
    sample_index: int = 0
    latency_s: float = 0.0
    tokens_in: int | None = None
    tokens_out: int | None = None
    cost_usd: float | None = None
    cached: bool = False
    request_key: str = ""
    structured: bool = False  # the reply came as JSON under a response schema


@dataclass(frozen=True, slots=True)
class ReasoningResult:
    """Everything Stage II produced for one event."""

    event_id: str
    strategy: str
    analyses: tuple[str, ...]
    analysis_intents: tuple[Intent, ...]
    synthesis: str
    contradictions: str
    intent: Intent
    uncertainty: float
    action: Action
    justification: str
    deferred: bool
    calls: tuple[VLMCall, ...] = ()
    timings_s: dict[str, float] = field(default_factory=dict)
    p_interact: float | None = None  # vote fraction or stated probability, uncalibrated
    status: ReasoningStatus = ReasoningStatus.ANSWERED
    failure: str = ""  # "backend" | "parse" when status is FAILED

    def __post_init__(self) -> None:
        if self.deferred != (self.status is ReasoningStatus.DEFERRED):
            raise ValueError(
                f"event {self.event_id}: deferred={self.deferred} but status={self.status}; "
                "deferred is True exactly when the status is deferred"
            )


@dataclass(frozen=True, slots=True)
class Decision:
    """What the robot does about one person, and why."""

    t_s: float
    track_id: int
    action: Action
    why: str
    event_id: str | None = None
    intent: Intent | None = None
    uncertainty: float | None = None
    latency_s: float | None = None

    def to_dict(self) -> dict[str, Any]:
        return {
            "t_s": self.t_s,
            "track_id": self.track_id,
            "action": self.action.value,
            "why": self.why,
            "event_id": self.event_id,
            "intent": None if self.intent is None else self.intent.value,
            "uncertainty": self.uncertainty,
            "latency_s": self.latency_s,
        }
