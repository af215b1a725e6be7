"""``readtheroom run``: the engine over recorded bags or videos, writing a run directory.

RUN_DIR/events.jsonl, calls.jsonl, decisions.jsonl, clips/, keypoints.parquet (what pose
found; the next run on the same recording with the same pose settings replays it,
``engine.kept_keypoints``), summary.json (the CLI adds report.html: presentation is not
the engine's business).
A dataset folder (with dataset.json) or a folder of recordings runs one recording after
the other into RUN_DIR/<name>/; a failed recording is reported and skipped (and listed
in RUN_DIR/failures.json); a finished one (its summary.json exists, its run.json records
the same config hash) is not run again, so an interrupted batch resumes. The run
directory is locked while a run writes it, and temps an interrupted run left are removed
at the next start (``engine.outdir``).
"""

from __future__ import annotations

import contextlib
import dataclasses
import logging
import statistics
import time
from collections import Counter
from collections.abc import Callable, Generator, Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from readtheroom.atomic import write_json, write_jsonl
from readtheroom.engine.config import EngineConfig
from readtheroom.engine.engine import CallRecord, Engine, ring_frame
from readtheroom.engine.kept_keypoints import keep_keypoints, pose_made_by, reusable_keypoints
from readtheroom.engine.outdir import (
    LOCK,
    clean_leftovers,
    config_hash,
    fingerprint,
    is_done,
    locked,
    write_record,
)
from readtheroom.engine.perceive_ahead import perceived_ahead
from readtheroom.engine.prefetch import prefetched
from readtheroom.engine.ring import RingFrame
from readtheroom.errors import ConfigError
from readtheroom.perception.pose_rate import frames_per_pose
from readtheroom.records import Decision, Frame, FramePeople, ReasoningStatus

if TYPE_CHECKING:
    from readtheroom.executors import Executor, TaskResources
    from readtheroom.recordings import RecordingInfo

log = logging.getLogger(__name__)


@dataclass
class RunResult:
    """What one recording's run produced (also written as summary.json)."""

    recording: str
    out_dir: Path
    duration_s: float
    frames: int
    wall_s: float
    events: int
    calls: dict[str, int]
    decisions: dict[str, int]
    vlm_requests: int
    stage2_latency_s: dict[str, float]
    frame_loop_ms: dict[str, float]
    realtime: bool = False
    action_after_padding_s: dict[str, float] = field(default_factory=dict)
    pose_reused: bool = False  # keypoints.parquet of an earlier run replayed, pose not run
    failed_calls: int = 0  # Stage II calls that ended in an error or a failed status

    @property
    def speed_x(self) -> float:
        return self.duration_s / self.wall_s if self.wall_s > 0 else float("inf")

    def to_dict(self) -> dict[str, Any]:
        d = dataclasses.asdict(self)
        d["out_dir"] = str(self.out_dir)
        d["speed_x_realtime"] = self.speed_x
        return d


def run_recording(
    recording: str | Path,
    config: EngineConfig,
    out_dir: str | Path,
    *,
    realtime: bool = False,
    progress: bool = False,
    engine_factory: Callable[[EngineConfig, float], Engine] | None = None,
    perceive_ahead: bool = True,
) -> RunResult:
    """Run the streaming engine over one recording and write its run directory (its
    outputs, run.json recording what made them, summary.json last). ``perceive_ahead``
    False: pose runs on the loop's thread (the same outputs, slower; tests compare)."""
    out = Path(out_dir)
    with locked(out):
        clean_leftovers(out)
        return _run_recording(
            recording, config, out, realtime, progress, engine_factory, perceive_ahead
        )


@dataclass(frozen=True)
class RunStart:
    """What a run is about to do, for its start-up line: the recording as opened, and the
    keypoints an earlier run kept in the folder that it replays instead of running pose
    (None: pose runs, or the config names its own keypoints file)."""

    recording: RecordingInfo
    replayed_keypoints: Path | None


