"""The head-pose stream wherever keypoints are made: ``readtheroom keypoints`` adds the
same stream as ``run`` and ``detect`` (perception.head_pose.default_estimator), the files
and a run's kept keypoints key on the estimator and its revision, and a trained detector
records whether its training keypoints had the stream (docs/stage1.md)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from types import SimpleNamespace

import cv2
import numpy as np
import pytest

from readtheroom.cli.main import main
from readtheroom.engine.kept_keypoints import keep_keypoints, pose_made_by, reusable_keypoints
from readtheroom.formats import read_keypoints, write_keypoints
from readtheroom.formats.keypoints import HEAD_POSE_COLUMNS, table_from_observations
from readtheroom.formats.manifest import Dataset, EpisodeEntry
from readtheroom.perception import head_pose as hp
from readtheroom.records import KP, FramePeople, HeadPose, PersonObservation
from readtheroom.registry import Plugin
from readtheroom.stage1 import load_detector
from readtheroom.stage1.detectors import head_pose_mismatch

FRAMES = 5
YAW = HEAD_POSE_COLUMNS[0]


class _Fixed:
    """A head-pose estimator that needs no model: yaw = the person's track id."""

    name = "fixed"
    revision = 1

    def estimate(self, rgb: np.ndarray, people: tuple[PersonObservation, ...]) -> list[HeadPose]:
        return [HeadPose(float(p.track_id), 0.0, 0.0) for p in people]

    def close(self) -> None: ...


@pytest.fixture
def fixed(monkeypatch: pytest.MonkeyPatch) -> type[_Fixed]:
    monkeypatch.setitem(
        hp.HEAD_POSE_ESTIMATORS._plugins, "fixed", Plugin("fixed", _Fixed, None, None, ())
    )
    return _Fixed


def _person(tid: int, x: float) -> PersonObservation:
    xy = np.full((17, 2), np.nan, dtype=np.float32)
    for name, dx in (("nose", 0), ("left_eye", 2), ("right_eye", -2), ("left_ear", 4)):
        xy[KP[name]] = (x + dx, 20.0)
    xy[KP["right_ear"]] = (x - 4, 20.0)
    conf = np.where(np.isnan(xy[:, 0]), 0.0, 1.0).astype(np.float32)
    return PersonObservation(tid, (x - 8, 10.0, x + 8, 46.0), xy, conf, 2.0)


def _video(path: Path) -> Path:
    out = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), 10.0, (64, 48))
    for i in range(FRAMES):
        out.write(np.full((48, 64, 3), 20 * i, dtype=np.uint8))
    out.release()
    return path


@pytest.fixture
def scene(tmp_path: Path) -> tuple[Path, Path]:
    """A tiny video and, for the precomputed backend, two people in each of its frames."""
    frames = [FramePeople(i, i / 10, (_person(1, 16), _person(2, 44))) for i in range(FRAMES)]
    kp = tmp_path / "kp.parquet"
    write_keypoints(kp, table_from_observations(frames), {"fps": 10.0})
    return _video(tmp_path / "clip.mp4"), kp


def _keypoints(video: Path, kp: Path, out: Path, *extra: str) -> int:
    argv = ["keypoints", str(video), "--pose", "precomputed", "--option", f"path={kp}"]
    return main([*argv, "--out", str(out), "--no-progress", *extra])


@dataclass(frozen=True)
class _KeypointsCommand:
    """``readtheroom keypoints`` with the scene's people (precomputed) on ``source``,
    the ``fixed`` estimator available; returns what it printed."""

    video: Path
    kp: Path
    capsys: pytest.CaptureFixture[str]

    def __call__(self, source: Path, out: Path, *extra: str) -> str:
        assert _keypoints(source, self.kp, out, *extra) == 0
        return self.capsys.readouterr().out


@pytest.fixture
def keypoints(
    scene: tuple[Path, Path], fixed: type[_Fixed], capsys: pytest.CaptureFixture[str]
) -> _KeypointsCommand:
    return _KeypointsCommand(*scene, capsys)


