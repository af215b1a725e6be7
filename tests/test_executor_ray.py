"""``--executor ray`` on a real local Ray instance (2 CPUs, started once for the session:
``ray_instance`` in conftest.py). ``run``: the same decisions, events, calls, clips and
metrics as ``--executor local``; a worker killed mid-run has its recording retried, and
a rerun finds everything done, nothing lost, nothing duplicated (issue 20). ``eval
stage1``, ``eval policies`` and ``reason`` over several recordings: the same outputs as
local, one task per recording, and a rerun resumes."""

from __future__ import annotations

import contextlib
import io
import json
import os
import signal
import threading
import time
from pathlib import Path
from typing import Any

import pytest
from bench.run_compare import content as _content
from bench.run_compare import differing, snapshot

from readtheroom.cli.main import main
from readtheroom.engine.outdir import LOCK
from readtheroom.formats import read_dataset

ray = pytest.importorskip("ray", reason="the ray extra: pip install 'readtheroom[ray]'")


def _argv(sim_bags: Path, sim_model: Path, out: Path, *extra: str) -> list[str]:
    return [
        "run",
        str(sim_bags),
        "--detector",
        str(sim_model),
        "--out",
        str(out),
        "--no-progress",
        *extra,
    ]


#: Whether an answer was paid for: a retried recording finds in the shared cache the
#: answers its killed worker had already stored (that is the cache's point), so its calls
#: say ``cached`` and its summary counts fewer requests; the answers are the same.
PAID_FIELDS = frozenset({"cached", "vlm_requests"})


def _unpaid(obj: Any) -> Any:
    if isinstance(obj, dict):
        return {k: _unpaid(v) for k, v in obj.items() if k not in PAID_FIELDS}
    if isinstance(obj, list):
        return [_unpaid(v) for v in obj]
    return obj


def _outputs(out: Path) -> dict[str, Any]:
    """What must be identical: every recording's events, calls, decisions, clips and
    summary, and the batch's summary and failures (clock fields left out, as in
    test_determinism). The caches differ in kind on purpose (SQLite here, a folder of
    files on Ray), and report.html names no cache: it is compared too."""
    keep = {"events.jsonl", "calls.jsonl", "decisions.jsonl", "summary.json", "failures.json"}
    files = {}
    for p in sorted(out.rglob("*")):
        rel = p.relative_to(out).as_posix()
        if p.is_file() and (p.name in keep or p.suffix == ".mp4" or rel == "report.html"):
            files[rel] = _content(p)
    return files


def _requests(files: dict[str, Any]) -> int:
    return sum(v["vlm_requests"] for k, v in files.items() if k.endswith("/summary.json"))


class _WorkerKiller(threading.Thread):
    """Kills the first Ray worker that takes a recording's lock (its pid is in the lock
    file), once that recording has started writing clips, so it dies mid-recording."""

    def __init__(self, out: Path) -> None:
        super().__init__(daemon=True)
        self.out = out
        self.killed: tuple[str, int] | None = None
        self.stop = threading.Event()

    def run(self) -> None:
        while not self.stop.is_set() and self.killed is None:
            for lock in self.out.glob(f"*/{LOCK}"):
                try:
                    pid = int(lock.read_text().strip() or 0)
                except (OSError, ValueError):
                    continue
                if pid and pid != os.getpid() and any((lock.parent / "clips").glob("*.mp4")):
                    os.kill(pid, signal.SIGKILL)
                    self.killed = (lock.parent.name, pid)
                    return
            time.sleep(0.02)


def test_ray_matches_local_and_survives_a_killed_worker(
    ray_instance: Any, sim_bags: Path, sim_model: Path, tmp_path: Path, capsys
) -> None:
    names = {e.episode_id for e in read_dataset(sim_bags).split("test")}
    assert len(names) >= 2  # two recordings at once on two CPUs

    # The same path for both runs (paths are written into the outputs), one after the other.
    out = tmp_path / "run"
    assert main(_argv(sim_bags, sim_model, out)) == 0
    local = _outputs(out)
    out.rename(tmp_path / "run-local")

    killer = _WorkerKiller(out)
    killer.start()
    try:
        assert main(_argv(sim_bags, sim_model, out, "--executor", "ray")) == 0
    finally:
        killer.stop.set()
        killer.join()
    assert killer.killed is not None, "no worker was caught mid-recording"
    name, pid = killer.killed
    assert name in names
    with pytest.raises(ProcessLookupError):
        os.kill(pid, 0)  # it really died; Ray ran its recording again
    assert "0 failed" in capsys.readouterr().out

    on_ray = _outputs(out)
    assert sorted(on_ray) == sorted(local)
    exact = [f for f in local if not f.endswith(("calls.jsonl", "summary.json"))]
    assert any(f.endswith("decisions.jsonl") for f in exact) and any(
        f.endswith(".mp4") for f in exact
    )
    assert [f for f in exact if local[f] != on_ray[f]] == []
    assert [f for f in local if _unpaid(local[f]) != _unpaid(on_ray[f])] == []
    assert 0 < _requests(on_ray) <= _requests(local)  # nothing paid for twice
    # the shared cache is the file store, and no lock or temp is left anywhere
    assert any((out / "responses" / "replies").rglob("*.json"))
    assert not list(out.rglob(LOCK)) and not list(out.rglob("*.tmp"))

    # A rerun finds every recording done: nothing run twice, nothing lost.
    assert main(_argv(sim_bags, sim_model, out, "--executor", "ray")) == 0
    assert f"0 done, {len(names)} resumed, 0 failed" in capsys.readouterr().out
    again = _outputs(out)
    assert again.pop("summary.json")["resumed"] == sorted(names)
    assert on_ray.pop("summary.json")["resumed"] == []
    assert again == on_ray


