"""``readtheroom export RUN_DIR --to rerun OUT.rrd``: a Rerun recording (the ``rerun`` extra).

On the ``recording_time`` timeline (seconds of the recording):

- ``camera/image``: the frames (JPEG, ``EncodedImage``);
- ``camera/image/people/p<ID>/box`` and ``.../keypoints``: the box (coloured by the
  person's current action, labelled with it) and the visible COCO-17 keypoints, drawn
  with the skeleton of the ``AnnotationContext`` logged once at the root; both are
  cleared on frames the person is absent from;
- ``people/p<ID>/gaze_probability`` and ``people/p<ID>/distance_m``: scalars;
- ``log``: the triggers, Stage II answers and decisions (``TextLog``).

The file carries a default blueprint: the image, a gaze and a distance plot, the log.
"""

from __future__ import annotations

import logging
import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from readtheroom.errors import ExportError, MissingExtraError
from readtheroom.export import EXPORTERS
from readtheroom.export.scene import (
    ACTION_RGB,
    COCO17_SKELETON,
    WARN,
    ActionTimeline,
    log_lines,
    person_rows,
    visible_keypoints,
)
from readtheroom.export.source import EpisodeView
from readtheroom.records import COCO17

log = logging.getLogger(__name__)

TIMELINE = "recording_time"
IMAGE = "camera/image"
PERSON_CLASS_ID = 0


def box_entity(track_id: int) -> str:
    return f"{IMAGE}/people/p{track_id}/box"


def keypoints_entity(track_id: int) -> str:
    return f"{IMAGE}/people/p{track_id}/keypoints"


def gaze_entity(track_id: int) -> str:
    return f"people/p{track_id}/gaze_probability"


def distance_entity(track_id: int) -> str:
    return f"people/p{track_id}/distance_m"


@dataclass(frozen=True, slots=True)
class RerunExport:
    path: Path
    frames: int
    people: int
    log_lines: int
    frames_source: str

    def __str__(self) -> str:
        return (
            f"wrote {self.path} (frames from {self.frames_source}): {self.frames} frames, "
            f"{self.people} people, {self.log_lines} log lines; open it with `rerun {self.path}`"
        )


def _import_rerun() -> Any:
    try:
        import rerun as rr
    except ImportError as err:
        raise MissingExtraError("the Rerun export", "rerun", "rerun-sdk") from err
    return rr


def _rgb8(action: str) -> tuple[int, int, int]:
    r, g, b = ACTION_RGB.get(action, ACTION_RGB["probe"])
    return round(r * 255), round(g * 255), round(b * 255)


def _blueprint(rr: Any, track_ids: list[int]) -> Any:
    rrb = rr.blueprint
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Spatial2DView(origin=IMAGE, name="camera"),
            rrb.Vertical(
                rrb.TimeSeriesView(
                    name="gaze probability", contents=[gaze_entity(t) for t in track_ids]
                ),
                rrb.TimeSeriesView(
                    name="distance (m)",
                    contents=[distance_entity(t) for t in track_ids] + ["thresholds/**"],
                ),
                rrb.TextLogView(origin="log", name="triggers and decisions"),
            ),
            column_shares=[3, 2],
        )
    )


def _context(rr: Any) -> Any:
    return rr.AnnotationContext(
        [
            rr.ClassDescription(
                info=rr.AnnotationInfo(id=PERSON_CLASS_ID, label="person"),
                keypoint_annotations=[
                    rr.AnnotationInfo(id=i, label=name) for i, name in enumerate(COCO17)
                ],
                keypoint_connections=list(COCO17_SKELETON),
            )
        ]
    )