def test_keypoints_adds_the_backends_default_stream_and_the_flag_overrides_it(
    keypoints: _KeypointsCommand, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    out = tmp_path / "out.parquet"
    assert ", no head pose)" in keypoints(keypoints.video, out)  # precomputed: no default
    assert YAW not in read_keypoints(out).columns

    # the rule run and detect follow, given to precomputed here: keypoints follows it too
    monkeypatch.setitem(hp.DEFAULT_ESTIMATORS, "precomputed", "fixed")
    printed = keypoints(keypoints.video, out)
    df = read_keypoints(out)
    assert df[YAW].tolist() == df["track_id"].astype(float).tolist()
    assert df.attrs["head_pose"] == {"estimator": "fixed", "revision": 1}
    assert f"head pose fixed on {2 * FRAMES}/{2 * FRAMES} rows" in printed
    inner = SimpleNamespace(name="precomputed")
    assert isinstance(hp.with_default_head_pose(inner, "precomputed"), hp.WithHeadPose)

    keypoints(keypoints.video, out, "--head-pose", "none")
    df = read_keypoints(out)
    assert YAW not in df.columns and df.attrs["head_pose"] is None
    assert hp.default_estimator("mediapipe") == "facemesh"


def test_an_unknown_head_pose_estimator_is_refused_naming_the_choices(
    scene: tuple[Path, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    video, kp = scene
    with pytest.raises(SystemExit) as stop:
        _keypoints(video, kp, tmp_path / "o.parquet", "--head-pose", "nope")
    assert stop.value.code == 2
    err = capsys.readouterr().err
    assert "--head-pose" in err and "facemesh" in err and "none" in err


def test_many_recordings_are_made_again_when_the_stream_or_its_revision_changes(
    keypoints: _KeypointsCommand, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    folder = tmp_path / "recs"
    folder.mkdir()
    for name in ("a", "b"):
        (folder / f"{name}.mp4").symlink_to(keypoints.video)
    out = tmp_path / "many"

    def many(*extra: str) -> str:
        return keypoints(folder, out, *extra)

    assert "(2 done, 0 resumed, 0 failed)" in many("--head-pose", "fixed")
    for name in ("a", "b"):
        df = read_keypoints(out / f"{name}.parquet")
        assert df[YAW].notna().all() and df.attrs["head_pose"]["estimator"] == "fixed"
    assert "(0 done, 2 resumed, 0 failed)" in many("--head-pose", "fixed")
    monkeypatch.setattr(_Fixed, "revision", 2)  # the estimator was fixed: poses change
    assert "(2 done, 0 resumed, 0 failed)" in many("--head-pose", "fixed")
    assert "(2 done, 0 resumed, 0 failed)" in many("--head-pose", "none")
    assert YAW not in read_keypoints(out / "a.parquet").columns


def test_a_datasets_keypoints_carry_the_stream(
    scene: tuple[Path, Path],
    fixed: type[_Fixed],
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
) -> None:
    video, kp = scene
    root = tmp_path / "ds"
    root.mkdir()
    (root / "e1.mp4").symlink_to(video)
    episode = EpisodeEntry("e1", 1, "train", FRAMES / 10, {"bag": "e1.mp4"})
    Dataset(root, (episode,)).write()
    argv = ["keypoints", str(root), "--pose", "precomputed", "--option", f"path={kp}"]
    assert main([*argv, "--head-pose", "fixed", "--no-progress"]) == 0
    (made,) = root.glob("*.parquet")
    df = read_keypoints(made)
    assert df[YAW].notna().all() and df.attrs["head_pose"] == {"estimator": "fixed", "revision": 1}
    assert "e1: " in capsys.readouterr().out


def test_a_runs_kept_keypoints_are_reused_only_with_the_same_estimator_revision(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    print_ = {"config": {"pose": "mediapipe", "trigger": {"fps": 15.0}}, "inputs": {}}
    made_by = pose_made_by(print_)
    revision = hp.FaceMeshHeadPose.revision
    assert made_by["head_pose"] == {"estimator": "facemesh", "revision": revision}
    assert pose_made_by({"config": {"pose": "yolo"}})["head_pose"] is None
    kept = keep_keypoints(tmp_path, [], made_by, fps=15.0, width_px=64, height_px=48)
    assert reusable_keypoints(tmp_path, pose_made_by(print_)) == kept
    monkeypatch.setattr(hp.FaceMeshHeadPose, "revision", revision + 1)
    assert reusable_keypoints(tmp_path, pose_made_by(print_)) is None


# -- a trained detector knows whether its keypoints had the stream -----------------------


@pytest.fixture(scope="module")
def posed_model(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, float]:
    """A detector trained on a tiny simulated dataset whose train-day keypoints carry a
    head pose on every other row, and that share as counted from the files."""
    from readtheroom.sim import simulate
    from readtheroom.stage1 import train_detector

    root = tmp_path_factory.mktemp("posed")
    ds = simulate(root / "ds", days=2, episodes=4, seed=3, keypoints_only=True)
    posed = total = 0
    for e in ds.split("train"):
        path = ds.path(e, "keypoints")
        df = read_keypoints(path)
        yaw = np.where(np.arange(len(df)) % 2 == 0, 10.0, np.nan)
        df = df.assign(**{c: yaw if c == YAW else 0.0 for c in HEAD_POSE_COLUMNS})
        write_keypoints(path, df)
        posed += int(np.count_nonzero(~np.isnan(yaw)))
        total += len(df)
    model = root / "model.skops"
    train_detector(ds, grid="tiny", folds=2).detector.save(model)
    return model, posed / total


def test_a_detector_file_records_the_head_pose_share_of_its_training_rows(
    posed_model: tuple[Path, float], sim_model: Path
) -> None:
    model, share = posed_model
    det = load_detector(str(model))
    assert 0.4 < share < 0.6 and det.metadata_["head_pose_fraction"] == pytest.approx(share)  # type: ignore[attr-defined]
    assert f"head pose on {share:.0%} of its keypoint rows" in det.describe()
    assert head_pose_mismatch(det, True) is None
    assert "have none" in str(head_pose_mismatch(det, False))
    plain = load_detector(str(sim_model))  # the simulator's keypoints: ear yaw only
    assert "head pose on 0% of its keypoint rows" in plain.describe()
    assert "without the head-pose stream" in str(head_pose_mismatch(plain, True))
    assert head_pose_mismatch(plain, False) is None
    assert head_pose_mismatch(load_detector("geometric"), True) is None  # training-free


def test_detect_warns_once_when_the_keypoints_differ_from_the_training_ones(
    scene: tuple[Path, Path],
    sim_model: Path,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
) -> None:
    video, kp = scene
    df = read_keypoints(kp)
    posed = tmp_path / "posed.parquet"
    write_keypoints(posed, df.assign(**dict.fromkeys(HEAD_POSE_COLUMNS, 5.0)), {"fps": 10.0})
    argv = ["detect", str(video), "--detector", str(sim_model), "--out", str(tmp_path / "e")]
    assert main([*argv, "--keypoints", str(posed)]) == 0
    warned = [ln for ln in capsys.readouterr().err.splitlines() if "warning:" in ln]
    assert len(warned) == 1 and "without the head-pose stream" in warned[0]
    assert main([*argv, "--keypoints", str(kp)]) == 0
    assert "warning:" not in capsys.readouterr().err


def test_run_warns_when_mediapipe_adds_the_stream_to_an_ear_yaw_detector(
    sim_model: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from readtheroom.cli.run import warn_head_pose_mismatch

    plain = load_detector(str(sim_model))
    warn_head_pose_mismatch(plain, SimpleNamespace(keypoints_path=None, pose_backend="mediapipe"))
    (line,) = capsys.readouterr().err.splitlines()
    assert line.startswith("readtheroom run: warning:") and "without the head-pose" in line
    warn_head_pose_mismatch(plain, SimpleNamespace(keypoints_path=None, pose_backend="yolo"))
    assert capsys.readouterr().err == ""
