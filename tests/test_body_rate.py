"""One body rate across the pipeline (``--body-fps``, perception.head_pose.body_rate):
the same flag and default in every command that runs pose, the ROS parameter, the run's
fingerprint, the rate stored with keypoints, and the warning when a detector was
trained at another rate; eval realdata at run's own pose rate."""

from __future__ import annotations

import argparse
from pathlib import Path
from types import SimpleNamespace

import pytest
from tests.videos import write_solid_video

from readtheroom.cli.main import build_parser, main
from readtheroom.engine.config import EngineConfig
from readtheroom.errors import ConfigError
from readtheroom.formats import read_keypoints, table_from_observations, write_keypoints
from readtheroom.formats.keypoints import read_keypoints_metadata
from readtheroom.perception.head_led import DEFAULT_BODY_FPS
from readtheroom.perception.head_pose import body_rate
from readtheroom.records import FramePeople
from readtheroom.stage1.detectors import body_rate_mismatch, mixed_body_rates

# every command that runs pose on pixels, as its words on the command line
COMMANDS = (("run",), ("keypoints",), ("detect",), ("eval", "realdata"), ("ros2", "run"))


def _body_flag(words: tuple[str, ...]) -> argparse.Action:
    parser: argparse.ArgumentParser = build_parser()
    for word in words:
        sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
        parser = sub.choices[word]
    return next(a for a in parser._actions if "--body-fps" in a.option_strings)


def test_the_default_is_the_measured_rate() -> None:
    # bench/RESULTS.md, "Issue 17, session 8": the lowest-CPU rate that kept 6/6 hits and
    # no new false alarm on the real clips at both sizes; reverting it fails here
    assert DEFAULT_BODY_FPS == 3.0
    assert EngineConfig(model_path=Path("geometric")).body_rate_fps == 3.0


@pytest.mark.parametrize("words", COMMANDS, ids=" ".join)
def test_every_command_that_runs_pose_has_the_same_body_flag(words: tuple[str, ...]) -> None:
    flag, run = _body_flag(words), _body_flag(("run",))
    assert flag.default is None and flag.type is float and flag.metavar == "HZ"
    assert flag.help == run.help
    assert "default: 3 Hz where the face mesh carries the body" in str(flag.help)
    assert "0: every pose frame" in str(flag.help)


def test_the_rate_resolves_by_the_head_pose_stream() -> None:
    assert body_rate("facemesh") == DEFAULT_BODY_FPS  # the face mesh carries the body
    assert body_rate(None) == 0.0  # nothing to carry it: every frame
    assert body_rate("facemesh", 0.0) == 0.0 and body_rate(None, 5) == 5.0  # given: kept
    with pytest.raises(ConfigError, match="use a rate in Hz"):
        body_rate("facemesh", -1.0)
    assert EngineConfig(model_path=Path("m")).body_rate_fps == DEFAULT_BODY_FPS
    assert EngineConfig(model_path=Path("m"), pose="rtmlib").body_rate_fps == 0.0
    replayed = EngineConfig(model_path=Path("m"), keypoints_path=Path("kp.parquet"))
    assert replayed.body_rate_fps == 0.0  # no pose runs


def test_runs_default_is_in_its_fingerprint_resolved(tmp_path: Path) -> None:
    from readtheroom.cli.run import config_from_args
    from readtheroom.engine.kept_keypoints import pose_made_by
    from readtheroom.engine.outdir import fingerprint

    def config(*extra: str) -> EngineConfig:
        args = build_parser("run", full=False).parse_args(
            ["run", "clip.mp4", "--out", str(tmp_path), *extra]
        )
        return config_from_args(args)

    default = fingerprint(config(), tmp_path / "clip.mp4")
    # the rate itself, not "the default": a run made before the default changed is then
    # neither resumed nor its kept keypoints replayed
    assert default["config"]["body_fps"] == (DEFAULT_BODY_FPS or None)
    assert pose_made_by(default)["body_fps"] == (DEFAULT_BODY_FPS or None)
    every = fingerprint(config("--body-fps", "0"), tmp_path / "clip.mp4")
    assert every["config"]["body_fps"] is None  # as runs before the default recorded it
    other = fingerprint(config("--body-fps", "7"), tmp_path / "clip.mp4")
    assert pose_made_by(other)["body_fps"] == 7.0
    assert pose_made_by(other) != pose_made_by(default)


