"""Monitoring overlay: every tracked person's box, id and current action."""

from __future__ import annotations

import cv2
import numpy as np

from readtheroom.records import Action, FramePeople

_COLOURS = {
    Action.APPROACH: (40, 180, 60),
    Action.LEAVE: (200, 40, 40),
    Action.PROBE: (230, 200, 40),
}


def draw_people(
    rgb: np.ndarray,
    people: FramePeople | None,
    actions: dict[int, Action],
    scores: dict[int, float],
) -> np.ndarray:
    out = np.ascontiguousarray(rgb.copy())
    if people is None:
        return out
    for p in people.people:
        action = actions.get(p.track_id, Action.PROBE)
        colour = _COLOURS[action]
        if not np.all(np.isfinite(p.bbox_xyxy_px)):
            continue
        x1, y1, x2, y2 = (round(v) for v in p.bbox_xyxy_px)
        cv2.rectangle(out, (x1, y1), (x2, y2), colour, 2)
        label = f"#{p.track_id} {action.value} p={scores.get(p.track_id, 0.0):.2f}"
        cv2.putText(out, label, (x1, max(12, y1 - 4)), cv2.FONT_HERSHEY_SIMPLEX, 0.45, colour, 1)
    return out
