"""FAKE keypoint tracks and frames for tests and benchmarks: one synthetic person whose
keypoints act out a behaviour (facing the camera, turned away, waving, approaching)."""

from __future__ import annotations

import numpy as np
import pandas as pd

from readtheroom.formats.keypoints import KEYPOINT_COLUMNS, _coerce
from readtheroom.records import COCO17, Frame, PreambleEvent, TriggerKind


def synthetic_track(
    behaviour: str,
    *,
    track_id: int = 1,
    n_frames: int = 90,
    fps: float = 15.0,
    t0_s: float = 0.0,
    x_px: float = 200.0,
    distance_m: tuple[float, float] = (2.5, 2.5),
    frame0: int = 0,
) -> pd.DataFrame:
    """Rows (keypoints schema) of one person doing ``behaviour``: ``facing`` (head toward
    the camera throughout), ``away`` (turned away), ``wave`` (facing, right wrist above
    the shoulder mid-clip), ``glance`` (away, a brief look at the camera mid-clip)."""
    rows = []
    dists = np.linspace(distance_m[0], distance_m[1], n_frames)
    for i in range(n_frames):
        r: dict[str, float] = dict.fromkeys(KEYPOINT_COLUMNS, np.nan)
        mid = n_frames // 3 <= i < n_frames // 3 + max(4, n_frames // 10)
        facing = behaviour in ("facing", "wave") or (behaviour == "glance" and mid)
        cx, top = x_px, 60.0
        pts = {
            "left_shoulder": (cx + 40, top + 90),
            "right_shoulder": (cx - 40, top + 90),
            "left_hip": (cx + 30, top + 230),
            "right_hip": (cx - 30, top + 230),
            "left_elbow": (cx + 50, top + 150),
            "right_elbow": (cx - 50, top + 150),
            "left_wrist": (cx + 55, top + 200),
            "right_wrist": (cx - 55, top + 200),
        }
        if facing:
            pts.update(
                {
                    "nose": (cx, top + 30),
                    "left_eye": (cx + 8, top + 22),
                    "right_eye": (cx - 8, top + 22),
                    "left_ear": (cx + 18, top + 28),
                    "right_ear": (cx - 18, top + 28),
                }
            )
        else:
            pts.update({"left_ear": (cx + 12, top + 28)})
        if behaviour == "wave" and n_frames // 3 <= i < 2 * n_frames // 3:
            pts["right_wrist"] = (cx - 60, top + 40)
            pts["right_elbow"] = (cx - 60, top + 80)
        jitter = 0.4 * np.sin(i * 1.7)
        for name in COCO17:
            if name in pts:
                r[f"{name}_x"], r[f"{name}_y"] = pts[name][0] + jitter, pts[name][1]
                r[f"{name}_conf"] = 0.9
            else:
                r[f"{name}_conf"] = 0.0
        r.update(
            frame=frame0 + i,
            t_s=t0_s + i / fps,
            track_id=track_id,
            distance_m=float(dists[i]),
            bbox_x1=cx - 70,
            bbox_y1=top,
            bbox_x2=cx + 70,
            bbox_y2=top + 300,
        )
        rows.append(r)
    return _coerce(pd.DataFrame(rows, columns=list(KEYPOINT_COLUMNS)))


def synthetic_frames(
    n_frames: int = 90, fps: float = 15.0, t0_s: float = 0.0, size: tuple[int, int] = (480, 640)
) -> list[Frame]:
    """Plain grey frames with a faint gradient (so the encoder has something to do)."""
    h, w = size
    base = np.tile(np.linspace(90, 150, w, dtype=np.float32), (h, 1))
    out = []
    for i in range(n_frames):
        img = np.repeat((base + (i % 10))[:, :, None], 3, axis=2).astype(np.uint8)
        out.append(Frame(index=i, t_s=t0_s + i / fps, rgb=img))
    return out


def synthetic_event(
    kind: TriggerKind = TriggerKind.GAZE,
    *,
    event_id: str = "ev1",
    track_id: int = 1,
    t_start_s: float = 2.0,
    t_end_s: float = 4.0,
) -> PreambleEvent:
    trigger = t_end_s if kind is TriggerKind.GAZE else t_start_s
    return PreambleEvent(
        event_id,
        track_id,
        kind,
        t_start_s,
        t_end_s,
        trigger,
        0.9 if kind is TriggerKind.GAZE else 1.0,
    )
