"""Issue 17, parts 2-4: config files, one event-id scheme, a run that keeps its keypoints,
pose at a working size, and the exit codes of runs whose VLM is not there or fails."""

from __future__ import annotations

import json
import socket
from pathlib import Path

import numpy as np
import pytest

from readtheroom.cli.config_file import apply_config_file, split_config_flag
from readtheroom.cli.main import _command_in, build_parser, main
from readtheroom.engine import EngineConfig
from readtheroom.engine.run import run_recording
from readtheroom.errors import ConfigError
from readtheroom.formats import read_dataset, read_keypoints
from readtheroom.recordings import recording_name
from readtheroom.records import Frame, FramePeople, PersonObservation


def _parse(argv: list[str]):
    rest, path = split_config_flag(argv)
    parser = build_parser(_command_in(rest), full=False)
    if path is not None:
        apply_config_file(parser, rest, path)
    return parser.parse_args(rest)


# -- the program ------------------------------------------------------------------------


def test_the_program_exits_with_mains_code_leaving_its_objects_to_the_os(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    import gc

    import readtheroom.cli.main as program

    monkeypatch.setattr(program, "main", lambda: 3)
    try:
        with pytest.raises(SystemExit) as exited:
            program.console()
        assert exited.value.code == 3
        assert gc.get_freeze_count() > 0  # the exit's collections skip them
    finally:
        gc.unfreeze()


# -- --config FILE --------------------------------------------------------------------


def test_a_toml_config_sets_flags_and_the_command_line_wins(tmp_path: Path) -> None:
    cfg = tmp_path / "run.toml"
    cfg.write_text(
        'detector = "geometric"\nout = "from-file"\nk = 3\nvlm_model = "m1"\n'
        'no-progress = true\nstrategy = "critique"\n'
    )
    args = _parse(["run", "rec.mp4", "--config", str(cfg), "--k", "4"])
    # --out is required: the file meets that
    assert args.detector == Path("geometric") and args.out == Path("from-file")
    assert args.k == 4  # the flag overrides the file
    assert args.vlm_model == "m1" and args.no_progress is True and args.strategy == "critique"
    assert args.pose_width == 640  # what the file does not name keeps its default


def test_a_yaml_config_works_for_a_sub_command(tmp_path: Path) -> None:
    cfg = tmp_path / "eval.yaml"
    cfg.write_text("detector: [geometric, a=m.skops]\nsizes: native\ntolerance-s: 1\n")
    args = _parse(["--config", str(cfg), "eval", "realdata", "clips", "--out", "o"])
    assert args.detector == ["geometric", "a=m.skops"] and args.sizes == ["native"]
    assert args.tolerance_s == 1.0
    # a repeated flag on the command line replaces the file's list, not adds to it
    args = _parse(
        ["eval", "realdata", "clips", "--out", "o", "--config", str(cfg), "--detector", "x"]
    )
    assert args.detector == ["x"]


@pytest.mark.parametrize(
    ("text", "needle"),
    [
        (
            "detector = 'geometric'\nthresold = 0.4\n",
            "'thresold' is not a flag of `readtheroom detect`",
        ),
        ("threshold = 'high'\n", "threshold = 'high': expected float"),
        ("no-progress = 'yes'\n", "expected true or false"),
        ("near-m = [1, 2]\n", "takes one value, not a list"),
        ("pose = 3 = 4\n", "not valid TOML"),
    ],
)
def test_a_bad_config_is_one_line_naming_the_key_and_the_file(
    text: str, needle: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    cfg = tmp_path / "detect.toml"
    cfg.write_text(text)
    assert main(["detect", "rec.mp4", "--out", "ev.jsonl", "--config", str(cfg)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    assert str(cfg) in err[0] and needle in err[0] and "Traceback" not in err[0]


def test_a_config_file_of_another_kind_or_missing_is_refused(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match=r"must end in \.toml, \.yaml or \.yml"):
        _parse(["detect", "r.mp4", "--config", str(tmp_path / "c.json")])
    with pytest.raises(ConfigError, match="cannot read the config file"):
        _parse(["detect", "r.mp4", "--config", str(tmp_path / "missing.toml")])
    with pytest.raises(ConfigError, match="needs a file"):
        split_config_flag(["detect", "--config"])


# -- one event-id scheme --------------------------------------------------------------


def test_every_command_names_a_recording_alike(tmp_path: Path) -> None:
    assert recording_name(tmp_path / "clip.mp4") == "clip"
    assert recording_name(tmp_path / "ep.mcap") == "ep"
    assert recording_name(tmp_path / "episode_003") == "episode_003"  # a bag folder


def _episode(root: Path) -> tuple[Path, Path]:
    ds = read_dataset(root)
    ep = next(e for e in ds.episodes if "bag" in e.files)
    return ds.path(ep, "bag"), ds.path(ep, "keypoints")


def _ids(path: Path) -> set[str]:
    return {json.loads(line)["event_id"] for line in path.read_text().splitlines()}


def test_detect_and_run_give_one_event_the_same_id(
    sim_bags: Path, sim_model: Path, tmp_path: Path
) -> None:
    bag, keypoints = _episode(sim_bags)
    common = ["--detector", str(sim_model), "--keypoints", str(keypoints), "--no-progress"]
    assert main(["detect", str(bag), *common, "--out", str(tmp_path / "ev.jsonl")]) == 0
    assert main(["run", str(bag), *common, "--out", str(tmp_path / "run")]) == 0
    detected = _ids(tmp_path / "ev.jsonl")
    ran = _ids(tmp_path / "run" / "events.jsonl")
    assert detected, "the episode should hold Stage I events"
    assert detected <= ran  # run adds its 2 s ticks; every detected event joins
    assert all(i.startswith(f"{recording_name(bag)}-p") for i in ran)


# -- run keeps its keypoints ------------------------------------------------------------


def test_a_rerun_with_another_detector_replays_the_kept_keypoints(
    sim_bags: Path, sim_model: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import readtheroom.engine.engine as engine_module

    bag, keypoints = _episode(sim_bags)
    built: list[str] = []
    build = engine_module._build_pose

    def counting(config: EngineConfig, fps: float):  # type: ignore[no-untyped-def]
        built.append(config.pose)
        return build(config, fps)

    monkeypatch.setattr(engine_module, "_build_pose", counting)
    # the precomputed backend stands in for a slow one: what matters is whether pose runs
    pose = {"pose": "precomputed", "pose_options": {"path": str(keypoints)}}
    out = tmp_path / "run"
    first = run_recording(bag, EngineConfig(model_path=sim_model, **pose), out)  # type: ignore[arg-type]
    assert built == ["precomputed"] and not first.pose_reused
    kept = read_keypoints(out / "keypoints.parquet")
    assert kept.attrs["made_by"]["pose"] == "precomputed"
    assert kept.attrs["made_by"]["recording"]["size_bytes"] > 0
    assert len(kept) == len(read_keypoints(keypoints))

    again = run_recording(bag, EngineConfig(model_path=Path("geometric"), **pose), out)  # type: ignore[arg-type]
    assert built == ["precomputed"]  # pose did not run again
    assert again.pose_reused and again.frames == first.frames

    # another pose setting is another set of keypoints: pose runs again
    other = EngineConfig(model_path=Path("geometric"), pose_width_px=320, **pose)  # type: ignore[arg-type]
    assert not run_recording(bag, other, out).pose_reused
    assert built == ["precomputed", "precomputed"]


def test_a_run_closes_the_pose_backend_it_made_after_its_last_frame(
    sim_bags: Path, sim_model: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Its graphs stop with the run, not at the interpreter's exit; the kept keypoints'
    replay too."""
    from readtheroom.perception.precomputed import PrecomputedBackend

    bag, keypoints = _episode(sim_bags)
    calls: list[str] = []
    process, close = PrecomputedBackend.process, PrecomputedBackend.close

    def processing(self: PrecomputedBackend, frame: Frame) -> FramePeople:
        calls.append("process")
        return process(self, frame)

    def closing(self: PrecomputedBackend) -> None:
        calls.append("close")
        close(self)

    monkeypatch.setattr(PrecomputedBackend, "process", processing)
    monkeypatch.setattr(PrecomputedBackend, "close", closing)
    pose = {"pose": "precomputed", "pose_options": {"path": str(keypoints)}}
    out = tmp_path / "run"
    run_recording(bag, EngineConfig(model_path=sim_model, **pose), out)  # type: ignore[arg-type]
    assert "process" in calls and calls[-1] == "close" and calls.count("close") == 1
    calls.clear()
    again = run_recording(bag, EngineConfig(model_path=Path("geometric"), **pose), out)  # type: ignore[arg-type]
    assert again.pose_reused and calls[-1] == "close" and calls.count("close") == 1


def test_the_start_up_line_says_the_kept_keypoints_are_reused(
    sim_bags: Path,
    sim_model: Path,
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
) -> None:
    """A rerun with another detector replays what the first run's pose found: its one
    start-up line names that file, not the pose backend that will not run."""
    import readtheroom.engine.engine as engine_module
    from readtheroom.perception import create_backend

    bag, keypoints = _episode(sim_bags)
    # the precomputed backend stands in for mediapipe (the default --pose): the run keeps
    # what it gives as the keypoints mediapipe made
    monkeypatch.setattr(
        engine_module,
        "_build_pose",
        lambda config, fps: create_backend("precomputed", path=keypoints),
    )
    out = tmp_path / "run"
    argv = ["run", str(bag), "--out", str(out), "--no-progress"]

    def start_up_line(*flags: str) -> str:
        assert main([*argv, *flags]) == 0
        lines = [line for line in capsys.readouterr().err.splitlines() if "; detector " in line]
        assert len(lines) == 1, lines
        return lines[0]

    first = start_up_line("--detector", str(sim_model))
    assert "; pose mediapipe, body at 3 Hz;" in first and "reused" not in first
    # another detector (--force: the outputs go, the kept keypoints stay), the same pose
    again = start_up_line("--detector", "geometric", "--force")
    assert f"; keypoints reused from {out / 'keypoints.parquet'};" in again
    assert "pose mediapipe" not in again


def test_a_resumed_run_does_not_open_the_recording_for_its_start_up_line(
    sim_bags: Path, sim_model: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import readtheroom.cli.startup as startup

    bag, keypoints = _episode(sim_bags)
    lines: list[Path] = []
    real = startup.startup_line

    def counting(command: str, recording: Path, **kw):  # type: ignore[no-untyped-def]
        lines.append(recording)
        return real(command, recording, **kw)

    monkeypatch.setattr(startup, "startup_line", counting)
    argv = ["run", str(bag), "--detector", str(sim_model), "--keypoints", str(keypoints)]
    argv += ["--out", str(tmp_path / "run"), "--no-progress"]
    assert main(argv) == 0 and len(lines) == 1
    assert main(argv) == 0 and len(lines) == 1  # resumed: nothing opened for the line


def test_a_run_opens_its_recording_once_its_start_up_line_included(
    sim_bags: Path,
    sim_model: Path,
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
) -> None:
    import readtheroom.recordings as recordings

    bag, keypoints = _episode(sim_bags)
    opened: list[Path] = []
    real = recordings.open_recording

    def counting(path: Path, *args, **kw):  # type: ignore[no-untyped-def]
        opened.append(Path(path))
        return real(path, *args, **kw)

    monkeypatch.setattr(recordings, "open_recording", counting)
    argv = ["run", str(bag), "--detector", str(sim_model), "--keypoints", str(keypoints)]
    assert main([*argv, "--out", str(tmp_path / "run"), "--no-progress"]) == 0
    assert opened == [bag]
    line = next(x for x in capsys.readouterr().err.splitlines() if "; detector " in x)
    assert f"readtheroom run: {bag.name}: streams rgb " in line


# -- exit codes -----------------------------------------------------------------------


def _closed_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def test_run_against_an_unreachable_vlm_exits_2_before_perception(
    sim_bags: Path,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    monkeypatch.setenv("OPENAI_API_KEY", "sk-test-console")
    monkeypatch.delenv("OPENAI_BASE_URL", raising=False)
    bag, _ = _episode(sim_bags)
    url = f"http://127.0.0.1:{_closed_port()}/v1"
    argv = ["run", str(bag), "--detector", "geometric", "--vlm", "openai", "--base-url", url]
    assert main([*argv, "--retries", "0", "--out", str(tmp_path / "run")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "cannot reach the server" in err[0]
    assert not (tmp_path / "run" / "events.jsonl").exists()


def test_a_run_whose_every_vlm_call_failed_exits_non_zero(
    sim_bags: Path,
    sim_model: Path,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    from readtheroom.stage2.testing.loopback import FakeVLMServer, Fault

    monkeypatch.setenv("OPENAI_API_KEY", "sk-test-console")
    monkeypatch.delenv("OPENAI_BASE_URL", raising=False)
    bag, keypoints = _episode(sim_bags)
    with FakeVLMServer() as server:
        server.fail_next(Fault(), *[Fault(status=503)] * 400)  # the pre-flight passes
        code = main(
            ["run", str(bag), "--detector", str(sim_model), "--keypoints", str(keypoints),
             "--vlm", "openai", "--base-url", server.openai_base_url, "--retries", "0",
             "--structured", "off", "--strategy", "single", "--k", "1",
             "--out", str(tmp_path / "run"), "--no-progress"]
        )  # fmt: skip
    assert code == 1
    calls = [json.loads(x) for x in (tmp_path / "run" / "calls.jsonl").read_text().splitlines()]
    assert calls and all(c["action"] == "probe" for c in calls)
    assert "every one of the" in capsys.readouterr().err


# -- pose at a working size -------------------------------------------------------------


class _SizeSpy:
    """A pose backend that reports one person at fixed working-image pixels."""

    name = "spy"

    def __init__(self) -> None:
        self.sizes: list[tuple[int, int]] = []

    def process(self, frame: Frame) -> FramePeople:
        self.sizes.append((frame.width_px, frame.height_px))
        xy = np.full((17, 2), [100.0, 50.0], dtype=np.float32)
        person = PersonObservation(1, (10.0, 20.0, 110.0, 220.0), xy, np.ones(17, np.float32))
        return FramePeople(frame.index, frame.t_s, (person,))

    def reset(self) -> None: ...

    def close(self) -> None: ...


def test_pose_runs_at_the_working_width_and_answers_in_frame_pixels(tmp_path: Path) -> None:
    from readtheroom.formats import write_keypoints
    from readtheroom.formats.keypoints import empty_table
    from readtheroom.perception import at_working_size, create_backend

    spy = _SizeSpy()
    pose = at_working_size(spy, 640)
    big = Frame(0, 0.0, np.zeros((720, 1280, 3), np.uint8))
    (person,) = pose.process(big).people
    assert spy.sizes == [(640, 360)]
    assert person.bbox_xyxy_px == (20.0, 40.0, 220.0, 440.0)
    assert np.allclose(person.keypoints_xy_px, [200.0, 100.0])
    (same,) = pose.process(Frame(1, 0.1, np.zeros((360, 480, 3), np.uint8))).people
    assert spy.sizes[-1] == (480, 360) and same.bbox_xyxy_px == (10.0, 20.0, 110.0, 220.0)
    assert at_working_size(spy, None) is spy
    # a backend that reads no pixels (stored keypoints) keeps its coordinates
    write_keypoints(tmp_path / "kp.parquet", empty_table())
    stored = create_backend("precomputed", path=tmp_path / "kp.parquet")
    assert at_working_size(stored, 640) is stored


def test_the_ring_keeps_frames_at_the_clips_size_without_depth() -> None:
    from readtheroom.engine.engine import Engine
    from readtheroom.stage2.clips import CLIP_MAX_SIDE_PX

    spy = _SizeSpy()
    engine = Engine(EngineConfig(model_path=Path("geometric")), 30.0, pose=spy)
    try:
        depth = np.ones((720, 1280), np.float32)
        engine.process_frame(Frame(0, 0.0, np.zeros((720, 1280, 3), np.uint8), depth))
        (kept,) = list(engine.ring)
        assert (kept.width_px, kept.height_px) == (CLIP_MAX_SIDE_PX, 540) and kept.depth_m is None
        assert spy.sizes == [(1280, 720)]  # pose saw the frame itself (injected: no working size)
        assert engine.latest_people is not None
        assert engine.latest_people.people[0].bbox_xyxy_px == (10.0, 20.0, 110.0, 220.0)
    finally:
        engine.close()


def test_a_live_clip_scales_the_people_to_its_frames(tmp_path: Path) -> None:
    from readtheroom.engine.live_clip import LiveClip
    from readtheroom.stage2.testing.tracks import synthetic_event

    clip = LiveClip(tmp_path / "c.mp4", synthetic_event(), 0.0, 1.0, 10.0, threshold=0.5,
                    rows_scale=0.75)  # fmt: skip
    person = _SizeSpy().process(Frame(0, 0.0, np.zeros((4, 4, 3), np.uint8))).people[0]
    row = clip._row(person)
    assert (row["bbox_x1"], row["bbox_y2"], row["nose_x"], row["nose_y"]) == (
        7.5,
        165.0,
        75.0,
        37.5,
    )
    assert row["nose_conf"] == 1.0 and row["track_id"] == 1.0
    clip.finish()


def test_pose_runs_at_the_detectors_rate_and_holds_the_people_between() -> None:
    from readtheroom.perception import at_rate, frames_per_pose

    rates = (15.0, 25.0, 29.97, 30.0, 44.0, 60.0)
    assert [frames_per_pose(fps, 15.0) for fps in rates] == [1, 1, 2, 2, 2, 4]
    assert frames_per_pose(30.0, 0.0) == 1 and frames_per_pose(30.0, None) == 1
    spy = _SizeSpy()
    pose = at_rate(spy, 30.0, 15.0)
    out = [pose.process(Frame(i, i / 30, np.zeros((8, 8, 3), np.uint8))) for i in range(5)]
    assert len(spy.sizes) == 3  # frames 0, 2, 4
    assert [(fp.frame_index, fp.t_s) for fp in out] == [(i, i / 30) for i in range(5)]
    assert all(len(fp.people) == 1 for fp in out)
    assert at_rate(spy, 15.0, 15.0) is spy
