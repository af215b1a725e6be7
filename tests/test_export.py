"""`readtheroom export`: a real run over a simulated bag, exported to MCAP and Rerun and
read back with other readers (rosbags, the mcap library, the Rerun SDK)."""

from __future__ import annotations

import json
import shutil
from collections import Counter
from pathlib import Path

import numpy as np
import pyarrow as pa
import pytest
from rosbags.highlevel import AnyReader

from readtheroom.atomic import read_jsonl
from readtheroom.cli.main import main
from readtheroom.engine import EngineConfig
from readtheroom.engine.run import run_many
from readtheroom.export import export_run
from readtheroom.export.mcap import (
    ANNOTATIONS_TOPIC,
    IMAGE_TOPIC,
    LOG_TOPIC,
    distance_topic,
    gaze_topic,
    stamp_ns,
)
from readtheroom.export.scene import COCO17_SKELETON, visible_keypoints
from readtheroom.formats import read_dataset, read_keypoints
from readtheroom.recordings import open_recording


@pytest.fixture(scope="module")
def run_dir(sim_bags: Path, sim_model: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The engine over the simulated test episode with the most people, as `run` writes
    it for a dataset (run.json names the dataset)."""
    ds = read_dataset(sim_bags)
    ep = max((e for e in ds.episodes if "bag" in e.files), key=lambda e: len(e.people))
    cfg = EngineConfig(
        model_path=sim_model,
        keypoints_path=ds.path(ep, "keypoints"),
        vlm="heuristic",
        strategy="consistency",
    )
    out = tmp_path_factory.mktemp("export") / "run"
    run_many([(ep.episode_id, ds.path(ep, "bag"), cfg)], out, meta={"dataset": str(sim_bags)})
    return out


def _episode(run_dir: Path) -> str:
    return next(p.name for p in run_dir.iterdir() if (p / "events.jsonl").is_file())


def _keypoints(run_dir: Path, sim_bags: Path):
    ds = read_dataset(sim_bags)
    return read_keypoints(ds.path(ds.episode(_episode(run_dir)), "keypoints"))


def _messages(path: Path) -> dict[str, list[tuple[int, object]]]:
    out: dict[str, list[tuple[int, object]]] = {}
    with AnyReader([path]) as reader:
        for conn, t, raw in reader.messages():
            out.setdefault(conn.topic, []).append((t, reader.deserialize(raw, conn.msgtype)))
    return out


@pytest.fixture(scope="module")
def mcap_file(run_dir: Path, sim_model: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("mcap") / "episode.mcap"
    export_run(run_dir, "mcap", out, model=sim_model)
    return out


def test_mcap_topics_and_counts_read_back_by_rosbags(mcap_file, run_dir, sim_bags):
    kp = _keypoints(run_dir, sim_bags)
    ep = _episode(run_dir)
    msgs = _messages(mcap_file)
    people = sorted(int(t) for t in kp["track_id"].unique())
    expected = {IMAGE_TOPIC, ANNOTATIONS_TOPIC, LOG_TOPIC}
    expected |= {distance_topic(t) for t in people} | {gaze_topic(t) for t in people}
    assert set(msgs) == expected
    with open_recording(
        read_dataset(sim_bags).path(read_dataset(sim_bags).episode(ep), "bag")
    ) as rec:
        frames = sum(1 for _ in rec.frames())
    assert len(msgs[IMAGE_TOPIC]) == frames
    assert len(msgs[ANNOTATIONS_TOPIC]) == kp["frame"].nunique()
    for tid in people:
        rows = kp[kp["track_id"] == tid]
        assert len(msgs[distance_topic(tid)]) == int(np.isfinite(rows["distance_m"]).sum())
        # the gaze probability exists only where a full 2 s window could be scored
        assert 0 < len(msgs[gaze_topic(tid)]) < len(rows)
        assert all(0.0 <= m.data <= 1.0 for _, m in msgs[gaze_topic(tid)])
    events = read_jsonl(run_dir / ep / "events.jsonl")
    calls = read_jsonl(run_dir / ep / "calls.jsonl")
    decisions = read_jsonl(run_dir / ep / "decisions.jsonl")
    assert events, "the fixture episode should trigger Stage I"
    assert len(msgs[LOG_TOPIC]) == len(events) + len(calls) + len(decisions)
    # a trigger line at each event's trigger time
    triggers = {(t, m.msg.split(" ")[0]) for t, m in msgs[LOG_TOPIC] if m.name == "stage1"}
    assert triggers == {(stamp_ns(e["t_trigger_s"]), f"p{e['track_id']}") for e in events}


def test_mcap_read_back_by_the_mcap_library(mcap_file):
    reader_mod = pytest.importorskip("mcap.reader", reason="the mcap package is not installed")
    ros2 = pytest.importorskip("mcap_ros2.decoder", reason="mcap-ros2-support is not installed")
    theirs = Counter[str]()
    with mcap_file.open("rb") as fh:
        reader = reader_mod.make_reader(fh, decoder_factories=[ros2.DecoderFactory()])
        summary = reader.get_summary()
        for cid, channel in summary.channels.items():
            schema = summary.schemas[channel.schema_id]
            assert (schema.encoding, channel.message_encoding) == ("ros2msg", "cdr")
            theirs[channel.topic] = summary.statistics.channel_message_counts[cid]
        decoded = [m for _, _, _, m in reader.iter_decoded_messages(topics=[ANNOTATIONS_TOPIC])]
    ours = Counter({topic: len(v) for topic, v in _messages(mcap_file).items()})
    assert theirs == ours
    assert len(decoded) == ours[ANNOTATIONS_TOPIC]
    assert all(hasattr(a, "points") and hasattr(a, "texts") for a in decoded)


def test_image_annotations_hold_each_persons_keypoints_at_their_times(mcap_file, run_dir, sim_bags):
    kp = _keypoints(run_dir, sim_bags)
    msgs = _messages(mcap_file)
    image_stamps = {
        m.header.stamp.sec * 10**9 + m.header.stamp.nanosec for _, m in msgs[IMAGE_TOPIC]
    }
    by_time = {}
    for t, ann in msgs[ANNOTATIONS_TOPIC]:
        assert t in image_stamps, "each annotation must carry the stamp of its image"
        for p in (*ann.points, *ann.texts):
            assert p.timestamp.sec * 10**9 + p.timestamp.nanosec == t
        by_time[t] = ann
    checked = 0
    for row in kp.itertuples(index=False):
        ann = by_time[stamp_ns(float(row.t_s))]
        visible = visible_keypoints(row)
        if not visible:
            continue
        want = np.array(list(visible.values()))
        clouds = [np.array([(q.x, q.y) for q in p.points]) for p in ann.points if p.type == 1]
        assert any(c.shape == want.shape and np.allclose(c, want, atol=1e-3) for c in clouds), (
            f"person {row.track_id}'s keypoints missing at t={row.t_s:.3f}"
        )
        label = [x.text for x in ann.texts if x.text.startswith(f"p{row.track_id} ")]
        assert len(label) == 1
        checked += 1
    assert checked > 100
    # the skeleton is drawn between visible keypoints only
    for ann in by_time.values():
        for p in ann.points:
            if p.type == 4:
                assert len(p.points) % 2 == 0 and len(p.points) <= 2 * len(COCO17_SKELETON)


def test_foxglove_layout_names_topics_in_the_file(mcap_file):
    layout = json.loads(mcap_file.with_name("episode.layout.json").read_text())
    topics = set(_messages(mcap_file))
    panels = layout["configById"]
    assert panels["Image!camera"]["imageMode"]["imageTopic"] in topics
    assert set(panels["Image!camera"]["imageMode"]["annotations"]) <= topics
    assert panels["RosOut!log"]["topicToRender"] in topics
    for plot in ("Plot!gaze", "Plot!distance"):
        paths = [p["value"].removesuffix(".data") for p in panels[plot]["paths"]]
        assert paths and set(paths) <= topics


def test_mcap_from_the_clips_when_the_recording_is_unknown(run_dir, tmp_path):
    """No run.json: the frames are the clips', at their windows' recording times."""
    ep = _episode(run_dir)
    single = tmp_path / "single"
    shutil.copytree(run_dir / ep, single)
    result = export_run(single, "mcap", tmp_path / "clips.mcap")
    assert result.frames_source == "clips"  # type: ignore[attr-defined]
    msgs = _messages(tmp_path / "clips.mcap")
    assert set(msgs) == {IMAGE_TOPIC, LOG_TOPIC}
    stamps = [t for t, _ in msgs[IMAGE_TOPIC]]
    assert stamps == sorted(set(stamps)) and len(stamps) > 10
    windows = []
    for c in read_jsonl(single / "calls.jsonl"):
        e = c["event"]
        t0, t1 = (
            (e["t_trigger_s"], e["t_trigger_s"] + 2.0)
            if e["kind"] == "proxemic"
            else (e["t_start_s"] - 2.0, e["t_end_s"] + 2.0)
        )
        windows.append((stamp_ns(max(0.0, t0)), stamp_ns(t1 + 0.5)))
    assert all(any(a <= t <= b for a, b in windows) for t in stamps)


def test_export_cli_and_its_one_line_errors(run_dir, tmp_path, capsys):
    assert main(["export", str(run_dir), str(tmp_path / "a.mcap"), "--to", "mcap"]) == 0
    assert "/camera/image/compressed" in capsys.readouterr().out
    assert main(["export", str(run_dir), str(tmp_path / "a.bag"), "--to", "mcap"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "must end in .mcap" in err
    assert main(["export", str(tmp_path / "nope"), str(tmp_path / "b.mcap"), "--to", "mcap"]) == 2
    assert "run directory not found" in capsys.readouterr().err
    two = tmp_path / "two"
    shutil.copytree(run_dir, two)
    ep = _episode(run_dir)
    shutil.copytree(run_dir / ep, two / "other")
    assert main(["export", str(two), str(tmp_path / "c.mcap"), "--to", "mcap"]) == 2
    err = capsys.readouterr().err
    assert "pass --episode" in err and ep in err and "other" in err


def test_rerun_without_the_extra_names_it(run_dir, tmp_path, capsys, monkeypatch):
    import builtins

    real_import = builtins.__import__

    def no_rerun(name, *args, **kwargs):
        if name == "rerun" or name.startswith("rerun."):
            raise ImportError("No module named 'rerun'")
        return real_import(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", no_rerun)
    assert main(["export", str(run_dir), str(tmp_path / "x.rrd"), "--to", "rerun"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "readtheroom[rerun]" in err


def test_rrd_written_and_read_back_with_the_rerun_sdk(run_dir, sim_bags, sim_model, tmp_path):
    pytest.importorskip(
        "rerun", reason="rerun-sdk is not installed (pip install 'readtheroom[rerun]')"
    )
    from rerun.chunk import RrdReader

    from readtheroom.export.rerun import gaze_entity, keypoints_entity

    out = tmp_path / "episode.rrd"
    result = export_run(run_dir, "rerun", out, model=sim_model)
    kp = _keypoints(run_dir, sim_bags)
    rows = Counter[str]()
    points: dict[tuple[str, int], list[list[float]]] = {}
    for chunk in RrdReader(out).stream():
        batch = chunk.to_record_batch()
        if not chunk.entity_path.endswith("/keypoints"):
            rows[chunk.entity_path] += chunk.num_rows
            continue
        if "Points2D:positions" not in batch.schema.names:
            continue  # only the Clears of a person gone from the frame
        times = batch.column("recording_time").cast(pa.int64()).to_pylist()
        pos = batch.column("Points2D:positions").to_pylist()
        for t, p in zip(times, pos, strict=True):
            if p is not None:  # None: a Clear row
                rows[chunk.entity_path] += 1
                points[(chunk.entity_path, int(t))] = p
    assert rows["/camera/image"] == result.frames > 0  # type: ignore[attr-defined]
    for tid in sorted(int(t) for t in kp["track_id"].unique()):
        mine = kp[kp["track_id"] == tid]
        assert rows["/" + gaze_entity(tid)] > 0
        assert rows["/" + keypoints_entity(tid)] == len(mine)
        row = next(r for r in mine.itertuples(index=False) if visible_keypoints(r))
        got = points[("/" + keypoints_entity(tid), round(float(row.t_s) * 1e9))]
        want = list(visible_keypoints(row).values())
        assert np.allclose(got, want, atol=1e-3)
    assert rows["/log"] == result.log_lines  # type: ignore[attr-defined]
