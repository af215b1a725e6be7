"""``run --executor ray`` on a real local Ray instance (2 CPUs, started once for the
module): the same decisions, events, calls, clips and metrics as ``--executor local``;
a worker killed mid-run has its recording retried, and a rerun finds everything done,
nothing lost, nothing duplicated (issue 20)."""

from __future__ import annotations

import os
import signal
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from bench.run_compare import content as _content

from readtheroom.cli.main import main
from readtheroom.engine.outdir import LOCK
from readtheroom.formats import read_dataset

ray = pytest.importorskip("ray", reason="the ray extra: pip install 'readtheroom[ray]'")


@pytest.fixture(scope="module")
def ray_instance() -> Iterator[Any]:
    """One local Ray instance for the module (its start-up takes seconds); the executor
    finds it connected and leaves it so."""
    from readtheroom.executors.ray_backend import connect

    assert connect(num_cpus=2)
    yield ray
    ray.shutdown()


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
