"""``readtheroom export RUN_DIR --to mcap OUT.mcap``: a ROS 2 MCAP that Foxglove opens.

Written with rosbags (ROS 2 CDR messages, their definitions embedded), so any ROS 2 tool
reads it too (``ros2 bag play``, rqt_bag, rosbags). Topics:

- ``/camera/image/compressed`` sensor_msgs/msg/CompressedImage (JPEG): the recording's
  frames, or the clips' frames when the run does not reach its recording;
- ``/people/annotations`` foxglove_msgs/msg/ImageAnnotations, one message per keypoints
  frame: per person a box (LINE_LOOP, coloured by the person's current action), the
  visible COCO-17 keypoints (POINTS), the skeleton (LINE_LIST) and a label;
- ``/readtheroom/log`` rcl_interfaces/msg/Log: Stage I triggers, Stage II answers and
  decisions, one line each;
- ``/people/p<ID>/gaze_probability`` and ``/people/p<ID>/distance_m`` std_msgs/msg/Float64
  for the Plot panel.

Every stamp (header, annotation, log time) is ``EPOCH_NS`` plus the recording time, so
an image and its annotations carry the same stamp. ``OUT.layout.json`` beside the file
is a Foxglove layout (image with annotations, the two plots, the log) for this file's
people, made from the packaged ``foxglove_layout.json``.
"""

from __future__ import annotations

import heapq
import json
import logging
import math
import os
import shutil
import uuid
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from rosbags.rosbag2 import Writer
from rosbags.rosbag2.enums import StoragePlugin
from rosbags.typesys.store import Typestore

from readtheroom.errors import ExportError
from readtheroom.export import EXPORTERS
from readtheroom.export import foxglove_msgs as fm
from readtheroom.export.scene import (
    ACTION_RGB,
    COCO17_SKELETON,
    ActionTimeline,
    log_lines,
    person_rows,
    visible_keypoints,
)
from readtheroom.export.source import EpisodeView, ImageFrame
from readtheroom.recordings.writer import EPOCH_NS

log = logging.getLogger(__name__)

IMAGE_TOPIC = "/camera/image/compressed"
ANNOTATIONS_TOPIC = "/people/annotations"
LOG_TOPIC = "/readtheroom/log"
CAMERA_FRAME = "camera"
LAYOUT_TEMPLATE = "foxglove_layout.json"


def gaze_topic(track_id: int) -> str:
    return f"/people/p{track_id}/gaze_probability"


def distance_topic(track_id: int) -> str:
    return f"/people/p{track_id}/distance_m"


def stamp_ns(t_s: float) -> int:
    return EPOCH_NS + round(t_s * 1e9)


@dataclass(frozen=True, slots=True)
class McapExport:
    """What was written: the file, its layout, and the message count per topic."""

    path: Path
    layout_path: Path
    counts: dict[str, int]
    frames_source: str

    def __str__(self) -> str:
        topics = ", ".join(f"{t} {n}" for t, n in sorted(self.counts.items()))
        return (
            f"wrote {self.path} (frames from {self.frames_source}): {topics}\n"
            f"Foxglove layout: {self.layout_path}"
        )


