"""Stage I on real, labelled clips: hits on turns toward the camera, false alarms elsewhere.

The labels are a CSV with one row per event: ``clip,person,t_start_s,t_end_s,event``
(``../shared/realdata/labels.csv`` is the reference). ``event == "turn_toward_camera"``
marks a gaze-shift preamble; every other event (facing the camera still, turning away,
nodding, looking at a companion...) is a stretch where nothing should fire.

Scoring, per labelled person:

- a turn toward the camera is **hit** when one of the person's gaze events triggers in
  ``[t_end_s - tolerance_s, t_end_s + window_s + tolerance_s]`` (a trigger within the 2 s
  after the turn ends; the labels were read off frames to about +-0.5 s);
- every other event of the person is a **false alarm**, whatever interval it falls in
  (a gate that fires at a track's birth, on a turn away or on a nod calls the VLM for
  nothing); it is reported with the labelled interval it falls in.

Labels name people, the keypoints have track ids; :func:`person_tracks` maps them:

- ``both`` / ``all``: every track of the clip;
- a name with ``left`` or ``right`` (``left girl``): the tracks whose median nose x is
  left / right of the image's centre line;
- any other name (one person in the clip): the main track (most rows) and every track
  that never overlaps it in time (the same person, lost and found again under a new
  id). Tracks seen at the same time as the main one are other people (a companion's
  hand, a passer-by); their events are counted apart, as ``other``.
"""

from __future__ import annotations

import csv
import math
import os
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from readtheroom.errors import ConfigError, EvaluationError
from readtheroom.records import PreambleEvent
from readtheroom.stage1.config import GateConfig
from readtheroom.stage1.gate import WindowScorer, detect_events, score_table

TOWARD = "turn_toward_camera"
LABEL_COLUMNS = ("clip", "person", "t_start_s", "t_end_s", "event")
EVERYONE = frozenset({"both", "all", "everyone"})


@dataclass(frozen=True, slots=True)
class ClipLabel:
    clip: str
    person: str
    t_start_s: float
    t_end_s: float
    event: str

    @property
    def toward_camera(self) -> bool:
        return self.event == TOWARD


def read_labels(path: str | os.PathLike[str]) -> tuple[ClipLabel, ...]:
    """Rows of a labels CSV; a missing column or a bad number names the file and row."""
    p = Path(path)
    if not p.is_file():
        raise EvaluationError(
            f"{p}: labels file not found; write a CSV with columns {','.join(LABEL_COLUMNS)}"
        )
    with p.open(newline="") as fh:
        reader = csv.DictReader(fh)
        missing = [c for c in LABEL_COLUMNS if c not in (reader.fieldnames or [])]
        if missing:
            raise EvaluationError(
                f"{p}: missing column(s) {', '.join(missing)}; expected {','.join(LABEL_COLUMNS)}"
            )
        out = []
        for i, row in enumerate(reader, start=2):
            try:
                a, b = float(row["t_start_s"]), float(row["t_end_s"])
            except ValueError as err:
                raise EvaluationError(f"{p}, line {i}: t_start_s/t_end_s must be seconds") from err
            if not b >= a:
                raise EvaluationError(f"{p}, line {i}: t_end_s ({b}) is before t_start_s ({a})")
            out.append(ClipLabel(row["clip"].strip(), row["person"].strip(), a, b, row["event"]))
    if not out:
        raise EvaluationError(f"{p}: no label rows")
    return tuple(out)


def _side(person: str) -> str | None:
    words = set(re.findall(r"[a-z]+", person.lower()))
    return "left" if "left" in words else "right" if "right" in words else None


def person_tracks(keypoints: pd.DataFrame, person: str, width_px: int) -> list[int]:
    """Track ids that stand for ``person`` (rules in the module docstring)."""
    if len(keypoints) == 0:
        return []
    tracks = keypoints.groupby("track_id")
    if person.lower() in EVERYONE:
        return sorted(int(str(t)) for t in tracks.groups)
    side = _side(person)
    if side is not None:
        x = tracks["nose_x"].median()
        # a track without a nose has no side; use its box centre
        x = x.fillna(0.5 * (tracks["bbox_x1"].median() + tracks["bbox_x2"].median()))
        mid = width_px / 2.0
        chosen = x[x < mid] if side == "left" else x[x >= mid]
        return sorted(int(str(t)) for t in chosen.index)
    sizes = tracks.size()
    main = int(str(sizes.idxmax()))
    main_frames = set(keypoints.loc[keypoints["track_id"] == main, "frame"])
    out = [main]
    for tid, g in tracks:
        t = int(str(tid))
        if t != main and main_frames.isdisjoint(g["frame"]):
            out.append(t)
    return sorted(out)


@dataclass(frozen=True, slots=True)
class ScoredEvent:
    """One gate event and what it counts as: ``hit``, ``false_alarm`` or ``other``."""

    event: PreambleEvent
    person: str
    outcome: str
    label: str  # the labelled interval its trigger falls in ("" if none)


