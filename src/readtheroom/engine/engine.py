"""The streaming engine: frames in, decisions out.

Per frame: perception, the Stage I gate, and bookkeeping; Stage II (clip encoding and the
VLM) runs on a background loop, so the frame loop never waits on a VLM. Every person
starts at Probe (the default); a Stage II answer replaces it; a failed answer falls back
to Probe with the reason. Buffers are bounded by the clip horizon, not the recording.
A ``ConfigError`` from Stage II (a key refused mid-run, a model gone) is not one event's
failure: the engine cancels the work in flight, closes its loop, backend and cache, and
raises it from the next ``process_frame``, ``poll`` or ``close``, so the run stops at the
first one (the engine is finished then: build a new one to go on).
"""

from __future__ import annotations

import asyncio
import concurrent.futures
import functools
import logging
import time
from collections import deque
from dataclasses import dataclass, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import cv2
import numpy as np
import pandas as pd

from readtheroom.decisions.layer import DecisionLayer, clip_complete, load_decision_model
from readtheroom.engine.config import EngineConfig
from readtheroom.engine.live_clip import LiveClip
from readtheroom.engine.ring import FrameRing, RingFrame, pack
from readtheroom.engine.worker import BackgroundLoop
from readtheroom.errors import ConfigError
from readtheroom.formats.keypoints import table_from_observations
from readtheroom.records import (
    Action,
    Clip,
    Decision,
    Frame,
    FramePeople,
    PreambleEvent,
    ReasoningResult,
)
from readtheroom.stage2.clips import CLIP_MAX_SIDE_PX
from readtheroom.stage2.job import ClipJob, ClipReasoner, JobResult, reason_job

if TYPE_CHECKING:  # the protocols only: perception's package pulls in its backends
    from readtheroom.perception.base import PoseBackend
    from readtheroom.stage1.gate import WindowScorer

log = logging.getLogger(__name__)


#: What the background loop hands back for one event (the name before ``JobResult``).
Answer = JobResult


@dataclass(frozen=True)
class CallRecord:
    """One Stage II call of a run (a row of calls.jsonl): the event, its clip, the
    reasoning (or the error) and the decision taken on it."""

    event: PreambleEvent
    clip: Clip | None
    result: ReasoningResult | None
    error: str | None
    decision: Decision


#: The name ``CallRecord`` had before (kept for one release).
Outcome = CallRecord


@dataclass
class _Pending:
    job: ClipJob

    @property
    def event(self) -> PreambleEvent:
        return self.job.event

    @property
    def start_s(self) -> float:
        return self.job.start_s

    @property
    def end_s(self) -> float:
        return self.job.end_s