def resume_or_run(
    recording: str | Path,
    config: EngineConfig,
    out_dir: str | Path,
    *,
    force: bool = False,
    realtime: bool = False,
    progress: bool = False,
    on_start: Callable[[RunStart], None] | None = None,
) -> tuple[RunResult, bool]:
    """The recording's result and whether it was resumed: a finished ``out_dir`` made
    by this config is read back; one made otherwise is refused (``force``: run afresh).
    ``on_start`` is called once the run will really start (after the lock and the
    resume check, so a refusal stays the only line the user sees), with the recording
    the run opened (opened once: the start-up line reads it there)."""
    out = Path(out_dir)
    with locked(out):
        clean_leftovers(out)
        made_by = fingerprint(config, Path(recording))
        if is_done(out, made_by, force=force):
            return _load_result(out), True
        result = _run_recording(
            recording, config, out, realtime, progress, None, True, on_start, made_by
        )
        return result, False


def _run_recording(
    recording: str | Path,
    config: EngineConfig,
    out: Path,
    realtime: bool,
    progress: bool,
    engine_factory: Callable[[EngineConfig, float], Engine] | None,
    perceive_ahead: bool,
    on_start: Callable[[RunStart], None] | None = None,
    made_by: dict[str, Any] | None = None,
) -> RunResult:
    from readtheroom.recordings import open_recording, recording_name

    if made_by is None:
        made_by = fingerprint(config, Path(recording))
    out.mkdir(parents=True, exist_ok=True)
    name = config.recording or recording_name(recording)
    cfg = dataclasses.replace(
        config,
        recording=name,
        clip_dir=out / "clips",
        cache_path=config.cache_path if config.cache_path is not None else out / "cache.sqlite",
    )
    after_padding: list[float] = []
    # pose is kept in the folder and replayed when recording and pose settings match
    pose_by = pose_made_by(made_by)
    own_pose = engine_factory is None and config.keypoints_path is None
    kept = reusable_keypoints(out, pose_by) if own_pose else None
    seen: list[FramePeople] | None = [] if own_pose and kept is None else None
    with contextlib.ExitStack() as stack:
        rec = stack.enter_context(open_recording(recording))
        if on_start is not None:
            on_start(RunStart(rec.info(), kept))
        # The run reads the recording at pose's rate (the detector's grid by default: every
        # other frame of a 30 fps video); the engine, its ring and clips run at that rate.
        every = frames_per_pose(rec.fps, config.pose_rate_fps)
        fps = rec.fps / every
        if engine_factory is not None:
            engine = engine_factory(cfg, fps)
        else:
            engine = Engine(cfg, fps, pose=None if kept is None else _replay(kept))
            # the run made the pose backend: its graphs stop here, once nothing perceives
            # (the closes below run first), not at the interpreter's exit
            stack.callback(engine.pose.close)
        engine.wait_for_answers = not realtime  # offline: decisions independent of speed
        # decoded on a reader thread, ahead of the loop; closed before the recording is
        decoded = stack.enter_context(contextlib.closing(prefetched(rec.frames(every=every))))
        # offline, pose runs a frame ahead on a thread of its own (closed before decoding)
        perceived = stack.enter_context(
            contextlib.closing(_perceived(engine, decoded, ahead=perceive_ahead and not realtime))
        )
        total = None if rec.frame_count is None else -(-rec.frame_count // every)
        frames = _progress(perceived, total, progress, name)
        wall0 = time.perf_counter()
        n = 0
        last_t = 0.0
        for frame, people, perception_s, kept_frame in frames:
            if realtime:
                _pace(wall0, frame.t_s)
            ready = engine.process_frame(frame, people, perception_s=perception_s, kept=kept_frame)
            if seen is not None and engine.latest_people is not None:
                seen.append(engine.latest_people)
            if realtime:
                after_padding.extend(_delays(ready, wall0))
            n += 1
            last_t = frame.t_s
        ready = engine.close()
        if realtime:
            after_padding.extend(_delays(ready, wall0))
        wall = time.perf_counter() - wall0
    duration = last_t + 1.0 / fps if n else 0.0
    result = _summarise(engine, name, out, duration, n, wall, realtime, after_padding)
    result.pose_reused = kept is not None
    if seen is not None:
        size = (int(rec.width_px), int(rec.height_px))
        # the frame indices are the recording's: so is the rate they count at
        keep_keypoints(out, seen, pose_by, fps=rec.fps, width_px=size[0], height_px=size[1])
    _write_outputs(engine, result, out, made_by)
    return result


def _perceived(
    engine: Engine, frames: Iterator[Frame], *, ahead: bool
) -> Generator[tuple[Frame, FramePeople | None, float, RingFrame | None], None, None]:
    """Each frame with its people, pose's seconds and its ring frame when pose runs
    ahead, or with None (the engine runs pose itself when the frame's turn comes)."""
    if not ahead:
        yield from ((frame, None, 0.0, None) for frame in frames)
        return
    with contextlib.closing(perceived_ahead(engine.pose, frames, keep=ring_frame)) as ahead_of_loop:
        for p in ahead_of_loop:
            yield p.frame, p.people, p.perception_s, p.kept


def _replay(keypoints: Path) -> Any:
    from readtheroom.perception import create_backend

    log.info("pose: replaying %s (same recording and pose settings)", keypoints)
    return create_backend("precomputed", path=keypoints)


def _pace(wall0: float, t_s: float) -> None:
    delay = wall0 + t_s - time.perf_counter()
    if delay > 0:
        time.sleep(delay)


def _delays(decisions: list[Decision], wall0: float) -> list[float]:
    """Seconds between the clip's padding end (``t_s`` of a Stage II decision) and now."""
    now = time.perf_counter() - wall0
    return [now - d.t_s for d in decisions if d.event_id is not None]


def _progress(frames: Iterator[Any], total: int | None, enabled: bool, name: str) -> Iterator[Any]:
    if not enabled:
        return frames
    from tqdm import tqdm

    return iter(tqdm(frames, total=total, desc=name, unit="frame", leave=False))


def _stats(values: Iterable[float], scale: float = 1.0) -> dict[str, float]:
    s = sorted(v * scale for v in values)
    if not s:
        return {}
    return {
        "median": statistics.median(s),
        "p95": s[min(len(s) - 1, int(0.95 * len(s)))],
        "max": s[-1],
        "n": float(len(s)),
    }


def _summarise(
    engine: Engine,
    name: str,
    out: Path,
    duration: float,
    n: int,
    wall: float,
    realtime: bool,
    after_padding: list[float],
) -> RunResult:
    # calls are the events that reached Stage II (the gate may turn Stage I events away)
    kinds = Counter(o.event.kind.value for o in engine.outcomes)
    actions = Counter(d.action.value for d in engine.decisions if d.event_id is not None)
    requests = sum(
        sum(1 for c in o.result.calls if not c.cached) for o in engine.outcomes if o.result
    )
    return RunResult(
        recording=name,
        out_dir=out,
        duration_s=duration,
        frames=n,
        wall_s=wall,
        events=len(engine.events),
        calls={
            "gaze": kinds.get("gaze", 0),
            "proxemic": kinds.get("proxemic", 0),
            "total": len(engine.outcomes),
            "gated_out": len(engine.gated_out),
        },
        decisions={a: actions.get(a, 0) for a in ("approach", "leave", "probe")},
        vlm_requests=requests,
        stage2_latency_s=_stats([o.decision.latency_s or 0.0 for o in engine.outcomes]),
        frame_loop_ms=_stats(engine.frame_times_s, 1000.0),
        realtime=realtime,
        action_after_padding_s=_stats(after_padding),
        failed_calls=sum(1 for o in engine.outcomes if _failed(o)),
    )


def _failed(outcome: CallRecord) -> bool:
    return outcome.result is None or outcome.result.status is ReasoningStatus.FAILED


def outcome_row(outcome: CallRecord, out: Path) -> dict[str, Any]:
    """One calls.jsonl row: the event, its clip (relative path) and Stage II's output."""
    row: dict[str, Any] = {"event_id": outcome.event.event_id, "event": outcome.event.to_dict()}
    if outcome.clip is not None:
        clip_path = Path(outcome.clip.path)
        row["clip"] = (
            str(clip_path.relative_to(out)) if clip_path.is_relative_to(out) else str(clip_path)
        )
    if outcome.result is not None:
        from readtheroom.stage2 import result_to_dict

        row.update(result_to_dict(outcome.result))
    else:
        row.update({"action": "probe", "deferred": False, "error": outcome.error})
    row["decision"] = outcome.decision.to_dict()
    return row


def _write_outputs(engine: Engine, result: RunResult, out: Path, made_by: dict[str, Any]) -> None:
    write_jsonl(out / "events.jsonl", (e.to_dict() for e in engine.events))
    write_jsonl(out / "calls.jsonl", (outcome_row(o, out) for o in engine.outcomes))
    write_jsonl(out / "decisions.jsonl", (d.to_dict() for d in engine.decisions))
    write_record(out, made_by)
    # summary.json last: its presence marks the recording as done (resume).
    write_json(out / "summary.json", result.to_dict())


@dataclass
class MultiRunResult:
    """What ``run_many`` produced: one result per recording run, the failures, the
    recordings resumed (also written as the run directory's summary.json)."""

    results: list[RunResult]
    failures: dict[str, str]
    skipped: list[str]

    def to_dict(self) -> dict[str, Any]:
        total = Counter[str]()
        decisions = Counter[str]()
        for r in self.results:
            total.update(r.calls)
            decisions.update(r.decisions)
        duration = sum(r.duration_s for r in self.results)
        wall = sum(r.wall_s for r in self.results)
        return {
            "recordings": len(self.results),
            "failed": self.failures,
            "resumed": self.skipped,
            "calls": dict(total),
            "decisions": dict(decisions),
            "failed_calls": sum(r.failed_calls for r in self.results),
            "duration_s": duration,
            "wall_s": wall,
            "speed_x_realtime": duration / wall if wall > 0 else None,
        }


@dataclass(frozen=True)
class RecordingJob:
    """One recording's run, as an executor ships it to a worker: paths and the config,
    never frames (the worker reads the recording itself, from storage every node sees).
    ``take_over`` lets a retried task take the folder's lock over whatever pid it names
    (the batch's own lock keeps any other run out, and a scheduler retries a task only
    once its worker is gone, maybe on another machine, where that pid means nothing)."""

    path: Path
    config: EngineConfig
    out_dir: Path
    realtime: bool = False
    progress: bool = False
    take_over: bool = False


def run_job(job: RecordingJob) -> RunResult:
    """Run one :class:`RecordingJob` (module-level, so a remote executor can ship it)."""
    if job.take_over:
        (job.out_dir / LOCK).unlink(missing_ok=True)
    return run_recording(
        job.path, job.config, job.out_dir, realtime=job.realtime, progress=job.progress
    )


def run_many(
    items: list[tuple[str, Path, EngineConfig]],
    out_dir: Path,
    *,
    realtime: bool = False,
    progress: bool = False,
    on_error: Callable[[str, str], None] | None = None,
    meta: dict[str, Any] | None = None,
    force: bool = False,
    executor: Executor | None = None,
) -> MultiRunResult:
    """Run several recordings into ``out_dir/<name>/``; a failure is reported, listed in
    ``out_dir/failures.json`` and skipped, and the rest still run.

    Every finished folder is checked against this run's config before anything runs: a
    folder made otherwise is refused (:class:`ConfigError`) unless ``force``. ``meta``
    (the dataset folder, the strategy ...) is written to ``out_dir/run.json`` with the
    version, each recording's config hash and the time, so that evaluation can find the
    ground truth.

    ``executor`` runs the recordings (default: one after the other, here); results are
    listed in the order of ``items`` whichever finishes first. A distributed executor
    shares one response cache folder (``out_dir/responses/`` unless the config names
    one) and refuses a SQLite cache, which is not safe across machines."""
    from readtheroom import __version__
    from readtheroom.executors import create_executor

    runner = executor or create_executor("local")
    if runner.distributed:
        items = [(name, path, _shared_cache(cfg, out_dir)) for name, path, cfg in items]
    with locked(out_dir):
        clean_leftovers(out_dir)
        prints = {name: fingerprint(cfg, Path(path)) for name, path, cfg in items}
        done = {name for name, _, _ in items if is_done(out_dir / name, prints[name], force=force)}
        first_config = next((fingerprint_config(p) for p in prints.values()), {})
        write_json(
            out_dir / "run.json",
            {
                **(meta or {}),
                "version": __version__,
                "config": first_config,
                "config_hashes": {name: config_hash(p) for name, p in prints.items()},
                "inputs": {name: p["inputs"] for name, p in prints.items()},
                "created_unix_s": time.time(),
            },
        )
        jobs = [
            (
                name,
                RecordingJob(
                    path,
                    dataclasses.replace(config, recording=name),
                    out_dir / name,
                    realtime=realtime,
                    progress=progress and not runner.distributed,
                    take_over=runner.distributed,
                ),
            )
            for name, path, config in items
            if name not in done
        ]
        finished: dict[str, RunResult] = {}
        failures: dict[str, str] = {}
        outcomes = runner.run(run_job, jobs, _resources(items))
        try:
            for outcome in outcomes:
                if outcome.config_error:
                    # a bad key or option fails every recording alike: stop at the first
                    raise ConfigError(outcome.error or "configuration error")
                if outcome.result is not None:
                    finished[outcome.key] = outcome.result
                    continue
                failures[outcome.key] = outcome.error or "failed"
                if on_error:
                    on_error(outcome.key, failures[outcome.key])
        finally:
            close = getattr(outcomes, "close", None)
            if close is not None:
                close()  # stopped early: the executor cancels what is still running
        results = [
            _load_result(out_dir / name) if name in done else finished[name]
            for name, _, _ in items
            if name in done or name in finished
        ]
        skipped = [name for name, _, _ in items if name in done]
        write_json(
            out_dir / "failures.json",
            [
                {"recording": name, "path": str(path), "error": failures[name]}
                for name, path, _ in items
                if name in failures
            ],
        )
        batch = MultiRunResult(results, failures, skipped)
        write_json(out_dir / "summary.json", batch.to_dict())
        return batch


def _shared_cache(config: EngineConfig, out_dir: Path) -> EngineConfig:
    """The config with a response cache every node can share (a folder of files)."""
    from readtheroom.stage2.cache import is_folder_cache

    if config.cache_mode == "off":
        return config
    if config.cache_path is None:
        return dataclasses.replace(config, cache_path=out_dir / "responses")
    if not is_folder_cache(config.cache_path):
        raise ConfigError(
            f"--cache {config.cache_path}: a SQLite cache is not safe across machines; "
            "with --executor ray pass --cache DIR (a folder: one file per reply)"
        )
    return config


def _resources(items: list[tuple[str, Path, EngineConfig]]) -> TaskResources:
    """What one recording asks of a node: a core (perception, the detector and clip
    encoding run one frame at a time), and a GPU when its pose backend is set on one."""
    from readtheroom.executors import TaskResources

    on_gpu = any(
        str(cfg.pose_options.get("device", "cpu")).startswith(("cuda", "gpu"))
        for _, _, cfg in items
    )
    return TaskResources(num_cpus=1.0, num_gpus=1.0 if on_gpu else 0.0)


def fingerprint_config(print_: dict[str, Any]) -> dict[str, Any]:
    """The resolved config part of a fingerprint (the batch's run.json shows it once)."""
    return dict(print_.get("config", {}))


#: The name ``MultiRunResult`` had before (kept for one release).
BatchResult = MultiRunResult


def _load_result(sub: Path) -> RunResult:
    import json

    d = json.loads((sub / "summary.json").read_text())
    fields = {f.name for f in dataclasses.fields(RunResult)}
    d = {k: v for k, v in d.items() if k in fields}
    d["out_dir"] = Path(d["out_dir"])
    return RunResult(**d)
