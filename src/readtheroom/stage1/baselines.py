"""The paper's two Stage I baselines (section "Stage I Preamble Detection Performance").

- distance-only: a 2 s clip after each entry into the personal zone (``near_m``), whether
  or not the person looked at the robot; the same entry and merge rules as the gate.
- every person every 2 s: one VLM call per tracked person per 2 s slot in which the
  person is seen at all.
"""

from __future__ import annotations

import math

import numpy as np
import pandas as pd

from readtheroom.records import PreambleEvent
from readtheroom.stage1.config import GateConfig
from readtheroom.stage1.gate import TriggerState
from readtheroom.stage1.windows import track_windows


def distance_only_events(
    keypoints: pd.DataFrame, config: GateConfig | None = None, recording: str = ""
) -> list[PreambleEvent]:
    cfg = config or GateConfig()
    events: list[PreambleEvent] = []
    for tw in track_windows(keypoints, cfg, recording or "keypoints"):
        state = TriggerState()
        for t_s, d in zip(tw.t_s, tw.distance_m, strict=True):
            ev = state.step(
                float(t_s), math.nan, False, float(d), math.nan, tw.track_id, cfg, recording
            )
            if ev is not None:
                events.append(ev)
    events.sort(key=lambda e: (e.t_trigger_s, e.track_id))
    return events


def every_2s_calls(keypoints: pd.DataFrame, interval_s: float = 2.0) -> int:
    """Calls if every detected person were sent to the VLM every ``interval_s``."""
    if len(keypoints) == 0:
        return 0
    slot = np.floor(keypoints["t_s"].to_numpy(dtype=np.float64) / interval_s + 1e-9)
    pairs = pd.DataFrame({"track": keypoints["track_id"].to_numpy(), "slot": slot})
    return len(pairs.drop_duplicates())
