"""Per-person streams for ``eval policies`` and ``train decisions``, from a dataset:
Stage I events and the Stage II answer of every 2 s tick (the preamble's clip, or the
last 2 s of the track), and what the replay needs to drive the engine's decision layer
(the person's frames, every Stage I event, the answer of every clip it may ask for).

Stage II is any reasoner whose backend reasons from the :class:`ClipContext` alone (the
keypoint ``heuristic``), so no video is cut: each clip is a record with no file behind it.
"""

from __future__ import annotations

import asyncio
import logging
import os
from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from readtheroom.decisions.streams import ClipAnswer, PersonStream, Tick
from readtheroom.decisions.voi import clip_kind
from readtheroom.errors import EvaluationError, ReadTheRoomError
from readtheroom.records import Action, Clip, PreambleEvent, ReasoningResult

logger = logging.getLogger(__name__)

TICK_S = 2.0  # the paper's decision step: one 2 s clip


def _tick_ends(track: Any, far_m: float) -> list[float]:
    """Ends of the 2 s ticks in which the person is tracked and (median) within ``far_m``."""
    t = track["t_s"].to_numpy(dtype=float)
    d = track["distance_m"].to_numpy(dtype=float)
    k = np.ceil(t / TICK_S - 1e-9).astype(int)
    out = []
    for kk in np.unique(k[k > 0]):
        dist = d[k == kk]
        near = np.nanmedian(dist) <= far_m if np.isfinite(dist).any() else False
        if near:
            out.append(float(kk * TICK_S))
    return out


def _annotation_views(
    ann: Any, person_id: int
) -> tuple[float | None, list[tuple[bool, Action | None]]]:
    """The annotated decision time and the per-interval ``(is_interact, action)`` sequence."""
    rows = ann[ann["person_id"] == person_id].sort_values("t_start_s")
    decided = rows[rows["decision"] != "probe"]
    t_dec = float(decided["t_start_s"].iloc[0]) if len(decided) else None
    seq: list[tuple[bool, Action | None]] = []
    state: bool | None = None
    for sig, dec in zip(rows["signal"], rows["decision"], strict=True):
        if sig == "request":
            state = True
        elif sig in ("reject", "ignoring", "unaware"):
            state = False
        if state is not None:
            seq.append((state, Action(dec)))
    return t_dec, seq


@dataclass(frozen=True)
class _Pending:
    person: int
    tick: int
    t_s: float
    preamble: PreambleEvent | None
    clip_id: str  # the event id of the tick's clip (the preamble's or the plain clip's)
    kind: str  # decisions.voi.clip_kind


def _seen_step_ends(track: Any) -> list[float]:
    """Ends of the 2 s steps ``(end - 2, end)`` holding a frame of the track: the plain
    clips the decision layer may ask for (it judges the distance itself)."""
    t = np.sort(track["t_s"].to_numpy(dtype=float))
    k = np.floor(t / TICK_S + 1e-9).astype(int) + 1
    return [float(kk * TICK_S) for kk in np.unique(k)]


def build_streams(
    dataset: Any,
    episodes: Sequence[Any],
    detector: Any,
    reasoner: Any,
    gate_config: Any = None,
) -> tuple[list[PersonStream], list[list[tuple[bool, Action | None]]]]:
    """Person streams (and annotation sequences for the transition fit) of ``episodes``.

    Stage I runs on each episode's keypoints; Stage II (``reasoner``, any backend that
    reasons from the :class:`ClipContext`, such as ``heuristic``) answers every tick's clip.
    A bad episode is logged and skipped.
    """
    from readtheroom.stage1 import GateConfig

    cfg = gate_config or GateConfig(fps=dataset.fps)
    streams: list[PersonStream] = []
    sequences: list[list[tuple[bool, Action | None]]] = []
    for ep in episodes:
        try:
            got = episode_people(dataset, ep, detector, reasoner, cfg)
        except ReadTheRoomError as err:  # a batch reports a bad item and goes on
            logger.warning("eval policies: skipping episode %s: %s", ep.episode_id, err)
            continue
        for stream, seq in got:
            streams.append(stream)
            if len(seq) > 1:
                sequences.append(seq)
    return streams, sequences


def episode_people(
    dataset: Any, ep: Any, detector: Any, reasoner: Any, cfg: Any
) -> list[tuple[PersonStream, list[tuple[bool, Action | None]]]]:
    """One episode's person streams, each with its annotation sequence (a bad episode
    raises: :func:`build_streams` skips it, a batch reports it)."""
    from readtheroom.formats import read_annotations, read_keypoints
    from readtheroom.formats.annotations import merged_view
    from readtheroom.stage1 import detect_events

    kp = read_keypoints(dataset.path(ep, "keypoints"))
    events = detect_events(kp, detector, cfg, recording=ep.episode_id)
    ann = merged_view(read_annotations(dataset.path(ep, "annotations")))
    return asyncio.run(_episode_streams(ep, kp, events, ann, reasoner, dataset.fps, cfg.far_m))


