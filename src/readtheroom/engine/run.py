"""``readtheroom run``: the engine over recorded bags or videos, writing a run directory.

RUN_DIR/events.jsonl, calls.jsonl, decisions.jsonl, clips/, summary.json (the CLI adds
report.html: presentation is not the engine's business).
A dataset folder (with dataset.json) or a folder of recordings runs one recording after
the other into RUN_DIR/<name>/; a failed recording is reported and skipped; a finished
one (its summary.json exists) is not run again, so an interrupted batch resumes.
"""

from __future__ import annotations

import dataclasses
import logging
import statistics
import time
from collections import Counter
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from readtheroom.atomic import write_json, write_jsonl
from readtheroom.engine.config import EngineConfig
from readtheroom.engine.engine import CallRecord, Engine
from readtheroom.errors import ReadTheRoomError
from readtheroom.records import Decision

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
) -> RunResult:
    """Run the streaming engine over one recording and write its run directory."""
    from readtheroom.recordings import open_recording

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    name = config.recording or Path(recording).name
    cfg = dataclasses.replace(
        config,
        recording=name,
        clip_dir=out / "clips",
        cache_path=config.cache_path if config.cache_path is not None else out / "cache.sqlite",
    )
    after_padding: list[float] = []
    with open_recording(recording) as rec:
        fps = rec.fps
        engine = (engine_factory or (lambda c, f: Engine(c, f)))(cfg, fps)
        engine.wait_for_answers = not realtime  # offline: decisions independent of speed
        frames = _progress(rec.frames(), rec.frame_count, progress, name)
        wall0 = time.perf_counter()
        n = 0
        last_t = 0.0
        for frame in frames:
            if realtime:
                _pace(wall0, frame.t_s)
            ready = engine.process_frame(frame)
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
    _write_outputs(engine, result, out)
    return result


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
    )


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


def _write_outputs(engine: Engine, result: RunResult, out: Path) -> None:
    write_jsonl(out / "events.jsonl", (e.to_dict() for e in engine.events))
    write_jsonl(out / "calls.jsonl", (outcome_row(o, out) for o in engine.outcomes))
    write_jsonl(out / "decisions.jsonl", (d.to_dict() for d in engine.decisions))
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
            "duration_s": duration,
            "wall_s": wall,
            "speed_x_realtime": duration / wall if wall > 0 else None,
        }


def run_many(
    items: list[tuple[str, Path, EngineConfig]],
    out_dir: Path,
    *,
    realtime: bool = False,
    progress: bool = False,
    on_error: Callable[[str, str], None] | None = None,
    meta: dict[str, Any] | None = None,
) -> MultiRunResult:
    """Run several recordings into ``out_dir/<name>/``; a failure is reported and skipped.

    ``meta`` (the dataset folder, the strategy ...) is written to ``out_dir/run.json``
    so that evaluation can find the ground truth."""
    out_dir.mkdir(parents=True, exist_ok=True)
    write_json(out_dir / "run.json", meta or {})
    results: list[RunResult] = []
    failures: dict[str, str] = {}
    skipped: list[str] = []
    for name, path, config in items:
        sub = out_dir / name
        if (sub / "summary.json").is_file():
            skipped.append(name)
            results.append(_load_result(sub))
            continue
        try:
            results.append(
                run_recording(
                    path,
                    dataclasses.replace(config, recording=name),
                    sub,
                    realtime=realtime,
                    progress=progress,
                )
            )
        except ReadTheRoomError as err:
            failures[name] = str(err)
            if on_error:
                on_error(name, str(err))
    batch = MultiRunResult(results, failures, skipped)
    write_json(out_dir / "summary.json", batch.to_dict())
    return batch


#: The name ``MultiRunResult`` had before (kept for one release).
BatchResult = MultiRunResult


def _load_result(sub: Path) -> RunResult:
    import json

    d = json.loads((sub / "summary.json").read_text())
    fields = {f.name for f in dataclasses.fields(RunResult)}
    d = {k: v for k, v in d.items() if k in fields}
    d["out_dir"] = Path(d["out_dir"])
    return RunResult(**d)