class _Messages:
    """Builds the messages of one export from the typestore's classes."""

    def __init__(self, store: Typestore) -> None:
        self.store = store
        self.t = store.types

    def time(self, ns: int) -> Any:
        return self.t["builtin_interfaces/msg/Time"](sec=ns // 10**9, nanosec=ns % 10**9)

    def colour(self, rgb: tuple[float, float, float], a: float = 1.0) -> Any:
        return self.t[fm.COLOR](r=rgb[0], g=rgb[1], b=rgb[2], a=a)

    def image(self, frame: ImageFrame) -> bytes:
        ns = stamp_ns(frame.t_s)
        header = self.t["std_msgs/msg/Header"](stamp=self.time(ns), frame_id=CAMERA_FRAME)
        msg = self.t["sensor_msgs/msg/CompressedImage"](
            header=header, format="jpeg", data=np.frombuffer(frame.jpeg, dtype=np.uint8)
        )
        return bytes(self.store.serialize_cdr(msg, "sensor_msgs/msg/CompressedImage"))

    def scalar(self, value: float) -> bytes:
        msg = self.t["std_msgs/msg/Float64"](data=float(value))
        return bytes(self.store.serialize_cdr(msg, "std_msgs/msg/Float64"))

    def log(self, ns: int, level: int, name: str, text: str) -> bytes:
        msg = self.t["rcl_interfaces/msg/Log"](
            stamp=self.time(ns), level=level, name=name, msg=text, file="", function="", line=0
        )
        return bytes(self.store.serialize_cdr(msg, "rcl_interfaces/msg/Log"))

    def _points(self, ns: int, kind: int, xy: list[tuple[float, float]], colour: Any) -> Any:
        return self.t[fm.POINTS_ANNOTATION](
            timestamp=self.time(ns),
            type=kind,
            points=[self.t[fm.POINT2](x=float(x), y=float(y)) for x, y in xy],
            outline_color=colour,
            outline_colors=[],
            fill_color=colour,
            thickness=2.0,
        )

    def annotations(
        self, ns: int, rows: pd.DataFrame, actions: ActionTimeline, t_s: float
    ) -> bytes:
        points, texts = [], []
        for row in person_rows(rows):
            tid = int(row.track_id)
            colour = self.colour(ACTION_RGB.get(actions.at(tid, t_s), ACTION_RGB["probe"]))
            box = (row.bbox_x1, row.bbox_y1, row.bbox_x2, row.bbox_y2)
            if all(math.isfinite(v) for v in box):
                x1, y1, x2, y2 = box
                corners = [(x1, y1), (x2, y1), (x2, y2), (x1, y2)]
                points.append(self._points(ns, fm.LINE_LOOP, corners, colour))
                label = f"p{tid} {actions.at(tid, t_s)}"
                if math.isfinite(row.p_gaze):
                    label += f" p={row.p_gaze:.2f}"
                if math.isfinite(row.distance_m):
                    label += f" {row.distance_m:.1f} m"
                texts.append(
                    self.t[fm.TEXT_ANNOTATION](
                        timestamp=self.time(ns),
                        position=self.t[fm.POINT2](x=float(x1), y=float(max(0.0, y1 - 4))),
                        text=label,
                        font_size=12.0,
                        text_color=colour,
                        background_color=self.colour((0.0, 0.0, 0.0), 0.6),
                    )
                )
            visible = visible_keypoints(row)
            if visible:
                white = self.colour((1.0, 1.0, 1.0))
                points.append(self._points(ns, fm.POINTS, list(visible.values()), white))
                limbs = [
                    xy
                    for a, b in COCO17_SKELETON
                    if a in visible and b in visible
                    for xy in (visible[a], visible[b])
                ]
                if limbs:
                    points.append(self._points(ns, fm.LINE_LIST, limbs, colour))
        msg = self.t[fm.IMAGE_ANNOTATIONS](circles=[], points=points, texts=texts)
        return bytes(self.store.serialize_cdr(msg, fm.IMAGE_ANNOTATIONS))


_Record = tuple[int, int, str, bytes]  # (log time ns, tie-break, topic, CDR bytes)


def _side_messages(view: EpisodeView, msgs: _Messages) -> list[_Record]:
    """Every message except the images, sorted by time."""
    out: list[_Record] = []
    actions = ActionTimeline(view.decisions)
    people = view.people
    if len(people):
        for _frame, rows in people.groupby("frame", sort=True):
            t_s = float(rows["t_s"].iloc[0])
            ns = stamp_ns(t_s)
            out.append((ns, 1, ANNOTATIONS_TOPIC, msgs.annotations(ns, rows, actions, t_s)))
        for row in person_rows(people):
            ns = stamp_ns(float(row.t_s))
            if math.isfinite(row.p_gaze):
                out.append((ns, 2, gaze_topic(int(row.track_id)), msgs.scalar(row.p_gaze)))
            if math.isfinite(row.distance_m):
                out.append((ns, 2, distance_topic(int(row.track_id)), msgs.scalar(row.distance_m)))
    for line in log_lines(view):
        ns = stamp_ns(line.t_s)
        out.append((ns, 3, LOG_TOPIC, msgs.log(ns, line.level, line.name, line.text)))
    out.sort(key=lambda r: (r[0], r[1], r[2]))
    return out


def _images(view: EpisodeView, msgs: _Messages) -> Iterator[_Record]:
    for frame in view.frames():
        yield (stamp_ns(frame.t_s), 0, IMAGE_TOPIC, msgs.image(frame))


def _types_of(records: Iterable[str]) -> dict[str, str]:
    kinds = {
        IMAGE_TOPIC: "sensor_msgs/msg/CompressedImage",
        ANNOTATIONS_TOPIC: fm.IMAGE_ANNOTATIONS,
        LOG_TOPIC: "rcl_interfaces/msg/Log",
    }
    return {t: kinds.get(t, "std_msgs/msg/Float64") for t in records}


@EXPORTERS.register("mcap")
def write_mcap(view: EpisodeView, out: str | os.PathLike[str]) -> McapExport:
    """Write the episode as a ROS 2 MCAP at ``out`` (replaced if it exists) and its
    Foxglove layout beside it."""
    path = Path(out)
    if path.suffix != ".mcap":
        raise ExportError(f"{path}: an MCAP export must end in .mcap; e.g. {path.stem}.mcap")
    path.parent.mkdir(parents=True, exist_ok=True)
    msgs = _Messages(fm.export_typestore())
    side = _side_messages(view, msgs)
    tmp = path.with_name(f".{path.stem}.{uuid.uuid4().hex[:8]}.tmp")
    writer = Writer(tmp, version=9, storage_plugin=StoragePlugin.MCAP)
    counts: dict[str, int] = {}
    conns: dict[str, Any] = {}
    try:
        writer.open()
        for ns, _, topic, data in heapq.merge(_images(view, msgs), side):
            if topic not in conns:
                conns[topic] = writer.add_connection(
                    topic, _types_of([topic])[topic], typestore=msgs.store
                )
            writer.write(conns[topic], ns, data)
            counts[topic] = counts.get(topic, 0) + 1
        writer.close()
        (tmp / f"{tmp.name}.mcap").replace(path)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    layout = write_layout(path, view.track_ids, counts)
    log.info("wrote %s: %s", path, counts)
    return McapExport(path, layout, counts, view.frames_source)


def layout_path_for(path: Path) -> Path:
    return path.with_name(f"{path.stem}.layout.json")


def write_layout(path: Path, track_ids: list[int], counts: dict[str, int]) -> Path:
    """The packaged layout with the plot paths of this file's people filled in."""
    text = resources.files("readtheroom.export").joinpath(LAYOUT_TEMPLATE).read_text("utf-8")
    layout: dict[str, Any] = json.loads(text)

    def paths(topic_of: Any) -> list[dict[str, Any]]:
        return [
            {
                "value": f"{topic_of(tid)}.data",
                "enabled": True,
                "timestampMethod": "receiveTime",
                "label": f"p{tid}",
            }
            for tid in track_ids
            if topic_of(tid) in counts
        ]

    panels = layout["configById"]
    panels["Plot!gaze"]["paths"] = paths(gaze_topic)
    panels["Plot!distance"]["paths"] = paths(distance_topic)
    out = layout_path_for(path)
    out.write_text(json.dumps(layout, indent=2) + "\n", encoding="utf-8")
    return out