@dataclass(frozen=True)
class ClipResult:
    clip: str
    size: str
    detector: str
    width_px: int
    height_px: int
    turns: int
    hits: int
    false_alarms: int
    other_events: int
    events: tuple[ScoredEvent, ...]
    missed: tuple[ClipLabel, ...]
    # track id -> (grid times, probabilities); person -> track ids
    traces: Mapping[int, tuple[np.ndarray, np.ndarray]] = field(repr=False)
    people: Mapping[str, tuple[int, ...]] = field(repr=False)

    @property
    def ok(self) -> bool:
        return self.hits == self.turns and self.false_alarms == 0

    def row(self) -> dict[str, object]:
        return {
            "clip": self.clip,
            "size": self.size,
            "frame_px": f"{self.width_px}x{self.height_px}",
            "detector": self.detector,
            "turns_toward": self.turns,
            "hits": self.hits,
            "false_alarms": self.false_alarms,
            "other_events": self.other_events,
            "false_alarm_at_s": " ".join(
                f"{e.event.t_trigger_s:.2f}" for e in self.events if e.outcome == "false_alarm"
            ),
        }


def score_clip(
    keypoints: pd.DataFrame,
    labels: Sequence[ClipLabel],
    detector: WindowScorer,
    config: GateConfig,
    *,
    clip: str,
    size: str,
    detector_name: str,
    tolerance_s: float = 0.5,
) -> ClipResult:
    """Events of one clip's keypoints scored against its labels."""
    width = int(keypoints.attrs.get("width_px", 0) or 0)
    height = int(keypoints.attrs.get("height_px", 0) or 0)
    if width <= 0:
        raise EvaluationError(f"{clip}: keypoints table has no width_px; re-run pose estimation")
    people = {
        person: tuple(person_tracks(keypoints, person, width))
        for person in dict.fromkeys(lab.person for lab in labels)
    }
    owner = {t: person for person, ts in people.items() for t in ts}
    events = detect_events(keypoints, detector, config, recording=Path(clip).stem)
    scored: list[ScoredEvent] = []
    hit_labels: set[int] = set()
    for ev in events:
        person = owner.get(ev.track_id)
        if person is None:
            scored.append(ScoredEvent(ev, "", "other", ""))
            continue
        mine = [i for i, lab in enumerate(labels) if lab.person == person]
        hit = next(
            (
                i
                for i in mine
                if labels[i].toward_camera
                and i not in hit_labels
                and labels[i].t_end_s - tolerance_s
                <= ev.t_trigger_s
                <= labels[i].t_end_s + config.window_s + tolerance_s
            ),
            None,
        )
        inside = next(
            (
                labels[i].event
                for i in mine
                if labels[i].t_start_s <= ev.t_trigger_s <= labels[i].t_end_s
            ),
            "",
        )
        if hit is not None:
            hit_labels.add(hit)
            scored.append(ScoredEvent(ev, person, "hit", inside))
        else:
            scored.append(ScoredEvent(ev, person, "false_alarm", inside))
    turns = [i for i, lab in enumerate(labels) if lab.toward_camera]
    traces = {tw.track_id: (tw.t_s, p) for tw, p in score_table(keypoints, detector, config)}
    return ClipResult(
        clip=clip,
        size=size,
        detector=detector_name,
        width_px=width,
        height_px=height,
        turns=len(turns),
        hits=sum(1 for i in turns if i in hit_labels),
        false_alarms=sum(1 for e in scored if e.outcome == "false_alarm"),
        other_events=sum(1 for e in scored if e.outcome == "other"),
        events=tuple(scored),
        missed=tuple(labels[i] for i in turns if i not in hit_labels),
        traces=traces,
        people=people,
    )


@dataclass(frozen=True)
class RealdataResult:
    clips: tuple[ClipResult, ...]

    def table(self) -> pd.DataFrame:
        return pd.DataFrame([c.row() for c in self.clips])

    def totals(self) -> pd.DataFrame:
        t = self.table()
        return (
            t.groupby(["detector", "size"], sort=False)[
                ["turns_toward", "hits", "false_alarms", "other_events"]
            ]
            .sum()
            .reset_index()
        )

    def markdown(self) -> str:
        return "\n\n".join((_markdown(self.totals()), _markdown(self.table())))

    def __str__(self) -> str:
        return self.markdown()


def _markdown(df: pd.DataFrame) -> str:
    cols = [str(c) for c in df.columns]
    lines = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    for row in df.itertuples(index=False):
        lines.append("| " + " | ".join(_cell(v) for v in row) + " |")
    return "\n".join(lines)


def _cell(v: object) -> str:
    if isinstance(v, float):
        return "" if math.isnan(v) else f"{v:g}"
    return str(v)


def labels_by_clip(labels: Sequence[ClipLabel]) -> dict[str, list[ClipLabel]]:
    out: dict[str, list[ClipLabel]] = {}
    for lab in labels:
        out.setdefault(lab.clip, []).append(lab)
    return out


