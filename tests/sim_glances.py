"""Where a simulated glance at the robot ends, as the detector's yaw estimate sees it."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from readtheroom.records import KP
from readtheroom.stage1.features import head_yaw_deg

_REAL = json.loads((Path(__file__).parents[1] / "bench" / "pose_noise_real.json").read_text())
# yaw at the end of the real clips' labelled turns toward the camera (mediapipe)
REAL_TURN_ENDS_DEG = [
    t["yaw_end_deg"] for t in _REAL["turns"] if t["event"] == "turn_toward_camera"
]


def keypoint_yaw_deg(projected: Any) -> np.ndarray:
    """|head yaw| (deg) of the noise-free keypoints, by ``features.head_yaw_deg``."""
    xy = projected.xy_px
    nose = xy[:, KP["nose"]]
    f = np.zeros((len(xy), 7))
    f[:, 0:2] = xy[:, KP["left_ear"]] - nose
    f[:, 2:4] = xy[:, KP["right_ear"]] - nose
    return np.asarray(np.abs(head_yaw_deg(f)))


def glance_ends_deg(sims: list[Any]) -> tuple[list[float], int]:
    """For every gaze shift whose turn arrives before the episode ends: the smallest
    |yaw| from its onset to 0.3 s after its arrival; and how many of those people had
    the robot beyond the neck's range of their planned torso (the trunk must turn)."""
    ends, behind = [], 0
    for sim in sims:
        for m, pr in zip(sim.motions, sim.projected, strict=True):
            if not math.isfinite(m.t_gaze_turn_s):
                continue
            t_g = m.events.t_gaze_s
            i0, i1 = int(t_g * 15), round((2 * m.t_gaze_turn_s - t_g) * 15)
            if i1 >= len(m.head_yaw_rad):
                continue
            ends.append(float(keypoint_yaw_deg(pr)[i0 : i1 + 5].min()))
            d = sim.timeline.robot_xy_m[i1] - m.xy_m[i1]
            rel = math.atan2(d[1], d[0]) - m.plan.body_yaw_rad
            behind += abs((rel + math.pi) % (2 * math.pi) - math.pi) > math.radians(90)
    return ends, behind
