"""The real-footage evaluation's scoring, on synthetic keypoints (no pose estimation):
labels, the person -> track mapping, hits and false alarms, the CLI's bad-input paths."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pytest

import stage1_synth
from readtheroom.cli.main import main
from readtheroom.errors import EvaluationError
from readtheroom.evaluation.realdata import (
    ClipLabel,
    RealdataResult,
    person_tracks,
    read_labels,
    score_clip,
    write_realdata,
)
from readtheroom.records import KP
from readtheroom.stage1 import GateConfig, load_detector


def person(t: np.ndarray, yaw: np.ndarray, cx: float) -> tuple[np.ndarray, ...]:
    """stage1_synth's person with both ears kept in view (mediapipe places a hidden ear
    with full confidence), 0.2 px jitter, no depth (a video)."""
    rng = np.random.default_rng(int(cx))
    xy, conf, _ = stage1_synth.person_frames(
        t, lambda _t: yaw, lambda t: np.full_like(t, np.nan), cx, 0.0, rng
    )
    for name, side in (("left_ear", 1.0), ("right_ear", -1.0)):
        xy[:, KP[name], 0] = cx + 20.0 * np.sin(side * np.pi / 2 + yaw)
        xy[:, KP[name], 1] = 148.0
        conf[:, KP[name]] = 0.9
    xy += rng.normal(0, 0.2, xy.shape)
    return t, xy, conf, np.full(len(t), np.nan)


def two_people() -> pd.DataFrame:
    """Left (x 200): turns 40 deg toward the camera at 3 s. Right (x 480): turns away."""
    t = np.arange(0, 7.0, 1 / 25)
    toward = 0.7 + stage1_synth.turn(3.0, 0.4, -0.7)(t)
    away = stage1_synth.turn(3.0, 0.4, 0.7)(t)
    df = stage1_synth.table({1: person(t, toward, 200.0), 2: person(t, away, 480.0)})
    df.attrs.update(width_px=640, height_px=360)
    return df


LABELS = [
    ClipLabel("c.mp4", "left girl", 3.0, 3.4, "turn_toward_camera"),
    ClipLabel("c.mp4", "right girl", 3.0, 3.4, "turn_away"),
]


def test_geometric_hits_the_turn_toward_and_not_the_turn_away(tmp_path: Path) -> None:
    df = two_people()
    res = score_clip(
        df,
        LABELS,
        load_detector("geometric"),
        GateConfig(),
        clip="c.mp4",
        size="native",
        detector_name="geometric",
    )
    assert dict(res.people) == {"left girl": (1,), "right girl": (2,)}
    assert (res.turns, res.hits, res.false_alarms, res.other_events) == (1, 1, 0, 0)
    (hit,) = res.events
    assert hit.person == "left girl" and hit.outcome == "hit"
    assert 3.0 - 0.5 <= hit.event.t_trigger_s <= 3.4 + 2.0 + 0.5
    written = write_realdata(RealdataResult((res,)), LABELS, tmp_path)
    assert all(p.is_file() for p in written) and len(written) == 4


def test_an_event_outside_every_hit_window_is_a_false_alarm() -> None:
    df = two_people()
    late = [ClipLabel("c.mp4", "left girl", 0.0, 0.4, "turn_toward_camera")]
    res = score_clip(
        df,
        late,
        load_detector("geometric"),
        GateConfig(),
        clip="c.mp4",
        size="native",
        detector_name="geometric",
    )
    assert (res.hits, res.false_alarms) == (0, 1) and not res.ok
    assert res.missed == tuple(late)


def test_person_tracks_rules() -> None:
    df = two_people()
    assert person_tracks(df, "both", 640) == [1, 2]
    assert person_tracks(df, "left girl", 640) == [1]
    assert person_tracks(df, "Right man", 640) == [2]
    # one named person: the main track and its re-identified fragments, not a companion
    frag = df[df["track_id"] == 1].copy()
    frag = frag[frag["t_s"] < 2.0]
    main_ = df[(df["track_id"] == 1) & (df["t_s"] >= 2.0)].assign(track_id=5)
    other = df[(df["track_id"] == 2) & (df["t_s"].between(3.0, 4.0))]  # a companion's hand
    one = pd.concat([frag, main_, other])
    assert person_tracks(one, "woman", 640) == [1, 5]


def test_labels_errors(tmp_path: Path) -> None:
    bad = tmp_path / "labels.csv"
    bad.write_text("clip,person,t_start_s\nx.mp4,man,0\n")
    with pytest.raises(EvaluationError, match=r"labels\.csv: missing column\(s\) t_end_s, event"):
        read_labels(bad)
    bad.write_text("clip,person,t_start_s,t_end_s,event\nx.mp4,man,2,1,turn_away\n")
    with pytest.raises(EvaluationError, match=r"line 2: t_end_s \(1.0\) is before"):
        read_labels(bad)


def test_cli_bad_input_is_one_line(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    (tmp_path / "labels.csv").write_text(
        "clip,person,t_start_s,t_end_s,event\nmissing.mp4,man,0,1,turn_away\n"
    )
    code = main(
        ["eval", "realdata", str(tmp_path), "--detector", "geometric", "--out", str(tmp_path / "o")]
    )
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and "missing.mp4: labelled clip not found" in err[0]
    code = main(
        [
            "eval",
            "realdata",
            str(tmp_path),
            "--detector",
            "geometric",
            "--out",
            "o",
            "--sizes",
            "big",
        ]
    )
    assert code == 2 and "use 'native' or WIDTHxHEIGHT" in capsys.readouterr().err
    code = main(["eval", "realdata", str(tmp_path), "--out", "o", "--head-pose", "nope"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and "nope" in err[0] and "facemesh" in err[0], err


def test_keypoint_cache_names_carry_the_backend_revision(tmp_path: Path) -> None:
    """Keypoints cached before a backend fix are not reused after it."""
    from readtheroom.evaluation.realdata_keypoints import cache_path
    from readtheroom.perception.mediapipe_backend import MediaPipeBackend

    clip = tmp_path / "clip.mp4"
    clip.write_bytes(b"x" * 10)
    name = cache_path(clip, "native", "mediapipe", tmp_path).name
    assert name.startswith(f"clip.native.mediapipe-r{MediaPipeBackend.revision}.10-")
    assert MediaPipeBackend.revision >= 2  # 2: one follower per head
    # a backend without a revision counts as revision 1
    assert ".precomputed-r1." in cache_path(clip, "640x360", "precomputed", tmp_path).name


def test_keypoint_cache_names_follow_the_clip_content_not_its_mtime(tmp_path: Path) -> None:
    """A clip copied into place again (new mtime, same bytes) keeps its cache; one byte
    changed (same size) misses it."""
    import os

    from readtheroom.evaluation.realdata_keypoints import cache_path

    clip = tmp_path / "clip.mp4"
    clip.write_bytes(b"abcdefgh")
    before = cache_path(clip, "native", "mediapipe", tmp_path)
    st = clip.stat()
    os.utime(clip, ns=(st.st_atime_ns + 10**10, st.st_mtime_ns + 10**10))
    assert cache_path(clip, "native", "mediapipe", tmp_path) == before
    clip.write_bytes(b"abcdefgX")
    assert cache_path(clip, "native", "mediapipe", tmp_path) != before


def _small_video(path: Path, size: tuple[int, int] = (128, 72), frames: int = 3) -> Path:
    import av

    with av.open(str(path), "w") as out:
        stream = out.add_stream("libx264", rate=10)
        stream.width, stream.height, stream.pix_fmt = size[0], size[1], "yuv420p"
        for i in range(frames):
            img = np.full((size[1], size[0], 3), 40 * i, np.uint8)
            out.mux(stream.encode(av.VideoFrame.from_ndarray(img, format="rgb24")))
        out.mux(stream.encode())
    return path


def test_pose_width_reaches_pose_and_names_the_cache_file(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """`eval realdata --pose-width` runs pose as `run` does; a width the frames do not
    exceed is their own size (and its cache file)."""
    import readtheroom.perception
    from readtheroom.evaluation.realdata_keypoints import clip_keypoints
    from readtheroom.formats.keypoints import empty_table

    seen: list[tuple[int, int | None]] = []

    def spy(source: Any, backend: str, *, width_px: int | None = None) -> pd.DataFrame:
        seen.append((source.width_px, width_px))
        return empty_table()

    monkeypatch.setattr(readtheroom.perception, "extract_keypoints", spy)
    video = _small_video(tmp_path / "clip.mp4")
    cache = tmp_path / "cache"
    clip_keypoints(video, "native", cache, "mediapipe", pose_width_px=64)
    clip_keypoints(video, "native", cache, "mediapipe", pose_width_px=128)  # not narrower
    clip_keypoints(video, "64x36", cache, "mediapipe", pose_width_px=64)  # already 64 wide
    clip_keypoints(video, "native", cache, "mediapipe", pose_width_px=64)  # cached now
    assert seen == [(128, 64), (128, None), (64, None)]
    names = sorted(p.name.split(".mediapipe-")[0] for p in cache.iterdir())
    assert names == ["clip.64x36", "clip.native", "clip.native.pose64"]


def test_cli_pose_width_is_checked(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    (tmp_path / "labels.csv").write_text("clip,person,t_start_s,t_end_s,event\n")
    argv = ["eval", "realdata", str(tmp_path), "--out", str(tmp_path / "o"), "--pose-width", "8"]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--pose-width 8: use at least 16 px" in err[0]