def _people(rr: Any, rec: Any, view: EpisodeView, actions: ActionTimeline) -> int:
    """Boxes, keypoints and scalars, frame by frame; returns the number of people."""
    shown: set[int] = set()
    people = view.people
    if not len(people):
        return 0
    for _frame, rows in people.groupby("frame", sort=True):
        t_s = float(rows["t_s"].iloc[0])
        rec.set_time(TIMELINE, duration=t_s)
        here = set()
        for row in person_rows(rows):
            tid = int(row.track_id)
            here.add(tid)
            action = actions.at(tid, t_s)
            box = [row.bbox_x1, row.bbox_y1, row.bbox_x2, row.bbox_y2]
            if all(math.isfinite(v) for v in box):
                rec.log(
                    box_entity(tid),
                    rr.Boxes2D(
                        array=box,
                        array_format=rr.Box2DFormat.XYXY,
                        labels=[f"p{tid} {action}"],
                        colors=[_rgb8(action)],
                        class_ids=[PERSON_CLASS_ID],
                    ),
                )
            visible = visible_keypoints(row)
            if visible:
                rec.log(
                    keypoints_entity(tid),
                    rr.Points2D(
                        list(visible.values()),
                        keypoint_ids=list(visible),
                        class_ids=PERSON_CLASS_ID,
                        colors=[_rgb8(action)],
                        radii=2.0,
                    ),
                )
            if math.isfinite(row.p_gaze):
                rec.log(gaze_entity(tid), rr.Scalars(float(row.p_gaze)))
            if math.isfinite(row.distance_m):
                rec.log(distance_entity(tid), rr.Scalars(float(row.distance_m)))
        for tid in shown - here:  # gone from this frame: do not leave the last box up
            rec.log(box_entity(tid), rr.Clear(recursive=False))
            rec.log(keypoints_entity(tid), rr.Clear(recursive=False))
        shown = here
    return int(people["track_id"].nunique())


def _thresholds(rr: Any, rec: Any, view: EpisodeView) -> None:
    """The gate's distances (1.2 m proxemic entry, 4 m ignored) as flat lines."""
    if not len(view.people):
        return
    from readtheroom.stage1.config import GateConfig

    cfg = GateConfig()
    t0, t1 = float(view.people["t_s"].min()), float(view.people["t_s"].max())
    for name, value in (("proxemic_m", cfg.near_m), ("ignored_beyond_m", cfg.far_m)):
        for t in (t0, t1):
            rec.set_time(TIMELINE, duration=t)
            rec.log(f"thresholds/{name}", rr.Scalars(float(value)))


@EXPORTERS.register("rerun")
def write_rrd(view: EpisodeView, out: str | os.PathLike[str]) -> RerunExport:
    """Write the episode as a Rerun recording at ``out`` (replaced if it exists)."""
    path = Path(out)
    if path.suffix != ".rrd":
        raise ExportError(f"{path}: a Rerun export must end in .rrd; e.g. {path.stem}.rrd")
    rr = _import_rerun()
    path.parent.mkdir(parents=True, exist_ok=True)
    rec = rr.RecordingStream("readtheroom", recording_id=f"readtheroom-{view.episode}")
    tmp = path.with_name(f".{path.name}.tmp")
    rec.save(tmp, default_blueprint=_blueprint(rr, view.track_ids))
    rec.log("/", _context(rr), static=True)
    actions = ActionTimeline(view.decisions)
    frames = 0
    for frame in view.frames():
        rec.set_time(TIMELINE, duration=frame.t_s)
        rec.log(IMAGE, rr.EncodedImage(contents=frame.jpeg, media_type="image/jpeg"))
        frames += 1
    people = _people(rr, rec, view, actions)
    _thresholds(rr, rec, view)
    lines = log_lines(view)
    for line in lines:
        rec.set_time(TIMELINE, duration=line.t_s)
        level = rr.TextLogLevel.WARN if line.level >= WARN else rr.TextLogLevel.INFO
        rec.log("log", rr.TextLog(f"[{line.name}] {line.text}", level=level))
    rec.flush()
    rec.disconnect()
    tmp.replace(path)
    return RerunExport(path, frames, people, len(lines), view.frames_source)