def evaluate_realdata(
    clips_dir: str | os.PathLike[str],
    detectors: Mapping[str, WindowScorer],
    labels: Sequence[ClipLabel] | str | os.PathLike[str] | None = None,
    sizes: Sequence[str] = ("native", "640x360"),
    cache_dir: str | os.PathLike[str] | None = None,
    config: GateConfig | None = None,
    backend: str = "mediapipe",
    tolerance_s: float = 0.5,
    head_pose: str | None = "facemesh",
    pose_width_px: int | None = None,
    body_fps: float | None = None,
    pose_fps: float | None = None,
) -> RealdataResult:
    """Every labelled clip of ``clips_dir`` at every size, for every detector.

    ``labels`` defaults to ``clips_dir/labels.csv``. Keypoints are cached per clip and
    size in ``cache_dir`` (pose estimation runs once; None: no cache), and so is the
    ``head_pose`` stream (perception.head_pose; None: keypoints only).
    ``pose_width_px`` is the working width pose runs at (as ``run --pose-width``;
    None: each size's own). ``body_fps``: the whole body at that rate only, carried by
    the face between (as ``run --body-fps``; needs ``head_pose``; None: the default,
    perception.head_pose.body_rate; 0: every frame). ``pose_fps``: pose on the frames
    ``run --pose-fps`` reads only (None or 0: every frame).
    """
    from readtheroom.evaluation.realdata_keypoints import clip_keypoints, parse_size

    for size in sizes:
        parse_size(size)  # a bad size fails before any pose estimation
    if head_pose is not None:
        from readtheroom.perception.head_pose import HEAD_POSE_ESTIMATORS

        HEAD_POSE_ESTIMATORS.factory(head_pose)  # and so does an unknown estimator
    elif body_fps:
        raise ConfigError(
            f"--body-fps {body_fps:g} carries the body by the head pose: drop --head-pose none"
        )
    from readtheroom.perception.head_pose import body_rate

    body_fps = body_rate(head_pose, body_fps)
    root = Path(clips_dir)
    if labels is None:
        rows = read_labels(root / "labels.csv")
    elif isinstance(labels, (str, os.PathLike)):
        rows = read_labels(labels)
    else:
        rows = tuple(labels)
    cfg = config or GateConfig()
    by_clip = labels_by_clip(rows)
    for clip in by_clip:
        if not (root / clip).is_file():
            raise EvaluationError(
                f"{root / clip}: labelled clip not found; check the labels' clip column"
            )
    results: list[ClipResult] = []
    for size in sizes:
        for clip, clip_labels in by_clip.items():
            kp = clip_keypoints(
                root / clip,
                size,
                cache_dir,
                backend,
                head_pose,
                pose_width_px=pose_width_px,
                body_fps=body_fps,
                pose_fps=pose_fps,
            )
            for name, det in detectors.items():
                results.append(
                    score_clip(
                        kp,
                        clip_labels,
                        det,
                        cfg,
                        clip=clip,
                        size=size,
                        detector_name=name,
                        tolerance_s=tolerance_s,
                    )
                )
    return RealdataResult(tuple(results))


__all__ = [
    "ClipLabel",
    "ClipResult",
    "RealdataResult",
    "ScoredEvent",
    "evaluate_realdata",
    "person_tracks",
    "read_labels",
    "score_clip",
    "write_realdata",
]


def write_realdata(
    result: RealdataResult,
    labels: Sequence[ClipLabel],
    out_dir: str | os.PathLike[str],
    config: GateConfig | None = None,
    tolerance_s: float = 0.5,
) -> list[Path]:
    """``results.csv``, ``summary.md``, ``events.csv`` and one trace PNG per clip, size
    and detector (``traces/<clip>.<size>.<detector>.png``)."""
    from readtheroom.atomic import write_text
    from readtheroom.evaluation.realdata_figures import plot_trace

    cfg = config or GateConfig()
    out = Path(out_dir)
    (out / "traces").mkdir(parents=True, exist_ok=True)
    written = [out / "results.csv", out / "summary.md", out / "events.csv"]
    write_text(written[0], result.table().to_csv(index=False))
    write_text(written[1], result.markdown() + "\n")
    events = [
        {
            "clip": c.clip,
            "size": c.size,
            "detector": c.detector,
            "person": e.person,
            "track_id": e.event.track_id,
            "t_trigger_s": round(e.event.t_trigger_s, 3),
            "score": round(e.event.score, 3),
            "outcome": e.outcome,
            "inside": e.label,
        }
        for c in result.clips
        for e in c.events
    ]
    cols = ["clip", "size", "detector", "person", "track_id", "t_trigger_s", "score"]
    write_text(
        written[2], pd.DataFrame(events, columns=[*cols, "outcome", "inside"]).to_csv(index=False)
    )
    by_clip = labels_by_clip(labels)
    for c in result.clips:
        stem = f"{Path(c.clip).stem}.{c.size}.{_safe(c.detector)}"
        written.append(
            plot_trace(
                c,
                by_clip[c.clip],
                out / "traces" / f"{stem}.png",
                threshold=cfg.threshold,
                window_s=cfg.window_s,
                tolerance_s=tolerance_s,
            )
        )
    return written


def _safe(name: str) -> str:
    return re.sub(r"[^A-Za-z0-9_-]+", "_", name)
