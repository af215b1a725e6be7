"""What the engine needs to know, in one frozen record."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from readtheroom.errors import ConfigError
from readtheroom.perception.working_size import DEFAULT_POSE_WIDTH_PX
from readtheroom.stage1 import TriggerConfig

# The response cache's modes (EngineConfig.cache_mode).
CACHE_MODES = ("use", "refresh", "off")


@dataclass(frozen=True)
class EngineConfig:
    """Configuration of one pipeline run (perception -> Stage I -> Stage II -> decisions).

    ``keypoints_path`` switches perception to the ``precomputed`` backend. ``ring_s`` is
    derived from the gate window and clip padding unless given.
    """

    model_path: Path
    pose: str = "mediapipe"
    pose_options: dict[str, Any] = field(default_factory=dict)
    # the width pose runs at, keypoints back in frame pixels (None: the frame's own size)
    pose_width_px: int | None = DEFAULT_POSE_WIDTH_PX
    # how often pose runs; None: the detector's grid (trigger.fps), 0: every frame. A run
    # of a recording reads only these frames (engine.run): the ring and clips run at it too
    pose_fps: float | None = None
    # how often the whole body runs, Hz, the body carried by the face mesh between
    # (perception.head_led); 0: on every pose frame; None: the default (body_rate_fps)
    body_fps: float | None = None
    keypoints_path: Path | None = None
    vlm: str = "heuristic"
    vlm_options: dict[str, Any] = field(default_factory=dict)
    strategy: str = "consistency"
    prompts: str = "paper"
    k: int = 5
    temperature: float = 0.7
    eta: float = 0.3  # the paper's 4+/5 rule (stage2.strategies.DEFAULT_ETA)
    seed: int = 0
    trigger: TriggerConfig = field(default_factory=TriggerConfig)  # Stage I
    pad_s: float = 2.0
    proxemic_s: float = 2.0
    clip_dir: Path | None = None
    cache_path: Path | None = None
    # "use": answer from the response cache; "refresh": ask afresh and overwrite it;
    # "off": no cache at all (--no-cache / --refresh-cache)
    cache_mode: str = "use"
    blur_bystanders: bool = False
    clip_preset: str = "ultrafast"  # libx264 preset: the clip must be ready as the padding ends
    recording: str = ""
    policy: str = "prompt"
    gate: str = "preamble"  # the decision layer's call gate (decisions.GATES)
    decision_model_path: Path | None = None
    ring_s: float | None = None
    # Events, outcomes, decisions and frame times kept for the report: None keeps all (a
    # recording's run); a live node keeps the last ``history`` so memory stays flat.
    history: int | None = None

    def __post_init__(self) -> None:
        if self.cache_mode not in CACHE_MODES:
            raise ConfigError(
                f"EngineConfig.cache_mode = {self.cache_mode!r}; use one of {', '.join(CACHE_MODES)}"
            )
        if self.vlm == "replay" and self.cache_mode != "use":
            raise ConfigError(
                "--vlm replay answers from the cache; drop --no-cache / --refresh-cache"
            )
        if not isinstance(self.gate, str):  # the Stage I settings were called `gate` once
            raise ConfigError(
                f"EngineConfig.gate is the call gate's name (preamble, voi, both), not "
                f"{type(self.gate).__name__}; pass Stage I's settings as trigger="
            )

    @property
    def pose_backend(self) -> str:
        return "precomputed" if self.keypoints_path is not None else self.pose

    @property
    def pose_rate_fps(self) -> float:
        """The rate pose runs at, at most (0: every frame)."""
        return self.trigger.fps if self.pose_fps is None else self.pose_fps

    @property
    def body_rate_fps(self) -> float:
        """The rate the whole body runs at, Hz (0: every pose frame): ``body_fps``, or the
        default for the pose backend's head-pose stream (perception.head_pose.body_rate)."""
        from readtheroom.perception.head_pose import body_rate, default_estimator

        return body_rate(default_estimator(self.pose_backend), self.body_fps)

    @property
    def horizon_s(self) -> float:
        """How far back the ring must reach: window + padding before + padding after."""
        if self.ring_s is not None:
            return self.ring_s
        return self.trigger.window_s + 2 * self.pad_s + max(self.proxemic_s, 0.0) + 0.5