class Engine:
    """Runs the pipeline on a stream of frames.

    Components can be injected (tests inject a slow backend); otherwise they are built
    from ``config``. ``process_frame`` returns the decisions that became ready since the
    previous call; ``close`` waits for the Stage II work still in flight.
    """

    def __init__(
        self,
        config: EngineConfig,
        fps: float,
        *,
        pose: PoseBackend | None = None,
        detector: WindowScorer | None = None,
        reasoner: ClipReasoner | None = None,
    ) -> None:
        from readtheroom.stage1 import PreambleTrigger

        self.config = config
        self.fps = fps
        self.detector = detector if detector is not None else load_detector(config.model_path)
        self.trigger = PreambleTrigger(self.detector, config.trigger, recording=config.recording)
        self.pose = pose if pose is not None else _build_pose(config, fps)
        self._owns_reasoner = reasoner is None  # built here: closed here
        self.reasoner = reasoner if reasoner is not None else build_reasoner(config)
        self.decider = DecisionLayer(
            config.policy,
            config.gate,
            load_decision_model(config.decision_model_path),
            recording=config.recording,
            far_m=config.trigger.far_m,
            fps=fps,
        )
        # What happened, for the run's report; a live node bounds it (``config.history``)
        keep = config.history
        self.gated_out: deque[PreambleEvent] = deque(maxlen=keep)
        self.clip_dir = config.clip_dir
        horizon = config.horizon_s
        self.ring = FrameRing(horizon, fps)
        self._people: deque[FramePeople] = deque(maxlen=self.ring.maxlen)
        self._scores: deque[tuple[float, dict[int, float]]] = deque(maxlen=self.ring.maxlen)
        self._pending: list[_Pending] = []
        self._live: dict[str, LiveClip] = {}
        self._futures: list[tuple[_Pending, concurrent.futures.Future[JobResult]]] = []
        self._known_tracks: set[int] = set()
        self._ready: list[Decision] = []
        self.outcomes: deque[CallRecord] = deque(maxlen=keep)  # the calls, answered
        self.events: deque[PreambleEvent] = deque(maxlen=keep)
        self.decisions: deque[Decision] = deque(maxlen=keep)
        self.latest_people: FramePeople | None = None
        self.latest_action: dict[int, Action] = {}
        self.frame_times_s: deque[float] = deque(maxlen=keep)
        self._clip_scale = 1.0  # ring frame pixels per frame pixel (ring_frame)
        # Offline (not paced to real time): wait, at the start of each frame, for the
        # answers launched so far and apply them in launch order, as if every answer came
        # when its clip ended; otherwise which calls a gate makes and what the belief is
        # when an answer lands would depend on how fast the machine is. `eval policies`
        # replays this order (evaluation/replay.py). `run_recording` sets it unless
        # --realtime.
        self.wait_for_answers = False
        self._loop = BackgroundLoop()

    # -- the frame loop -------------------------------------------------------------
    def process_frame(
        self,
        frame: Frame,
        people: FramePeople | None = None,
        *,
        perception_s: float = 0.0,
        kept: RingFrame | None = None,
    ) -> list[Decision]:
        """Take one frame (with its ``people`` when pose ran elsewhere, ``perception_s``
        the seconds it took there: a frame's time counts its perception wherever it ran;
        ``kept``, the frame as the ring keeps it (:func:`ring_frame`) when made there)."""
        t0 = time.perf_counter() - perception_s
        if kept is None:
            kept = ring_frame(frame)  # clips get the ring's pixels, whichever way
        self._clip_scale = kept.width_px / frame.width_px
        self.ring.push(kept)
        if people is None:
            people = self.pose.process(frame)
        self.latest_people = people
        self._people.append(people)
        for person in people.people:
            if person.track_id not in self._known_tracks:
                self._known_tracks.add(person.track_id)
                self._emit(
                    Decision(
                        t_s=frame.t_s,
                        track_id=person.track_id,
                        action=Action.PROBE,
                        why="default: new person, no preamble yet",
                    )
                )
        settle = self.wait_for_answers
        if settle and self._futures:  # every answer launched so far, in launch order
            self._drain(time.monotonic() + 600.0)
        events = self.trigger.update(people)
        self._scores.append((frame.t_s, dict(self.trigger.scores)))
        for live in self._live.values():  # clips already being encoded get this frame
            live.feed(kept, people, self.trigger.scores.get(live.event.track_id, 0.0))
        for event in events:
            self.events.append(event)
            if self.decider.admit(event):
                self._start(event)
            else:
                self.gated_out.append(event)
        for tick in self.decider.due_ticks(people):
            self.events.append(tick)
            self._start(tick)
        self._launch_due(frame.t_s)
        if not settle:  # settled runs collect at the next frame's start, never by a race
            self._collect()
        self.frame_times_s.append(time.perf_counter() - t0)
        return self._take_ready()

    def poll(self) -> list[Decision]:
        """Decisions whose Stage II answer arrived since the last call, without a frame
        (a live node polls on a timer so that an answer is not held until the next frame)."""
        self._collect()
        return self._take_ready()

    def close(self, timeout_s: float = 600.0) -> list[Decision]:
        """Cut the clips still waiting for their padding and wait for Stage II; then ask
        for the plain clips of the last, unfinished 2 s steps (their gate sees the answers
        just collected) and wait for those."""
        deadline = time.monotonic() + timeout_s
        self._launch_due(float("inf"))
        finished = self._drain(deadline)
        if finished:
            for tick in self.decider.final_ticks():
                self.events.append(tick)
                self._start(tick)
            self._launch_due(float("inf"))
            self._drain(deadline)
        self._release()
        self._loop.close()
        return self._take_ready()

    def _drain(self, deadline: float) -> bool:
        """Wait (until ``deadline``) for the Stage II jobs in flight and collect them."""
        finished = True
        for _pending, fut in list(self._futures):
            remaining = max(0.0, deadline - time.monotonic())
            done, _ = concurrent.futures.wait([fut], timeout=remaining)
            if not done:  # a crash inside the job is reported by _collect, not here
                log.warning("Stage II still busy at the deadline; giving up on the rest")
                finished = False
                break
        self._collect()
        return finished

    # -- internals ------------------------------------------------------------------
    def _job(self, event: PreambleEvent) -> ClipJob:
        return ClipJob.for_event(
            event,
            self.fps,
            pad_s=self.config.pad_s,
            proxemic_s=self.config.proxemic_s,
            plain=self.decider.is_plain_clip(event),  # the last 2 s, as the replay has it
        )

    def _start(self, event: PreambleEvent) -> None:
        """Admit an event: start encoding its clip with the frames already in the ring."""
        p = _Pending(self._job(event))
        self._pending.append(p)
        live = LiveClip(
            self._clip_path(event),
            event,
            p.start_s,
            p.end_s,
            self.fps,
            threshold=self.config.trigger.threshold,
            blur_bystanders=self.config.blur_bystanders,
            preset=self.config.clip_preset,
            rows_scale=self._clip_scale,
        )
        self._live[event.event_id] = live
        # ring, people and scores are appended together every frame: aligned by position
        for frame, people, (_t, scores) in zip(self.ring, self._people, self._scores, strict=True):
            live.feed(frame, people, scores.get(event.track_id, 0.0))

    def _launch_due(self, now_s: float) -> None:
        # the clip [start, end) is complete once the frame just before ``end`` is in
        due = [p for p in self._pending if clip_complete(p.end_s, now_s, 1.0 / self.fps)]
        if not due:
            return
        self._pending = [p for p in self._pending if p not in due]
        for p in due:
            clip_future = self._live.pop(p.event.event_id).finish()
            table = table_from_observations([fp for fp in self._people if p.job.holds(fp.t_s)])
            track = p.event.track_id
            green = p.job.flagged(
                [t for t, _ in self._scores],
                [scores.get(track, 0.0) for _, scores in self._scores],
                self.config.trigger.threshold,
            )
            fut = self._loop.submit(self._stage_two(p, clip_future, table, green))
            self._futures.append((p, fut))

    async def _stage_two(
        self,
        p: _Pending,
        clip_future: concurrent.futures.Future[Clip],
        table: pd.DataFrame,
        green: tuple[float, ...],
    ) -> JobResult:
        done = await reason_job(
            self.reasoner, asyncio.wrap_future(clip_future), p.job.context(table, green)
        )
        if done.error is not None:
            log.warning("event %s: Stage II failed: %s", p.event.event_id, done.error)
        return done

    def _clip_path(self, event: PreambleEvent) -> Path:
        if self.clip_dir is None:
            import tempfile

            self.clip_dir = Path(tempfile.mkdtemp(prefix="readtheroom-clips-"))
        self.clip_dir.mkdir(parents=True, exist_ok=True)
        return self.clip_dir / f"{event.event_id}.mp4"

    def _collect(self) -> None:
        still: list[tuple[_Pending, concurrent.futures.Future[JobResult]]] = []
        for p, fut in self._futures:
            if not fut.done():
                still.append((p, fut))
                continue
            try:
                answer = fut.result()
            except ConfigError:
                self._stop()
                raise
            except Exception as err:  # a bug in a backend must not kill the robot's loop
                log.exception("event %s: Stage II crashed", p.event.event_id)
                answer = JobResult(None, None, f"crashed: {type(err).__name__}: {err}", 0.0)
            outcome = self._outcome(p, answer)
            self.outcomes.append(outcome)
            self._emit(outcome.decision)
        self._futures = still

    def _stop(self) -> None:
        """Give up on the Stage II work still waiting or in flight (a fatal error)."""
        for live in self._live.values():
            live.finish()
        self._live.clear()
        self._pending.clear()
        self._futures.clear()
        self._loop.cancel_all()
        self._release()
        self._loop.close()

    def _release(self) -> None:
        """Close the backend this engine built (its HTTP client, on the loop it belongs
        to) and its response cache now, not whenever they are garbage collected: the
        cache's last close folds its WAL back into cache.sqlite, which must not happen
        later, under another run's feet."""
        if not self._owns_reasoner:
            return
        backend = getattr(self.reasoner, "backend", None)
        if backend is not None:
            try:
                self._loop.submit(backend.aclose()).result(timeout=5.0)
            except Exception:  # closing is best effort: the answers are written already
                log.debug("closing the VLM backend failed", exc_info=True)
        cache = getattr(self.reasoner, "cache", None)
        if cache is not None:
            cache.close()

    def _outcome(self, p: _Pending, answer: JobResult) -> CallRecord:
        # on the frame loop's thread: the decision layer keeps per-person state
        return decide_outcome(self.decider, p.event, p.end_s, answer)

    def _emit(self, decision: Decision) -> None:
        self.latest_action[decision.track_id] = decision.action
        self.decisions.append(decision)
        self._ready.append(decision)

    def _take_ready(self) -> list[Decision]:
        ready, self._ready = self._ready, []
        return ready

    @property
    def busy(self) -> int:
        """Stage II jobs waiting for padding or in flight."""
        return len(self._pending) + len(self._futures)

    def annotate(self, frame: Frame) -> np.ndarray:
        """The frame with every tracked person's box and current action, for monitoring."""
        from readtheroom.engine.overlay import draw_people

        return draw_people(frame.rgb, self.latest_people, self.latest_action, self.trigger.scores)