def test_the_ros_parameter_means_the_same() -> None:
    from readtheroom.cli.ros2 import parameter_defaults
    from readtheroom.engine.ros2.engine_params import engine_config_from, engine_param_specs

    specs = {s.name: s for s in engine_param_specs()}
    assert specs["body_fps"].default == -1.0  # ROS has no None: -1 is the default
    values = {name: s.default for name, s in specs.items()}
    values["detector"] = "geometric"
    assert engine_config_from(values).body_rate_fps == DEFAULT_BODY_FPS
    assert engine_config_from({**values, "body_fps": 0.0}).body_rate_fps == 0.0
    args = build_parser("ros2", full=False).parse_args(["ros2", "run", "--body-fps", "5"])
    assert parameter_defaults(args)["body_fps"] == 5.0
    args = build_parser("ros2", full=False).parse_args(["ros2", "run"])
    assert parameter_defaults(args)["body_fps"] == -1.0


def test_keypoints_record_the_body_rate_they_were_made_with(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    video = write_solid_video(tmp_path / "grey.mp4", 4, fps=10, size=(64, 48), level=lambda i: 90)
    out = tmp_path / "kp.parquet"
    assert main(["keypoints", str(video), "--out", str(out), "--no-progress"]) == 0
    said = f"body at {DEFAULT_BODY_FPS:g} Hz" if DEFAULT_BODY_FPS else "body on every frame"
    assert said in capsys.readouterr().out
    assert read_keypoints_metadata(out)["body_fps"] == DEFAULT_BODY_FPS
    argv = ["keypoints", str(video), "--out", str(out), "--no-progress", "--body-fps", "0"]
    assert main(argv) == 0
    assert "body on every frame" in capsys.readouterr().out
    assert read_keypoints(out).attrs["body_fps"] == 0.0


def test_a_detector_trained_at_another_body_rate_is_named_once(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    every_frame = SimpleNamespace(metadata_={"body_fps": [0.0]})
    assert body_rate_mismatch(every_frame, 0.0) is None
    assert body_rate_mismatch(every_frame, None) is None  # keypoints that do not say
    assert body_rate_mismatch(SimpleNamespace(), 3.0) is None  # nor a file that does not
    line = body_rate_mismatch(every_frame, 3.0)
    assert line is not None and "on every frame" in line and "at 3 Hz" in line
    assert mixed_body_rates([0.0]) is None
    assert "on every frame and at 3 Hz" in str(mixed_body_rates([0.0, 3.0]))

    # detect on keypoints made at 3 Hz with a detector trained on every-frame bodies
    from readtheroom.stage1 import DETECTORS

    detector = DETECTORS.create("geometric")
    detector.metadata_ = {"body_fps": [0.0]}
    monkeypatch.setattr("readtheroom.stage1.load_detector", lambda spec: detector)
    video = write_solid_video(tmp_path / "grey.mp4", 4, fps=10, size=(64, 48), level=lambda i: 90)
    kp = tmp_path / "kp.parquet"
    frames = [FramePeople(i, i / 10, ()) for i in range(4)]
    write_keypoints(kp, table_from_observations(frames), {"fps": 10.0, "body_fps": 3.0})
    argv = ["detect", str(video), "--keypoints", str(kp), "--out", str(tmp_path / "e.jsonl")]
    assert main(argv) == 0
    warnings = [w for w in capsys.readouterr().err.splitlines() if "body" in w]
    assert warnings == [f"readtheroom detect: {line}"]


def test_a_datasets_kept_keypoints_at_another_body_rate_are_named(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from tests.own_footage import own_folder

    from readtheroom.formats.discover import init_dataset

    root = own_folder(tmp_path, ("day1/a.mp4",))
    init_dataset(root)
    flags = ["--pose", "precomputed", "--option", f"path={tmp_path / 'pose.parquet'}"]
    assert main(["keypoints", str(root), *flags, "--no-progress"]) == 0
    made = root / "day1" / "a.keypoints.parquet"
    write_keypoints(made, read_keypoints(made), {"body_fps": 0.0})  # as made before
    capsys.readouterr()
    assert main(["keypoints", str(root), *flags, "--no-progress", "--body-fps", "0"]) == 0
    assert "day1/a.keypoints.parquet: kept (--force recomputes)" in capsys.readouterr().out
    assert main(["keypoints", str(root), *flags, "--no-progress", "--body-fps", "3"]) == 0
    said = capsys.readouterr().out
    assert "kept, made with the body on every frame, not at 3 Hz (--force remakes it)" in said


def test_eval_realdata_can_read_a_clip_at_runs_pose_rate(tmp_path: Path) -> None:
    from readtheroom.evaluation.realdata_keypoints import cache_path, clip_keypoints

    video = write_solid_video(tmp_path / "grey.mp4", 8, fps=30, size=(64, 48), level=lambda i: 90)
    cache = tmp_path / "cache"
    every = clip_keypoints(video, cache_dir=cache, head_pose="facemesh", pose_fps=15)
    assert every.attrs["frames"] == 4  # every other frame of 30 fps, as run reads it
    assert cache_path(video, "native", "mediapipe", cache, every=2).is_file()
    assert clip_keypoints(video, cache_dir=cache, pose_fps=0).attrs["frames"] == 8


def test_run_names_a_detector_trained_at_another_body_rate(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from readtheroom.cli.run import warn_body_rate_mismatch

    detector = SimpleNamespace(metadata_={"body_fps": [0.0]})
    warn_body_rate_mismatch(detector, SimpleNamespace(keypoints_path=None, body_rate_fps=3.0))
    (line,) = capsys.readouterr().err.splitlines()
    assert line.startswith("readtheroom run: warning:") and "--body-fps 0" in line
    kp = tmp_path / "kp.parquet"  # --keypoints: the rate its file records, not the run's
    write_keypoints(kp, table_from_observations([FramePeople(0, 0.0, ())]), {"body_fps": 0.0})
    warn_body_rate_mismatch(detector, SimpleNamespace(keypoints_path=kp, body_rate_fps=3.0))
    assert capsys.readouterr().err == ""


def test_train_keeps_the_body_rates_of_its_keypoints_in_the_detector(
    sim_model: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    import shutil

    from readtheroom.formats import read_dataset
    from readtheroom.stage1 import load_detector

    # the simulated cafe sim_model was trained on (conftest), its keypoints stamped
    shutil.copytree(sim_model.parent / "kp", tmp_path / "kp")
    dataset = read_dataset(tmp_path / "kp")
    for i, episode in enumerate(dataset.episodes):  # as `keypoints` would have made them
        path = dataset.path(episode, "keypoints")
        write_keypoints(path, read_keypoints(path), {"body_fps": 3.0 if i % 2 else 0.0})
    model = tmp_path / "model.skops"
    argv = ["train", str(tmp_path / "kp"), "--grid", "tiny", "--folds", "3", "--out", str(model)]
    assert main(argv) == 0
    err = capsys.readouterr().err
    assert "readtheroom train: warning: the training keypoints were made with the body " in err
    detector = load_detector(str(model))
    assert detector.metadata_["body_fps"] == [0.0, 3.0]
    assert "body on every frame, body at 3 Hz" in detector.describe()
    assert body_rate_mismatch(detector, 3.0) is None and body_rate_mismatch(detector, 5.0)
