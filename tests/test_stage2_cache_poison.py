"""A broken server must not poison the response cache: empty ``choices``, null content
and unreadable replies are recorded as failures, never served back as answers; over the
real openai SDK and the FAKE loopback server. Also ``--no-cache`` / ``--refresh-cache``."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest

from loopback_vlm import use_key
from readtheroom.engine.config import EngineConfig
from readtheroom.engine.engine import build_reasoner
from readtheroom.errors import ConfigError
from readtheroom.records import Action, Clip
from readtheroom.stage2 import Reasoner, ResponseCache, create_backend
from readtheroom.stage2.testing.loopback import FakeVLMServer, Fault
from readtheroom.stage2.testing.tracks import synthetic_event, synthetic_frames, synthetic_track


def completion(choices: list[dict[str, Any]]) -> bytes:
    return json.dumps(
        {"id": "c", "object": "chat.completion", "created": 0, "model": "m", "choices": choices}
    ).encode()


NO_CHOICES = Fault(body=completion([]))
NULL_CONTENT = Fault(
    body=completion(
        [{"index": 0, "message": {"role": "assistant", "content": None}, "finish_reason": "stop"}]
    )
)
UNREADABLE = Fault(text="I am sorry, I cannot help with that.")


@pytest.fixture(autouse=True)
def _key(monkeypatch: pytest.MonkeyPatch) -> None:
    use_key(monkeypatch, "test-key")


async def reason(server: FakeVLMServer, cache: ResponseCache, clip: Clip) -> Any:
    backend = create_backend("openai", base_url=server.openai_base_url, structured="off")
    try:
        return await Reasoner(backend, strategy="consistency", cache=cache, k=3).reason(clip)
    finally:
        await backend.aclose()


@pytest.mark.parametrize("fault", [NO_CHOICES, NULL_CONTENT, UNREADABLE], ids=str)
async def test_a_broken_server_does_not_poison_the_cache(
    fault: Fault, server: FakeVLMServer, clip: Clip, tmp_path: Path
) -> None:
    path = tmp_path / "cache.sqlite"
    with FakeVLMServer() as broken:
        broken.fail_next(*[fault] * 50)  # every request of the run
        with ResponseCache(path) as cache:
            first = await reason(broken, cache, clip)
            assert first.action is Action.PROBE
            assert len(cache) == 0  # nothing stored as an answer
            assert cache.failures() == broken.count()  # each bad reply recorded apart
    with ResponseCache(path) as cache:
        second = await reason(server, cache, clip)
    assert server.count("analysis") == 3  # asked again, not answered from the cache
    assert second.action is Action.APPROACH
    assert not any(c.cached for c in second.calls)


async def test_answers_are_still_cached_and_refresh_asks_again(
    server: FakeVLMServer, clip: Clip, tmp_path: Path
) -> None:
    path = tmp_path / "cache.sqlite"
    with ResponseCache(path) as cache:
        await reason(server, cache, clip)
    sent = server.count()
    with ResponseCache(path) as cache:
        again = await reason(server, cache, clip)
    assert server.count() == sent  # a healthy run's answers are reused
    assert all(c.cached for c in again.calls)
    with ResponseCache(path, reuse=False) as cache:
        refreshed = await reason(server, cache, clip)
        assert len(cache) == sent  # overwritten in place, not added
    assert server.count() == 2 * sent
    assert not any(c.cached for c in refreshed.calls)


def test_engine_cache_modes(tmp_path: Path) -> None:
    path = tmp_path / "cache.sqlite"
    model = tmp_path / "detector.skops"  # not loaded by build_reasoner
    off = build_reasoner(EngineConfig(model, cache_path=path, cache_mode="off"))
    assert isinstance(off, Reasoner) and off.cache is None
    refresh = build_reasoner(EngineConfig(model, cache_path=path, cache_mode="refresh"))
    assert isinstance(refresh, Reasoner) and refresh.cache is not None
    assert refresh.cache.reuse is False
    use = build_reasoner(EngineConfig(model, cache_path=path))
    assert isinstance(use, Reasoner) and use.cache is not None
    assert use.cache.reuse is True
    with pytest.raises(ConfigError, match="replay answers from the cache"):
        EngineConfig(model, vlm="replay", cache_mode="off")
    with pytest.raises(ConfigError, match="cache_mode"):
        EngineConfig(model, cache_mode="sometimes")


class FakeRecording:
    """Synthetic frames standing in for a recording (``reason_events`` reads only these)."""

    fps = 15.0

    def __enter__(self) -> FakeRecording:
        return self

    def __exit__(self, *exc: object) -> None:
        return None

    def frames(self, start_s: float, end_s: float) -> list[Any]:
        every = synthetic_frames(120, fps=self.fps, size=(120, 160))
        return [f for f in every if start_s <= f.t_s < end_s]


async def test_reason_retries_a_failed_event_on_resume(
    server: FakeVLMServer, tmp_path: Path
) -> None:
    from readtheroom.stage2.event_file import reason_events

    events = [synthetic_event(event_id="e1")]
    keypoints = synthetic_track("facing", n_frames=120)
    out = tmp_path / "out"

    async def run_against(target: FakeVLMServer) -> Any:
        with ResponseCache(out / "cache.sqlite") as cache:
            backend = create_backend(
                "openai", base_url=target.openai_base_url, structured="off", retries=0
            )
            reasoner = Reasoner(backend, strategy="single", cache=cache)
            try:
                return await reason_events(
                    events,
                    "rec.mp4",
                    keypoints,
                    reasoner,
                    out,
                    open_recording=lambda _path: FakeRecording(),
                )
            finally:
                await backend.aclose()

    with FakeVLMServer() as down:
        down.fail_next(*[Fault(status=500)] * 20)
        first = await run_against(down)
    assert first.statuses == {"failed": 1}
    second = await run_against(server)
    assert second.skipped == 0 and second.statuses == {"answered": 1}  # asked again
    rows = [json.loads(line) for line in (out / "calls.jsonl").read_text().splitlines()]
    assert [(r["event"]["event_id"], r["status"]) for r in rows] == [("e1", "answered")]
    third = await run_against(server)
    assert third.skipped == 1 and third.done == 0  # an answered event is done