def decide_outcome(
    layer: DecisionLayer, event: PreambleEvent, t_s: float, answer: JobResult
) -> CallRecord:
    """The decision for one Stage II answer (streaming and batch paths alike): the
    policy's choice, or Probe with the reason when Stage II failed."""
    decision = layer.decision(event, answer.result, t_s, answer.error, answer.latency_s)
    return CallRecord(event, answer.clip, answer.result, answer.error, decision)


@functools.lru_cache(maxsize=4)
def _load_detector_cached(path: str, mtime_ns: int) -> Any:
    from readtheroom.stage1 import load_detector as load

    return load(path)  # a detector file, or a registered name (geometric)


def load_detector(path: Path) -> Any:
    """The detector at ``path``, loaded once per file version: a batch of recordings
    shares one model, and skops' safe loading costs about a second."""
    try:
        mtime = Path(path).stat().st_mtime_ns
    except OSError:
        mtime = 0  # let the loader raise its own one-line error
    return _load_detector_cached(str(path), mtime)


def _build_pose(config: EngineConfig, fps: float) -> PoseBackend:
    from readtheroom.perception import at_rate, at_working_size, create_backend
    from readtheroom.perception.head_pose import with_default_head_pose

    options = dict(config.pose_options)
    if config.keypoints_path is not None:
        options.setdefault("path", config.keypoints_path)
    pose = at_working_size(create_backend(config.pose_backend, **options), config.pose_width_px)
    # mediapipe: the face mesh (and the body less often, led by the head)
    pose = with_default_head_pose(pose, config.pose_backend, config.body_rate_fps)
    return at_rate(pose, fps, config.pose_rate_fps)