def test_the_request_budget_is_one_actor_for_the_cluster(ray_instance: Any) -> None:
    """Two handles to the budget are one actor: its reservations are spaced for both."""
    from readtheroom.executors.ray_backend import RayExecutor, RayOptions

    first = RayExecutor(RayOptions(vlm_requests_per_min=600.0))._budget()
    second = RayExecutor(RayOptions(vlm_requests_per_min=600.0))._budget()
    waits = [ray.get(h.reserve.remote(1)) for h in (first, second, first, second)]
    assert ray.get(first.granted.remote()) == 4
    # 600 / min: one request every 0.1 s, whichever handle asked
    assert waits[0] == pytest.approx(0.0, abs=0.05)
    assert waits[3] == pytest.approx(0.3, abs=0.1)
    ray.get(second.pause.remote(5.0))
    assert ray.get(first.reserve.remote(1)) > 4.0  # a Retry-After pauses every handle
    ray.kill(first)


# --- eval stage1, eval policies and reason: one task per recording, the same outputs ---

#: The response caches differ in kind on purpose (SQLite here, a folder of files on Ray).
CACHES = ("cache.sqlite", "responses/")


def _snapshot(out: Path) -> dict[str, Any]:
    """Every output of a command (clock fields left out), its caches but not."""
    return {k: v for k, v in snapshot(out).items() if not k.startswith(CACHES)}


def _local_then_ray(argv: list[str], out: Path) -> tuple[dict[str, Any], dict[str, Any], str]:
    """``argv`` with ``--executor local`` into ``out``, then with ``ray`` into the same
    path (paths are written into some outputs): both snapshots and Ray's stdout."""
    assert main([*argv, "--out", str(out)]) == 0
    local = _snapshot(out)
    out.rename(out.with_name(out.name + "-local"))
    printed = io.StringIO()
    with contextlib.redirect_stdout(printed):
        assert main([*argv, "--out", str(out), "--executor", "ray"]) == 0
    return local, _snapshot(out), printed.getvalue()


@pytest.fixture(scope="module")
def stage1_on_ray(
    ray_instance: Any, sim_bags: Path, sim_model: Path, tmp_path_factory: pytest.TempPathFactory
) -> tuple[dict[str, Any], dict[str, Any], str, Path]:
    out = tmp_path_factory.mktemp("stage1") / "ev"
    argv = ["eval", "stage1", str(sim_bags), "--detector", str(sim_model)]
    return (*_local_then_ray(argv, out), out)


def test_eval_stage1_on_ray_matches_local_and_resumes(
    stage1_on_ray: tuple[dict[str, Any], dict[str, Any], str, Path], sim_bags: Path, sim_model: Path
) -> None:
    local, on_ray, printed, out = stage1_on_ray
    test = [e.episode_id for e in read_dataset(sim_bags).split("test")]
    assert f"{len(test)} recordings ({len(test)} done, 0 resumed, 0 failed)" in printed
    assert {"metrics.json", "episodes.csv", "events_gate.jsonl", "baselines.png"} <= set(local)
    assert sorted(local) == sorted(on_ray) and differing(local, on_ray) == []
    assert sorted(f"recordings/{e}.json" for e in test) == [
        k for k in sorted(local) if k.startswith("recordings/")
    ]
    # A rerun finds every episode done; one whose result is gone is the only one run.
    (out / "recordings" / f"{test[0]}.json").unlink()
    printed_again = io.StringIO()
    with contextlib.redirect_stdout(printed_again):
        argv = ["eval", "stage1", str(sim_bags), "--detector", str(sim_model), "--out", str(out)]
        assert main(argv) == 0
    assert f"({1} done, {len(test) - 1} resumed, 0 failed)" in printed_again.getvalue()
    assert differing(local, _snapshot(out)) == []


def test_eval_policies_on_ray_matches_local(
    ray_instance: Any, sim_bags: Path, sim_model: Path, tmp_path: Path
) -> None:
    argv = ["eval", "policies", str(sim_bags), "--detector", str(sim_model)]
    local, on_ray, printed = _local_then_ray(argv, tmp_path / "policies")
    episodes = read_dataset(sim_bags).split("train") + read_dataset(sim_bags).split("test")
    assert f"{len(episodes)} recordings ({len(episodes)} done, 0 resumed, 0 failed)" in printed
    assert {"policies.json", "calibration.json", "meta.json", "policies.png"} <= set(local)
    assert sorted(local) == sorted(on_ray) and differing(local, on_ray) == []


def test_reason_over_several_recordings_on_ray_matches_local(
    stage1_on_ray: tuple[dict[str, Any], dict[str, Any], str, Path], sim_bags: Path, tmp_path: Path
) -> None:
    events = stage1_on_ray[3] / "events_gate.jsonl"
    named = {json.loads(line)["recording"] for line in events.read_text().splitlines()}
    assert len(named) >= 2  # two recordings' events at once on two CPUs
    argv = ["reason", str(events), "--recording", str(sim_bags), "--vlm", "heuristic"]
    local, on_ray, printed = _local_then_ray(argv, tmp_path / "reasoned")
    assert f"{len(named)} recordings ({len(named)} done, 0 resumed, 0 failed)" in printed
    assert sorted(k for k in local if k.endswith("/calls.jsonl")) == sorted(
        f"{name}/calls.jsonl" for name in named
    )
    assert any(k.endswith(".mp4") for k in local)
    assert sorted(local) == sorted(on_ray) and differing(local, on_ray) == []
    assert any((tmp_path / "reasoned" / "responses").rglob("*.json"))  # the shared file cache
