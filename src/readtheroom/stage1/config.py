"""Stage I settings: one frozen record, thresholds from the paper as defaults."""

from __future__ import annotations

from dataclasses import dataclass

from readtheroom.errors import ConfigError


@dataclass(frozen=True, slots=True)
class TriggerConfig:
    """Thresholds of the preamble trigger (paper, "Stage I Implementation").

    - ``window_s``: length of a scored window (2 s); ``fps``: the detector's time grid
      (15 fps, the robot's camera rate); ``window_len = round(window_s * fps)`` samples.
    - ``near_m``: a proxemic entry is the distance dropping to ``near_m`` or under (Hall's
      personal zone, 1.2 m); it re-arms once the person is beyond ``near_m + hysteresis_m``
      (so depth noise at the boundary is not a stream of entries).
    - ``far_m``: a person beyond this for a whole window is not scored (4 m).
    - ``merge_s``: triggers of one person less than this apart are one event (1 s).
    - ``threshold``: detector probability at or above which a window is a gaze trigger.
    - ``min_conf``: keypoints with confidence under this count as missing.
    - ``min_valid_frac``: a feature needs this fraction of valid samples in a window to be
      used (else it is missing for the classifier; see features.py).
    - ``max_gap_s``: two samples of a track further apart than this are not interpolated.
    - ``settle_s``: the head features of a track's first ``settle_s`` seconds, and of the
      first ``settle_s`` after each gap over ``max_gap_s``, count as missing (the pose
      estimator is still settling on the person; windows.settling).
    """

    window_s: float = 2.0
    near_m: float = 1.2
    far_m: float = 4.0
    merge_s: float = 1.0
    threshold: float = 0.5
    fps: float = 15.0
    min_conf: float = 0.0
    min_valid_frac: float = 0.5
    max_gap_s: float = 0.3
    hysteresis_m: float = 0.15
    settle_s: float = 0.6

    def __post_init__(self) -> None:
        for name in ("window_s", "near_m", "far_m", "fps", "max_gap_s"):
            if not getattr(self, name) > 0:
                raise ConfigError(f"GateConfig.{name} must be > 0, got {getattr(self, name)!r}")
        if self.near_m >= self.far_m:
            raise ConfigError(
                f"GateConfig: near_m ({self.near_m}) must be below far_m ({self.far_m})"
            )
        if not 0.0 <= self.threshold <= 1.0 or not 0.0 < self.min_valid_frac <= 1.0:
            raise ConfigError("GateConfig: threshold must be in [0, 1], min_valid_frac in (0, 1]")
        if min(self.merge_s, self.hysteresis_m, self.min_conf, self.settle_s) < 0:
            raise ConfigError(
                "GateConfig: merge_s, hysteresis_m, min_conf and settle_s must be >= 0"
            )
        if self.window_len < 3:
            raise ConfigError(
                f"GateConfig: window_s * fps = {self.window_s * self.fps:g} samples; need >= 3"
            )

    @property
    def window_len(self) -> int:
        return round(self.window_s * self.fps)


#: The name ``TriggerConfig`` had before ("gate" is the decision layer's call gate now;
#: kept for one release).
GateConfig = TriggerConfig