async def _episode_streams(
    ep: Any,
    kp: Any,
    events: Sequence[PreambleEvent],
    ann: Any,
    reasoner: Any,
    fps: float,
    far_m: float,
) -> list[tuple[PersonStream, list[tuple[bool, Action | None]]]]:
    from readtheroom.stage2 import ClipContext
    from readtheroom.stage2.context import plain_clip_event

    pending: list[_Pending] = []
    clips: dict[str, Any] = {}  # event id -> ClipContext: every clip is reasoned once
    people = {}
    for person in ep.people:
        if person.intent not in ("interact", "donot", "unaware"):
            continue
        track = kp[kp["track_id"] == person.person_id]
        ends = _tick_ends(track, far_m)
        mine = sorted(
            (e for e in events if e.track_id == person.person_id), key=lambda e: e.t_trigger_s
        )
        by_tick: dict[float, PreambleEvent] = {}
        for e in mine:  # the first preamble of each tick
            by_tick.setdefault(float(np.ceil(e.t_trigger_s / TICK_S - 1e-9) * TICK_S), e)
        ends = sorted(set(ends) | set(by_tick))
        if not ends:
            continue
        people[person.person_id] = (person, ends, track, mine)
        triggers = [e.t_trigger_s for e in mine]
        for i, t in enumerate(ends):
            pre = by_tick.get(t)
            before = [x for x in triggers if x < t - TICK_S + 1e-9]
            kind = clip_kind(pre, t, before[-1] if before else None)
            if pre is not None:
                ctx = ClipContext.for_event(pre, kp, fps)
            else:
                tick_event = plain_clip_event(ep.episode_id, person.person_id, t)
                ctx = ClipContext.for_event(tick_event, track, fps, window=(t - TICK_S, t))
            clips.setdefault(ctx.event.event_id, ctx)
            pending.append(_Pending(person.person_id, i, t, pre, ctx.event.event_id, kind))
        # What the decision layer may ask for besides: every preamble (a step may hold
        # two) and the plain clip of every step the person is seen in.
        for e in mine:
            clips.setdefault(e.event_id, ClipContext.for_event(e, kp, fps))
        for t in _seen_step_ends(track):
            plain = plain_clip_event(ep.episode_id, person.person_id, t)
            window = (max(0.0, t - TICK_S), t)
            clips.setdefault(
                plain.event_id, ClipContext.for_event(plain, track, fps, window=window)
            )

    async def answer(ctx: Any) -> ReasoningResult | None:
        ev = ctx.event
        no_video = f"keypoints:{ev.event_id}"  # no file, no frames: the keypoints stand in
        clip = Clip(ev.event_id, "", ev.kind, ctx.t_start_s, ctx.t_end_s, fps, no_video, no_video)
        try:
            result: ReasoningResult = await reasoner.reason(clip, ctx)
        except ReadTheRoomError as err:
            logger.warning("eval policies: Stage II failed on %s: %s", ev.event_id, err)
            return None
        return result

    ids = list(clips)
    results = dict(zip(ids, await asyncio.gather(*(answer(clips[i]) for i in ids)), strict=True))
    answers = {i: ClipAnswer(results[i], clips[i].t_end_s) for i in ids}
    ticks: dict[int, list[Tick]] = {pid: [] for pid in people}
    for p in pending:
        got = answers[p.clip_id]
        ticks[p.person].append(Tick(p.t_s, p.preamble, got.result, max(p.t_s, got.t_end_s), p.kind))
    out = []
    for pid, (person, ends, track, mine) in people.items():
        t_dec, seq = _annotation_views(ann, pid)
        ids_of = {e.event_id for e in mine} | {
            t.preamble.event_id for t in ticks[pid] if t.preamble
        }
        ids_of |= {
            plain_clip_event(ep.episode_id, pid, t).event_id
            for t in [*_seen_step_ends(track), *(t.t_s for t in ticks[pid] if not t.preamble)]
        }
        stream = PersonStream(
            ep.episode_id,
            pid,
            person.intent == "interact",
            ends[0] - TICK_S,
            tuple(ticks[pid]),
            t_dec,
            ep.day,
            frames=tuple(
                zip(
                    track["t_s"].to_numpy(dtype=float).tolist(),
                    track["distance_m"].to_numpy(dtype=float).tolist(),
                    strict=True,
                )
            ),
            preambles=tuple(mine),
            answers={i: answers[i] for i in ids_of},
            n_frames=round(ep.duration_s * fps),
            fps=fps,
        )
        out.append((stream, seq))
    return out


def split_streams(
    dataset_dir: str | os.PathLike[str],
    detector_path: str | os.PathLike[str],
    split: str,
    *,
    seed: int = 0,
    strategy: str = "consistency",
) -> tuple[list[PersonStream], list[list[tuple[bool, Action | None]]]]:
    """The person streams (and annotation sequences) of one split of a dataset, with
    Stage I from ``detector_path`` and Stage II the keypoint ``heuristic``."""
    from readtheroom.formats import read_dataset
    from readtheroom.stage1 import GateConfig, GazeShiftDetector
    from readtheroom.stage2 import Reasoner, create_backend

    ds = read_dataset(dataset_dir)
    episodes = ds.split(split)
    if not episodes:
        raise EvaluationError(
            f"{ds.root}: no {split!r} episodes (episodes by split: "
            f"{dict(Counter(e.split for e in ds.episodes))}); set 'split' in dataset.json"
        )
    detector = GazeShiftDetector.load(detector_path)
    reasoner = Reasoner(create_backend("heuristic"), strategy=strategy, seed=seed)
    return build_streams(ds, episodes, detector, reasoner, GateConfig(fps=ds.fps))
