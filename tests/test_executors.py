"""Executors without a Ray instance (issue 20): the registry and its flags, the local
executor, the VLM request budget and its place in the retry loop, the file-per-reply
response cache, and the one-line errors (Ray missing, a SQLite cache on Ray)."""

from __future__ import annotations

import asyncio
import json
import multiprocessing
import sqlite3
import sys
from pathlib import Path

import pytest

from readtheroom.cli.main import main
from readtheroom.engine import EngineConfig
from readtheroom.engine.run import run_many
from readtheroom.errors import ConfigError, FormatError, MissingExtraError, RecordingError
from readtheroom.executors import EXECUTORS, TokenBudget, create_executor, install_gate
from readtheroom.executors.base import run_task
from readtheroom.executors.budget import LocalGate
from readtheroom.stage2.backends.base import RetryPolicy, TransientError, with_retries
from readtheroom.stage2.cache import Answer, ResponseCache, SampleOrigin, open_cache
from readtheroom.stage2.filecache import FileResponseCache


def test_the_registry_lists_local_and_ray_with_its_extra() -> None:
    assert EXECUTORS.names() == ["local", "ray"]
    assert EXECUTORS.plugin("ray").extra == "ray"
    with pytest.raises(ConfigError, match="unknown executor 'dask'; choose one of: local, ray"):
        create_executor("dask")
    with pytest.raises(ConfigError, match="vlm_requests_per_min"):
        create_executor("local", vlm_requests_per_min=0.0)


def _square(x: int) -> int:
    if x < 0:
        raise ValueError(f"negative\n{x}")
    if x == 0:
        raise RecordingError("zero.bag: cannot open")
    return x * x


def test_local_runs_in_order_and_turns_errors_into_one_line() -> None:
    outcomes = list(create_executor("local").run(_square, [("a", 2), ("b", -1), ("c", 0)]))
    assert [(o.key, o.result, o.error) for o in outcomes] == [
        ("a", 4, None),
        ("b", None, "ValueError: negative"),
        ("c", None, "zero.bag: cannot open"),
    ]
    bad = run_task(lambda _: (_ for _ in ()).throw(ConfigError("bad key")), "k", 1)
    assert bad.config_error and bad.error == "bad key"


def test_the_budget_spaces_requests_and_a_retry_after_pauses_them() -> None:
    now = [100.0]
    budget = TokenBudget(120.0, clock=lambda: now[0])  # one every 0.5 s
    assert [budget.reserve() for _ in range(3)] == [0.0, 0.5, 1.0]
    now[0] += 10.0  # idle: no debt carried into a burst
    assert budget.reserve() == 0.0
    budget.pause(4.0)
    assert budget.reserve() == pytest.approx(4.0)
    assert budget.reserve() == pytest.approx(4.5)
    with pytest.raises(ConfigError, match="must be > 0"):
        TokenBudget(0.0)


class _RecordingGate:
    def __init__(self) -> None:
        self.acquired = 0
        self.pauses: list[float] = []

    async def acquire(self) -> None:
        self.acquired += 1

    def retry_after(self, seconds: float) -> None:
        self.pauses.append(seconds)


async def test_every_attempt_asks_the_gate_and_a_retry_after_reaches_it() -> None:
    gate = _RecordingGate()
    calls = []

    async def call() -> str:
        calls.append(1)
        if len(calls) == 1:
            raise TransientError("HTTP 429", retry_after_s=0.01)
        if len(calls) == 2:
            raise TransientError("HTTP 503")  # no Retry-After: nothing to share
        return "ok"

    previous = install_gate(gate)
    try:
        policy = RetryPolicy(attempts=4, initial_delay_s=0.001, max_retry_after_s=5.0)
        assert await with_retries(call, policy, "test") == "ok"
    finally:
        install_gate(previous)
    assert gate.acquired == 3 and gate.pauses == [0.01]


async def test_a_local_gate_makes_requests_wait_their_turn() -> None:
    gate = LocalGate(TokenBudget(1200.0))  # 50 ms apart
    loop = asyncio.get_running_loop()
    t0 = loop.time()
    await asyncio.gather(*(gate.acquire() for _ in range(4)))
    assert loop.time() - t0 >= 0.14  # the fourth waited three intervals


