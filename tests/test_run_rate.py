"""`run` reads a recording at the detector's rate: every other frame of a 30 fps video."""

from __future__ import annotations

import json
from pathlib import Path

import av
import numpy as np
import pytest

from readtheroom.cli.main import main
from readtheroom.engine import EngineConfig
from readtheroom.engine.engine import Engine
from readtheroom.engine.run import run_recording
from readtheroom.formats.keypoints import write_keypoints
from readtheroom.recordings import open_recording
from stage1_synth import scene
from videos import write_solid_video

FPS = 30
SECONDS = 8


@pytest.fixture(scope="module")
def video(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    """A 30 fps 640x360 video and keypoints for each of its frames (stage1_synth's scene:
    a head turn and a proxemic entry)."""
    root = tmp_path_factory.mktemp("rate")
    path = root / "walk.mp4"
    write_solid_video(path, FPS * SECONDS, fps=FPS, size=(640, 360), level=lambda i: 40 + i % 50)
    df = scene(fps=FPS, duration_s=SECONDS)
    df["frame"] = np.round(df["t_s"] * FPS).astype(np.int64)  # the video's frame indices
    kp = root / "walk.parquet"
    write_keypoints(kp, df, metadata={"fps": FPS, "width_px": 640, "height_px": 360})
    return path, kp


def _config(kp: Path, **kw: object) -> EngineConfig:
    kw.setdefault("model_path", Path("geometric"))
    return EngineConfig(keypoints_path=kp, **kw)  # type: ignore[arg-type]


def _clip_frames(path: Path) -> tuple[int, float]:
    with av.open(str(path)) as c:
        stream = c.streams.video[0]
        return sum(1 for _ in c.decode(stream)), float(stream.average_rate or 0)


def _events(path: Path) -> list[dict[str, object]]:
    return [json.loads(line) for line in path.read_text().splitlines()]


def test_a_30_fps_video_runs_on_every_other_frame_and_its_clips_at_15(
    video: tuple[Path, Path], tmp_path: Path
) -> None:
    path, kp = video
    result = run_recording(path, _config(kp), tmp_path / "run")
    assert result.frames == FPS * SECONDS // 2
    clips = sorted((tmp_path / "run" / "clips").glob("*.mp4"))
    assert clips, "the scene's proxemic entry should make a clip"
    n, rate = _clip_frames(clips[0])
    assert rate == 15.0
    every = run_recording(path, _config(kp, pose_fps=0.0), tmp_path / "all")
    assert every.frames == FPS * SECONDS
    same = tmp_path / "all" / "clips" / clips[0].name
    n_all, rate_all = _clip_frames(same)
    assert rate_all == 30.0 and abs(n_all - 2 * n) <= 1  # the same span at twice the rate


def test_the_kept_frames_give_the_events_of_every_frame_at_the_grid(
    video: tuple[Path, Path], sim_model: Path, tmp_path: Path
) -> None:
    """Main's path: every frame into the engine at 30 fps, the gate sampling its 15 fps
    grid; this branch's: only those frames. Same events, same scores."""
    path, kp = video
    learned = {"model_path": sim_model}  # the geometric one reads the face mesh, absent here
    run_recording(path, _config(kp, **learned), tmp_path / "run")
    ran = _events(tmp_path / "run" / "events.jsonl")
    cfg = _config(kp, **learned, clip_dir=tmp_path / "clips", recording="walk")
    scores = {}
    for fps, every in ((float(FPS), 1), (FPS / 2, 2)):
        engine = Engine(cfg, fps)
        with open_recording(path) as rec:
            for frame in rec.frames(every=every):
                engine.process_frame(frame)
        engine.close()
        scores[every] = list(engine._scores)  # (t_s, {track: Stage I score}) per frame
        if every == 1:
            events = [json.loads(json.dumps(e.to_dict())) for e in engine.events]
    assert {e["kind"] for e in ran} == {"proxemic"}  # the scene's two entries within 1.2 m
    # every field: ids, times, scores, tracks, distances
    assert ran == events
    assert scores[2] == scores[1][::2] and any(v for _t, s in scores[2] for v in s.values())


def test_a_25_fps_video_keeps_every_frame(tmp_path: Path) -> None:
    path = tmp_path / "v.mp4"
    write_solid_video(path, 20, fps=25, size=(64, 48), level=lambda i: i * 10)
    with open_recording(path) as rec:
        assert [f.index for f in rec.frames(every=2)] == list(range(0, 20, 2))
    kp = tmp_path / "kp.parquet"
    write_keypoints(kp, scene(fps=25, duration_s=0.8).iloc[:0])
    assert run_recording(path, _config(kp), tmp_path / "run").frames == 20


def test_a_negative_pose_rate_is_one_line(
    video: tuple[Path, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path, _ = video
    argv = ["run", str(path), "--detector", "geometric", "--out", str(tmp_path / "r")]
    assert main([*argv, "--pose-fps", "-2", "--no-progress"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "--pose-fps -2" in err


def test_a_bag_read_at_every_other_frame_keeps_the_even_frames(sim_bags: Path) -> None:
    from readtheroom.formats import read_dataset

    ds = read_dataset(sim_bags)
    bag = ds.path(next(e for e in ds.episodes if "bag" in e.files), "bag")
    with open_recording(bag) as rec:
        every = list(rec.frames())
        halves = list(rec.frames(every=2))
    assert [f.index for f in halves] == [f.index for f in every][::2]
    assert all(np.array_equal(a.rgb, b.rgb) for a, b in zip(halves, every[::2], strict=True))
