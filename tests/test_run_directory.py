"""The run directory's reliability (issues 16 and 21): resume that respects its config,
a lock on --out, batches that go on past failures, leftovers of a crash cleaned."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from readtheroom.cli.main import main
from readtheroom.engine import EngineConfig
from readtheroom.engine.outdir import LOCK
from readtheroom.engine.run import run_many
from readtheroom.errors import ConfigError
from readtheroom.formats import read_dataset

SRC = Path(__file__).resolve().parents[1] / "src"


def _episode(root: Path):
    ds = read_dataset(root)
    ep = next(e for e in ds.episodes if "bag" in e.files)
    return ds.path(ep, "bag"), ds.path(ep, "keypoints"), ep.episode_id


def _argv(sim_bags: Path, sim_model: Path, out: Path, *extra: str) -> list[str]:
    bag, keypoints, _ = _episode(sim_bags)
    return [
        "run",
        str(bag),
        "--detector",
        str(sim_model),
        "--keypoints",
        str(keypoints),
        "--out",
        str(out),
        "--no-progress",
        *extra,
    ]


def _files(folder: Path) -> dict[str, bytes]:
    return {
        p.relative_to(folder).as_posix(): p.read_bytes() for p in folder.rglob("*") if p.is_file()
    }


def test_resume_with_changed_options_refuses(sim_bags, sim_model, tmp_path, capsys):
    out = tmp_path / "run"
    assert main(_argv(sim_bags, sim_model, out)) == 0
    record = json.loads((out / "run.json").read_text())
    assert record["config"]["strategy"] == "consistency" and record["version"]
    assert len(record["inputs"]["detector_sha256"]) == 64
    assert record["inputs"]["recording"]["size_bytes"] > 0 and record["config_hash"]
    # the response cache was closed by the run, not left to the garbage collector (whose
    # later WAL checkpoint rewrote cache.sqlite under the comparison below)
    assert (out / "cache.sqlite").is_file() and not (out / "cache.sqlite-wal").exists()
    capsys.readouterr()

    assert main(_argv(sim_bags, sim_model, out)) == 0  # same options: resumed, not rerun
    assert "(resumed)" in capsys.readouterr().out
    before = _files(out)

    assert main(_argv(sim_bags, sim_model, out, "--strategy", "critique")) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    assert "strategy=consistency" in err[0] and "strategy=critique" in err[0]
    assert "--force" in err[0] and "Traceback" not in err[0]
    assert _files(out) == before  # nothing touched

    assert main(_argv(sim_bags, sim_model, out, "--strategy", "critique", "--force")) == 0
    calls = [json.loads(line) for line in (out / "calls.jsonl").read_text().splitlines()]
    assert calls and {c["strategy"] for c in calls} == {"critique"}
    assert json.loads((out / "run.json").read_text())["config"]["strategy"] == "critique"


def test_batch_resume_refuses_a_changed_input(sim_bags, sim_model, tmp_path):
    bag, keypoints, name = _episode(sim_bags)
    model = tmp_path / "model.skops"
    model.write_bytes(sim_model.read_bytes())
    cfg = EngineConfig(model_path=model, keypoints_path=keypoints, vlm="heuristic")
    out = tmp_path / "run"
    run_many([(name, bag, cfg)], out)
    assert set(json.loads((out / "run.json").read_text())["config_hashes"]) == {name}
    assert run_many([(name, bag, cfg)], out).skipped == [name]
    changed = EngineConfig(model_path=model, keypoints_path=keypoints, vlm="heuristic", k=3)
    with pytest.raises(ConfigError, match=r"was made with k=5; this run asks k=3"):
        run_many([(name, bag, changed)], out)
    model.write_bytes(sim_model.read_bytes() + b"\0")  # retrained in place: another sha256
    with pytest.raises(ConfigError, match="was made with detector_sha256="):
        run_many([(name, bag, cfg)], out)


_HOLDER = """
import sys, time
from pathlib import Path
from readtheroom.engine.outdir import locked
with locked(Path(sys.argv[1])):
    print("locked", flush=True)
    time.sleep(60)