def build_reasoner(config: EngineConfig) -> ClipReasoner:
    from readtheroom.stage2 import build_reasoner as build
    from readtheroom.stage2.cache import open_cache

    cache = (
        None
        if config.cache_path is None or config.cache_mode == "off"
        else open_cache(config.cache_path, reuse=config.cache_mode == "use")
    )
    return build(
        config.vlm,
        dict(config.vlm_options),
        cache,
        strategy=config.strategy,
        prompts=config.prompts,
        k=config.k,
        temperature=config.temperature,
        eta=config.eta,
        seed=config.seed,
    )


def ring_frame(frame: Frame) -> RingFrame:
    """The frame as the ring keeps it: at the clips' size (at most CLIP_MAX_SIDE_PX on
    its long side) and without depth, which no clip shows, packed as I420 (``ring.pack``).
    A 1280x720 stream's ring then holds 28% of the bytes. No engine state: the offline
    run makes it on the perceiving thread, off the loop (``perceive_ahead``)."""
    h, w = frame.rgb.shape[:2]
    scale = min(1.0, CLIP_MAX_SIDE_PX / max(h, w))
    if scale == 1.0:
        return pack(frame)
    size = (round(w * scale), round(h * scale))
    # bilinear: INTER_AREA at a 0.75 ratio costs ~10x more, on every frame
    small = cv2.resize(frame.rgb, size, interpolation=cv2.INTER_LINEAR)
    return pack(replace(frame, rgb=np.asarray(small, np.uint8), depth_m=None))
