"""Pose a frame ahead of the loop on its own thread (engine.perceive_ahead): the same
outputs as pose on the loop's thread, errors raised at the caller, a clean stop."""

from __future__ import annotations

import dataclasses
import json
import threading
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from readtheroom.engine import EngineConfig
from readtheroom.engine.engine import Engine
from readtheroom.engine.perceive_ahead import perceived_ahead
from readtheroom.engine.run import run_recording
from readtheroom.errors import PerceptionError
from readtheroom.formats.keypoints import write_keypoints
from readtheroom.perception import create_backend
from readtheroom.records import Frame, FramePeople
from stage1_synth import scene
from videos import write_solid_video

FPS = 30
SECONDS = 8


class _Stateful:
    """Stored keypoints moved by how many frames came before (so a frame perceived out
    of turn, twice or not at all changes the outputs); fails at ``fail_at`` if set."""

    name = "stateful"

    def __init__(self, keypoints: Path, fail_at: int | None = None) -> None:
        self.inner = create_backend("precomputed", path=keypoints)
        self.fail_at = fail_at
        self.indices: list[int] = []
        self.threads: set[str] = set()

    def process(self, frame: Frame) -> FramePeople:
        if frame.index == self.fail_at:
            raise PerceptionError(f"frame {frame.index}: the model broke")
        self.threads.add(threading.current_thread().name)
        shift = 0.01 * len(self.indices)
        self.indices.append(frame.index)
        seen = self.inner.process(frame)
        people = tuple(
            dataclasses.replace(p, keypoints_xy_px=p.keypoints_xy_px + np.float32(shift))
            for p in seen.people
        )
        return dataclasses.replace(seen, people=people)

    def reset(self) -> None:
        self.indices.clear()

    def close(self) -> None:
        self.inner.close()


@pytest.fixture(scope="module")
def video(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    """A 30 fps video and keypoints for its frames (stage1_synth's scene: proxemic entries)."""
    root = tmp_path_factory.mktemp("ahead")
    path = root / "walk.mp4"
    write_solid_video(path, FPS * SECONDS, fps=FPS, size=(320, 180), level=lambda i: 40 + i % 50)
    df = scene(fps=FPS, duration_s=SECONDS)
    df["frame"] = np.round(df["t_s"] * FPS).astype(np.int64)
    kp = root / "walk.parquet"
    write_keypoints(kp, df, metadata={"fps": FPS, "width_px": 320, "height_px": 180})
    return path, kp


def _rows(path: Path) -> list[object]:
    """A jsonl file's rows without the wall-clock fields."""

    def strip(x: object) -> object:
        if isinstance(x, dict):
            return {k: strip(v) for k, v in x.items() if k not in {"latency_s", "timings_s"}}
        if isinstance(x, list):
            return [strip(v) for v in x]
        return x

    return [strip(json.loads(line)) for line in path.read_text().splitlines()]


def _run(video: tuple[Path, Path], out: Path, ahead: bool) -> _Stateful:
    path, kp = video
    pose = _Stateful(kp)
    config = EngineConfig(model_path=Path("geometric"))
    run_recording(
        path,
        config,
        out,
        engine_factory=lambda cfg, fps: Engine(cfg, fps, pose=pose),
        perceive_ahead=ahead,
    )
    return pose


def test_pose_ahead_gives_the_outputs_of_pose_in_the_loop(
    video: tuple[Path, Path], tmp_path: Path
) -> None:
    inline = _run(video, tmp_path / "inline", ahead=False)
    ahead = _run(video, tmp_path / "ahead", ahead=True)
    assert ahead.threads == {"readtheroom-perceive"} and inline.threads == {"MainThread"}
    assert ahead.indices == inline.indices == list(range(0, FPS * SECONDS, 2))
    events = _rows(tmp_path / "inline" / "events.jsonl")
    assert events and {e["kind"] for e in events} == {"proxemic"}  # type: ignore[index]
    for name in ("events.jsonl", "decisions.jsonl", "calls.jsonl"):
        assert _rows(tmp_path / "ahead" / name) == _rows(tmp_path / "inline" / name), name
    clips = sorted(p.name for p in (tmp_path / "inline" / "clips").glob("*.mp4"))
    assert clips
    for name in clips:
        a = (tmp_path / "ahead" / "clips" / name).read_bytes()
        assert a == (tmp_path / "inline" / "clips" / name).read_bytes()


def test_an_error_in_pose_reaches_the_run(video: tuple[Path, Path], tmp_path: Path) -> None:
    path, kp = video
    pose = _Stateful(kp, fail_at=40)
    with pytest.raises(PerceptionError, match="frame 40"):
        run_recording(
            path,
            EngineConfig(model_path=Path("geometric")),
            tmp_path / "run",
            engine_factory=lambda cfg, fps: Engine(cfg, fps, pose=pose),
        )
    assert pose.indices == list(range(0, 40, 2))  # and no frame after it


def _frames(n: int, closed: threading.Event | None = None) -> Iterator[Frame]:
    try:
        for i in range(n):
            yield Frame(index=i, t_s=i / 15, rgb=np.zeros((4, 4, 3), np.uint8))
    finally:
        if closed is not None:
            closed.set()


class _Counting:
    name = "counting"

    def __init__(self) -> None:
        self.seen: list[int] = []

    def process(self, frame: Frame) -> FramePeople:
        self.seen.append(frame.index)
        return FramePeople(frame_index=frame.index, t_s=frame.t_s, people=())

    def reset(self) -> None: ...

    def close(self) -> None: ...


def test_frames_come_in_order_with_their_people() -> None:
    pose = _Counting()
    got = list(perceived_ahead(pose, _frames(30)))
    assert [p.frame.index for p in got] == [p.people.frame_index for p in got] == list(range(30))
    assert all(p.perception_s >= 0 for p in got)


def test_leaving_early_stops_perceiving_before_the_frames_are_closed() -> None:
    pose = _Counting()
    closed = threading.Event()
    frames = _frames(10_000, closed)
    gen = perceived_ahead(pose, frames, depth=2)
    assert next(gen).frame.index == 0
    gen.close()  # returns once the perceiving thread has stopped
    assert len(pose.seen) <= 5 and not closed.is_set()
    frames.close()  # the caller's to close, now that nobody else iterates it
    assert closed.is_set()


def test_the_ring_frame_is_made_on_the_perceiving_thread_as_the_loop_would() -> None:
    from readtheroom.engine.engine import ring_frame
    from readtheroom.engine.ring import PackedFrame

    rng = np.random.default_rng(3)
    frames = [
        Frame(index=i, t_s=i / 15, rgb=rng.integers(0, 256, (720, 1280, 3), dtype=np.uint8))
        for i in range(4)
    ]
    threads: set[str] = set()

    def keep(frame: Frame) -> PackedFrame | Frame:
        threads.add(threading.current_thread().name)
        return ring_frame(frame)

    got = list(perceived_ahead(_Counting(), iter(frames), keep=keep))
    assert threads == {"readtheroom-perceive"}
    for p, frame in zip(got, frames, strict=True):
        want = ring_frame(frame)  # on this thread: the same pixels
        assert isinstance(p.kept, PackedFrame) and isinstance(want, PackedFrame)
        assert (p.kept.width_px, p.kept.height_px) == (960, 540)
        assert np.array_equal(p.kept.i420, want.i420) and p.kept.index == frame.index
    assert all(p.kept is None for p in perceived_ahead(_Counting(), _frames(3)))