"""


def test_a_second_writer_is_refused_and_a_stale_lock_taken_over(
    sim_bags, sim_model, tmp_path, capsys
):
    out = tmp_path / "run"
    env = {**os.environ, "PYTHONPATH": str(SRC)}
    holder = subprocess.Popen(
        [sys.executable, "-c", _HOLDER, str(out)], env=env, stdout=subprocess.PIPE, text=True
    )
    try:
        assert holder.stdout is not None and holder.stdout.readline().strip() == "locked"
        assert main(_argv(sim_bags, sim_model, out)) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and f"pid {holder.pid}" in err[0] and "--out" in err[0]
        assert sorted(p.name for p in out.iterdir()) == [LOCK]  # nothing written beside it
    finally:
        holder.kill()
        holder.wait()
    # the holder died without releasing: its lock is stale and is taken over
    assert (out / LOCK).read_text().strip() == str(holder.pid)
    assert main(_argv(sim_bags, sim_model, out)) == 0
    assert not (out / LOCK).exists() and (out / "summary.json").is_file()


def _broken(folder: Path, name: str) -> Path:
    bad = folder / name
    bad.mkdir(parents=True)
    (bad / "metadata.yaml").write_text("not: a bag\n")
    return bad


def test_batch_goes_on_and_lists_its_failures(sim_bags, sim_model, tmp_path):
    bag, keypoints, name = _episode(sim_bags)
    cfg = EngineConfig(model_path=sim_model, keypoints_path=keypoints, vlm="heuristic")
    errors: list[str] = []
    items = [("broken", _broken(tmp_path, "b"), cfg), (name, bag, cfg)]
    batch = run_many(items, tmp_path / "run", on_error=lambda n, m: errors.append(m))
    assert list(batch.failures) == ["broken"] and len(batch.results) == 1
    assert len(errors) == 1 and "\n" not in errors[0]
    failures = json.loads((tmp_path / "run" / "failures.json").read_text())
    assert [f["recording"] for f in failures] == ["broken"] and failures[0]["error"]


def test_a_batch_where_every_recording_fails_ends_with_a_summary(sim_model, tmp_path, capsys):
    folder = tmp_path / "bags"
    _broken(folder, "a")
    _broken(folder, "b")
    out = tmp_path / "run"
    argv = ["run", str(folder), "--detector", str(sim_model), "--out", str(out), "--no-progress"]
    assert main(argv) == 2
    warning, *err = capsys.readouterr().err.strip().splitlines()
    # the simulator's model learnt ear yaw; mediapipe adds the face mesh: said once, first
    assert "trained on keypoints without the head-pose stream" in warning
    assert len(err) == 3, err  # one line per recording, then the summary
    assert "a: error" in err[0] and "b: error" in err[1]
    assert "all 2 recordings failed" in err[2] and "failures.json" in err[2]
    assert "--out folder" not in "\n".join(err)
    assert len(json.loads((out / "failures.json").read_text())) == 2


def test_leftover_temps_of_an_interrupted_run_are_removed(sim_bags, sim_model, tmp_path):
    out = tmp_path / "run"
    (out / "clips").mkdir(parents=True)
    leftovers = [out / "clips" / ".ev1.mp4.k2j4x9.mp4", out / ".calls.jsonl.a8f3.tmp"]
    for p in leftovers:
        p.write_bytes(b"half written")
    kept = out / ".keep"
    kept.write_text("not ours")
    assert main(_argv(sim_bags, sim_model, out)) == 0
    assert not any(p.exists() for p in leftovers) and kept.exists()


def test_reason_retries_an_event_whose_backend_failed(sim_bags, sim_model, tmp_path):
    import asyncio

    from readtheroom.atomic import read_jsonl, write_jsonl
    from readtheroom.engine.run import run_recording
    from readtheroom.formats import read_keypoints
    from readtheroom.records import PreambleEvent
    from readtheroom.stage2 import build_reasoner
    from readtheroom.stage2.event_file import reason_events

    bag, keypoints, _ = _episode(sim_bags)
    cfg = EngineConfig(model_path=sim_model, keypoints_path=keypoints, vlm="heuristic")
    run_recording(bag, cfg, tmp_path / "run")
    calls = read_jsonl(tmp_path / "run" / "calls.jsonl")
    assert len(calls) >= 2
    failed, answered = dict(calls[0]), dict(calls[1])
    failed.update(status="failed", failure="backend", justification="backend failed: 503")
    out = tmp_path / "reason"
    write_jsonl(out / "calls.jsonl", [failed, answered])

    heuristic = build_reasoner("heuristic")
    asked: list[str] = []

    class Counting:
        async def reason(self, clip, ctx):
            asked.append(clip.event_id)
            return await heuristic.reason(clip, ctx)

    events = [PreambleEvent.from_dict(c["event"]) for c in (failed, answered)]
    summary = asyncio.run(reason_events(events, bag, read_keypoints(keypoints), Counting(), out))
    assert asked == [failed["event_id"]]  # the failed one is asked again, the answered not
    assert summary.skipped == 1 and summary.done == 1
    rows = read_jsonl(out / "calls.jsonl")
    assert sorted(r["event"]["event_id"] for r in rows) == sorted(e.event_id for e in events)
    assert all(r.get("failure") != "backend" for r in rows)
