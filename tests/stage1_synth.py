"""Small synthetic keypoint tables for the Stage I tests: heads that turn on cue."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pandas as pd

from readtheroom.formats.keypoints import KEYPOINT_COLUMNS
from readtheroom.records import COCO17, KP

# Angle of each face point around the head (0: nose), and its height offset (px).
_HEAD = {
    "nose": (0.0, 0.0),
    "left_eye": (0.35, -6.0),
    "right_eye": (-0.35, -6.0),
    "left_ear": (np.pi / 2, -2.0),
    "right_ear": (-np.pi / 2, -2.0),
}


def person_frames(
    t_s: np.ndarray,
    yaw_rad: Callable[[np.ndarray], np.ndarray],
    distance_m: Callable[[np.ndarray], np.ndarray],
    cx: float = 300.0,
    jitter_px: float = 0.3,
    rng: np.random.Generator | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(xy (N, 17, 2), conf (N, 17), distance (N,)) of one person whose head yaws."""
    rng = rng or np.random.default_rng(0)
    n = len(t_s)
    yaw = yaw_rad(t_s)
    xy = np.full((n, 17, 2), np.nan)
    conf = np.zeros((n, 17))
    radius, cy = 20.0, 150.0
    for name, (phi, dy) in _HEAD.items():
        a = phi + yaw
        xy[:, KP[name], 0] = cx + radius * np.sin(a)
        xy[:, KP[name], 1] = cy + dy
        seen = np.cos(a) > -0.3  # the far ear hides in profile
        conf[:, KP[name]] = np.where(seen, 0.9, 0.0)
        xy[~seen, KP[name]] = np.nan
    body = {
        "left_shoulder": (cx + 30, 200.0),
        "right_shoulder": (cx - 30, 200.0),
        "left_hip": (cx + 22, 290.0),
        "right_hip": (cx - 22, 290.0),
    }
    for name, (x, y) in body.items():
        xy[:, KP[name]] = (x, y)
        conf[:, KP[name]] = 0.9
    xy += rng.normal(0, jitter_px, xy.shape)
    return xy, conf, distance_m(t_s)


def table(people: dict[int, tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]]) -> pd.DataFrame:
    """Keypoints table from ``{track_id: (t_s, xy, conf, distance)}`` (frames from t at fps)."""
    parts = []
    for tid, (t, xy, conf, dist) in people.items():
        cols: dict[str, np.ndarray] = {
            "frame": np.round(t * 1000).astype(np.int64),  # unique per time stamp
            "t_s": t,
            "track_id": np.full(len(t), tid, np.int64),
            "bbox_x1": np.nanmin(xy[..., 0], 1),
            "bbox_y1": np.nanmin(xy[..., 1], 1),
            "bbox_x2": np.nanmax(xy[..., 0], 1),
            "bbox_y2": np.nanmax(xy[..., 1], 1),
            "distance_m": dist,
        }
        for k, name in enumerate(COCO17):
            cols[f"{name}_x"] = xy[:, k, 0]
            cols[f"{name}_y"] = xy[:, k, 1]
            cols[f"{name}_conf"] = conf[:, k]
        parts.append(pd.DataFrame(cols))
    df = pd.concat(parts, ignore_index=True)
    df = df.loc[:, list(KEYPOINT_COLUMNS)]
    return df.sort_values(["frame", "track_id"], kind="stable").reset_index(drop=True)


def turn(
    t0: float, dur: float, amp: float, back_after: float | None = None
) -> Callable[[np.ndarray], np.ndarray]:
    """Yaw that turns by ``amp`` rad over ``dur`` s at ``t0`` (and back after ``back_after``)."""

    def f(t: np.ndarray) -> np.ndarray:
        s = np.clip((t - t0) / dur, 0, 1)
        y = amp * (s**3 * (10 - 15 * s + 6 * s * s))
        if back_after is not None:
            s2 = np.clip((t - t0 - back_after) / dur, 0, 1)
            y = y - amp * (s2**3 * (10 - 15 * s2 + 6 * s2 * s2))
        return np.asarray(y)

    return f


def scene(
    fps: float = 15.0, duration_s: float = 10.0, seed: int = 0, jitter_px: float = 0.3
) -> pd.DataFrame:
    """Three people: one turns at 3 s and is approached to 1 m; one turns at 6 s far away
    (beyond 4 m); one never turns but the robot comes within 1.2 m at about 5 s."""
    rng = np.random.default_rng(seed)
    t = np.arange(0, duration_s, 1 / fps)
    people = {}
    p1 = person_frames(
        t, turn(3.0, 0.5, -1.2), lambda t: np.maximum(3.0 - 0.25 * t, 1.0), 200, jitter_px, rng
    )
    p2 = person_frames(
        t, turn(6.0, 0.5, 1.1, back_after=1.5), lambda t: np.full_like(t, 5.0), 420, jitter_px, rng
    )
    p3 = person_frames(t, lambda t: np.zeros_like(t), lambda t: 2.2 - 0.2 * t, 560, jitter_px, rng)
    for tid, (xy, conf, d) in zip((1, 2, 3), (p1, p2, p3), strict=True):
        people[tid] = (t, xy, conf, d)
    return table(people)