def _put(cache: FileResponseCache | ResponseCache, key: str, text: str, model: str = "m") -> None:
    answer = Answer(0.7, "", "p", text, latency_s=0.5, tokens_in=3, tokens_out=4, cost_usd=None)
    cache.put(SampleOrigin(key, "c" + key[-1], "b", model, "analysis", 0), answer)


def test_the_file_cache_behaves_as_the_sqlite_cache(tmp_path: Path) -> None:
    files = open_cache(tmp_path / "responses")
    sqlite = open_cache(tmp_path / "cache.sqlite")
    assert isinstance(files, FileResponseCache) and isinstance(sqlite, ResponseCache)
    for cache in (files, sqlite):
        assert cache.get("k1") is None
        _put(cache, "k1", "first")
        _put(cache, "k2", "other model", model="n")
        _put(cache, "k1", "again")  # the same key: replaced, not added
        hit = cache.get("k1")
        assert hit is not None and (hit.text, hit.latency_s, hit.tokens_out) == ("again", 0.5, 4)
        assert len(cache) == 2 and (cache.hits, cache.misses) == (1, 1)
        found = cache.find("c1")
        assert found is not None and found.text == "again"
        assert cache.find("c2", model="m") is None
        cache.put_failure(SampleOrigin("k3", "c3", "b", "m", "analysis", 0), text="")
        assert cache.failures() == 1 and cache.get("k3") is None
    assert open_cache(tmp_path / "responses", reuse=False).get("k1") is None
    # a reply being written (its temp) is neither served nor counted
    (tmp_path / "responses" / "replies" / "k4").mkdir()
    (tmp_path / "responses" / "replies" / "k4" / ".k4x.json.abcd.tmp").write_text("{")
    assert len(files) == 2 and files.get("k4x") is None


def _writer(folder: str, worker: int) -> None:
    cache = FileResponseCache(folder)
    for i in range(60):
        _put(cache, f"key{i % 20}", f"w{worker}-{i}")


def test_caches_written_before_the_shared_row_layout_still_hit(tmp_path: Path) -> None:
    """Rows as the stores wrote them before :func:`answer_row` (a SQLite file from before
    the ``structured`` column; a JSON reply file) are served, and a new row reads back
    with every field the old layout had."""
    db = sqlite3.connect(tmp_path / "old.sqlite")
    db.executescript(
        "CREATE TABLE replies (key TEXT PRIMARY KEY, content_key TEXT NOT NULL, backend TEXT "
        "NOT NULL, model TEXT NOT NULL, purpose TEXT NOT NULL, sample_index INTEGER NOT NULL, "
        "temperature REAL NOT NULL, media_sha256 TEXT NOT NULL, prompt TEXT NOT NULL, text "
        "TEXT NOT NULL, latency_s REAL NOT NULL, tokens_in INTEGER, tokens_out INTEGER, "
        "cost_usd REAL, created_unix_s REAL NOT NULL);"
    )
    old = ("k1", "c1", "b", "m", "analysis", 0, 0.7, "", "p", "old", 0.5, 3, 4, None, 1.0)
    db.execute(f"INSERT INTO replies VALUES ({','.join('?' * len(old))})", old)
    db.commit()
    db.close()
    folder = tmp_path / "old_files"
    names = ("key", "content_key", "backend", "model", "purpose", "sample_index")
    names += ("temperature", "media_sha256", "prompt", "text", "latency_s", "tokens_in")
    names += ("tokens_out", "cost_usd", "created_unix_s")
    row = {**dict(zip(names, old, strict=True)), "structured": True}
    (folder / "replies" / "k1").mkdir(parents=True)
    (folder / "replies" / "k1" / "k1.json").write_text(json.dumps(row))
    (folder / "by_content" / "c1" / "c1").mkdir(parents=True)
    (folder / "by_content" / "c1" / "c1" / "k1").write_text("")
    for cache, structured in (
        (open_cache(tmp_path / "old.sqlite"), False),
        (open_cache(folder), True),
    ):
        hit, found = cache.get("k1"), cache.find("c1")
        assert hit is not None and found == hit
        assert (hit.text, hit.latency_s, hit.tokens_in, hit.backend) == ("old", 0.5, 3, "b")
        assert hit.structured is structured
        _put(cache, "k2", "new")  # beside the old row, in the same file or folder
        new = cache.get("k2")
        assert new is not None and (new.text, new.tokens_out, new.structured) == ("new", 4, False)
        cache.close()
    written = json.loads(next((folder / "replies").glob("*/k2.json")).read_text())
    assert list(written) == [*names, "structured"]  # the same fields, in the same order


