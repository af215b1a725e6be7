"""Per-person streams for ``eval policies``, from a dataset: Stage I events and the
Stage II answer of every 2 s tick (the preamble's clip, or the last 2 s of the track).

Stage II is any reasoner whose backend reasons from the :class:`ClipContext` alone (the
keypoint ``heuristic``), so no video is cut: each clip is a record with no file behind it.
"""

from __future__ import annotations

import asyncio
import logging
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from readtheroom.decisions.voi import clip_kind
from readtheroom.errors import ReadTheRoomError
from readtheroom.evaluation.policies import PersonStream, Tick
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
    ctx: Any  # stage2.ClipContext
    kind: str  # decisions.voi.clip_kind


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
    from readtheroom.formats import read_annotations, read_keypoints
    from readtheroom.formats.annotations import merged_view
    from readtheroom.stage1 import GateConfig, detect_events

    cfg = gate_config or GateConfig(fps=dataset.fps)
    streams: list[PersonStream] = []
    sequences: list[list[tuple[bool, Action | None]]] = []
    for ep in episodes:
        try:
            kp = read_keypoints(dataset.path(ep, "keypoints"))
            events = detect_events(kp, detector, cfg, recording=ep.episode_id)
            ann = merged_view(read_annotations(dataset.path(ep, "annotations")))
            got = asyncio.run(
                _episode_streams(ep, kp, events, ann, reasoner, dataset.fps, cfg.far_m)
            )
        except ReadTheRoomError as err:  # a batch reports a bad item and goes on
            logger.warning("eval policies: skipping episode %s: %s", ep.episode_id, err)
            continue
        for stream, seq in got:
            streams.append(stream)
            if len(seq) > 1:
                sequences.append(seq)
    return streams, sequences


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
    people = {}
    for person in ep.people:
        if person.intent not in ("interact", "donot", "unaware"):
            continue
        track = kp[kp["track_id"] == person.person_id]
        ends = _tick_ends(track, far_m)
        mine = [e for e in events if e.track_id == person.person_id]
        by_tick: dict[float, PreambleEvent] = {}
        for e in mine:  # the first preamble of each tick
            by_tick.setdefault(float(np.ceil(e.t_trigger_s / TICK_S - 1e-9) * TICK_S), e)
        ends = sorted(set(ends) | set(by_tick))
        if not ends:
            continue
        people[person.person_id] = (person, ends)
        triggers = sorted(e.t_trigger_s for e in mine)
        for i, t in enumerate(ends):
            pre = by_tick.get(t)
            before = [x for x in triggers if x < t - TICK_S + 1e-9]
            kind = clip_kind(pre, t, before[-1] if before else None)
            if pre is not None:
                ctx = ClipContext.for_event(pre, kp, fps)
            else:
                tick_event = plain_clip_event(ep.episode_id, person.person_id, t)
                ctx = ClipContext.for_event(tick_event, track, fps, window=(t - TICK_S, t))
            pending.append(_Pending(person.person_id, i, t, pre, ctx, kind))

    async def answer(p: _Pending) -> ReasoningResult | None:
        ev = p.ctx.event
        clip = Clip(
            ev.event_id,
            "",
            ev.kind,
            p.ctx.t_start_s,
            p.ctx.t_end_s,
            fps,
            f"keypoints:{ev.event_id}",
        )
        try:
            result: ReasoningResult = await reasoner.reason(clip, p.ctx)
        except ReadTheRoomError as err:
            logger.warning("eval policies: Stage II failed on %s: %s", ev.event_id, err)
            return None
        return result

    answers = await asyncio.gather(*(answer(p) for p in pending))
    ticks: dict[int, list[Tick]] = {pid: [] for pid in people}
    for p, res in zip(pending, answers, strict=True):
        ticks[p.person].append(Tick(p.t_s, p.preamble, res, max(p.t_s, p.ctx.t_end_s), p.kind))
    out = []
    for pid, (person, ends) in people.items():
        t_dec, seq = _annotation_views(ann, pid)
        stream = PersonStream(
            ep.episode_id,
            pid,
            person.intent == "interact",
            ends[0] - TICK_S,
            tuple(ticks[pid]),
            t_dec,
            ep.day,
        )
        out.append((stream, seq))
    return out