def test_the_file_cache_takes_writers_from_several_processes(tmp_path: Path) -> None:
    ctx = multiprocessing.get_context("fork")  # no re-import: a writer starts at once
    procs = [ctx.Process(target=_writer, args=(str(tmp_path), w)) for w in range(2)]
    for p in procs:
        p.start()
    for p in procs:
        p.join(60)
        assert p.exitcode == 0
    cache = FileResponseCache(tmp_path)
    assert len(cache) == 20
    assert all(
        (r := cache.get(f"key{i}")) is not None and r.text.startswith("w") for i in range(20)
    )


class _Distributed:
    name = "fake"
    distributed = True

    def run(self, fn, jobs, resources=None):  # pragma: no cover - refused before
        raise AssertionError("nothing may run")

    def close(self) -> None:
        return None


def test_a_sqlite_cache_is_refused_on_a_distributed_executor(tmp_path: Path) -> None:
    cfg = EngineConfig(model_path=Path("geometric"), cache_path=tmp_path / "shared.sqlite")
    items = [("a", tmp_path / "a.bag", cfg)]
    with pytest.raises(ConfigError, match=r"not safe across machines; .*--cache DIR"):
        run_many(items, tmp_path / "run", executor=_Distributed())


def test_ray_missing_is_one_line_naming_the_extra(monkeypatch, tmp_path, capsys) -> None:
    monkeypatch.setitem(sys.modules, "ray", None)  # `import ray` now raises ImportError
    with pytest.raises(MissingExtraError, match=r"pip install 'readtheroom\[ray\]'"):
        create_executor("ray")
    argv = ["run", str(tmp_path), "--detector", "geometric", "--out", str(tmp_path / "o")]
    assert main([*argv, "--executor", "ray", "--ray-address", "auto"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [
        "readtheroom run: error: --executor ray needs an optional dependency (ray): "
        "install it with `pip install 'readtheroom[ray]'`"
    ]


def test_keypoints_over_a_folder_resumes_and_goes_past_a_bad_recording(
    sim_bags: Path, tmp_path: Path, capsys
) -> None:
    from readtheroom.formats import read_dataset, read_keypoints

    ds = read_dataset(sim_bags)
    eps = list(ds.episodes)[:2]
    folder = tmp_path / "recordings"
    folder.mkdir()
    for ep in eps:
        (folder / ep.episode_id).symlink_to(ds.path(ep, "bag"), target_is_directory=True)
    (folder / "broken.mp4").write_bytes(b"not a video")
    kp = ds.path(eps[0], "keypoints")  # the precomputed backend: fast, and the same table
    argv = ["keypoints", str(folder), "--pose", "precomputed", "--option", f"path={kp}"]
    out = tmp_path / "kp"
    assert main([*argv, "--out", str(out), "--no-progress"]) == 2
    captured = capsys.readouterr()
    assert "broken: error:" in captured.err and "(2 done, 0 resumed, 1 failed)" in captured.out
    for ep in eps:
        assert len(read_keypoints(out / f"{ep.episode_id}.parquet")) == len(read_keypoints(kp))
    assert [f["recording"] for f in json.loads((out / "failures.json").read_text())] == ["broken"]

    (folder / "broken.mp4").unlink()
    assert main([*argv, "--out", str(out), "--no-progress"]) == 0
    assert "(0 done, 2 resumed, 0 failed)" in capsys.readouterr().out
    other = ds.path(eps[1], "keypoints")  # other options: made again, not resumed
    assert main([*argv[:-1], f"path={other}", "--out", str(out), "--no-progress"]) == 0
    assert "(2 done, 0 resumed, 0 failed)" in capsys.readouterr().out


def test_eval_stage1_lists_a_bad_episode_keeps_the_others_and_retries_it_alone(
    tmp_path: Path, capsys
) -> None:
    """A broken keypoints file fails its episode only: no metrics (they need every
    episode), one line per failure, OUT/failures.json; the rerun runs that one alone."""
    from readtheroom.sim import simulate

    ds = simulate(tmp_path / "ds", days=2, episodes=4, seed=3, keypoints_only=True)
    test = [e.episode_id for e in ds.split("train")]  # the larger split of so few
    assert len(test) >= 2
    bad = ds.path(ds.episode(test[0]), "keypoints")
    good = bad.read_bytes()
    bad.write_bytes(b"not parquet")
    out = tmp_path / "ev"
    argv = ["eval", "stage1", str(ds.root), "--detector", "geometric", "--split", "train"]
    argv += ["--out", str(out)]
    assert main(argv) == 2
    captured = capsys.readouterr()
    n = len(test)
    assert f"({n - 1} done, 0 resumed, 1 failed)" in captured.err  # the one-line error
    assert f"readtheroom eval stage1: {test[0]}: error: " in captured.err
    assert not (out / "metrics.json").exists()
    assert [f["recording"] for f in json.loads((out / "failures.json").read_text())] == [test[0]]
    assert sorted(p.stem for p in (out / "recordings").glob("*.json")) == sorted(test[1:])

    bad.write_bytes(good)
    assert main(argv) == 0
    assert f"{n} recordings (1 done, {n - 1} resumed, 0 failed)" in capsys.readouterr().out
    assert json.loads((out / "metrics.json").read_text())["episodes"] == n
    assert json.loads((out / "failures.json").read_text()) == []


def test_reason_refuses_events_of_a_recording_it_does_not_hold(sim_bags: Path, tmp_path) -> None:
    from readtheroom.records import PreambleEvent, TriggerKind
    from readtheroom.stage2.reason_many import group_events, recordings_under

    held = recordings_under(sim_bags)
    assert held is not None and len(held) >= 2
    first = next(iter(held))
    ev = PreambleEvent("x-p1-gaze", 1, TriggerKind.GAZE, 0.0, 2.0, 2.0, 0.9, recording="nope")
    with pytest.raises(FormatError, match="'nope' that --recording does not hold"):
        group_events([ev], held)
    mine = PreambleEvent("y-p1-gaze", 1, TriggerKind.GAZE, 0.0, 2.0, 2.0, 0.9, recording=first)
    assert group_events([mine], held) == {first: [mine]}
    assert recordings_under(held[first][0]) is None  # one recording: reason runs it here


class _SlowRay:
    """A stand-in for the ``ray`` module whose node misses Ray's 30 s wait ``misses``
    times (each try costs 31 s of a fake clock) before it starts."""

    def __init__(self, misses: int) -> None:
        self.misses = misses
        self.now = 0.0
        self.inits = 0
        self.shutdowns = 0
        self.up = False

    def is_initialized(self) -> bool:
        return self.up

    def init(self, **kwargs: object) -> None:
        self.inits += 1
        self.now += 31.0
        if self.inits <= self.misses:
            raise Exception("The current node timed out during startup. This could happen")
        self.up = True

    def shutdown(self) -> None:
        self.shutdowns += 1
        self.up = False


@pytest.mark.parametrize(("misses", "tries"), [(0, 1), (2, 3)])
def test_a_local_ray_start_is_tried_again_until_its_timeout(
    monkeypatch, misses: int, tries: int
) -> None:
    from readtheroom.executors import ray_backend

    fake = _SlowRay(misses)
    monkeypatch.setattr(ray_backend, "_import_ray", lambda: fake)
    assert ray_backend.connect(num_cpus=2, start_timeout_s=120.0, clock=lambda: fake.now)
    assert fake.inits == tries and fake.up  # the happy path: one try, no wait


def test_a_local_ray_that_never_starts_is_one_line_naming_the_flag(monkeypatch) -> None:
    from readtheroom.executors import ray_backend

    fake = _SlowRay(misses=99)
    monkeypatch.setattr(ray_backend, "_import_ray", lambda: fake)
    with pytest.raises(ConfigError) as err:
        ray_backend.connect(start_timeout_s=60.0, clock=lambda: fake.now)
    message = str(err.value)
    assert "did not start in 60 s (2 tries; last: The current node timed out" in message
    assert "--ray-start-timeout" in message and "\n" not in message
    assert fake.shutdowns == 2 and not fake.up  # every try's processes stopped
    fake = _SlowRay(misses=99)  # a cluster's address: one try, its own message
    monkeypatch.setattr(ray_backend, "_import_ray", lambda: fake)
    with pytest.raises(ConfigError, match="cannot reach HOST:6379"):
        ray_backend.connect("HOST:6379", clock=lambda: fake.now)
    assert fake.inits == 1
