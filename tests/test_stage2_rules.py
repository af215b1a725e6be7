"""The paper's Stage II rules: the 4+/5 vote (a 3-vs-2 split defers), self-critique's
inconclusive claims, one sample set per clip shared through the cache, and deferral
counted apart from failures."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from readtheroom.records import Action, Clip, Intent, ReasoningStatus
from readtheroom.stage2 import Reasoner, ResponseCache, create_backend, cut_clip
from readtheroom.stage2.strategies import DEFAULT_ETA, vote
from readtheroom.stage2.testing.loopback import FakeVLMServer
from readtheroom.stage2.testing.tracks import synthetic_event, synthetic_frames, synthetic_track

YES = (
    "Answer: The person's body language turns toward the camera and holds the gaze, "
    "showing interest in interacting.\nEvidence: [00:02] turns toward the camera"
)
NO = (
    "Answer: The person glances at the robot but returns to the phone, showing no desire "
    "to engage.\nEvidence: [00:02] glance, back to the phone"
)


@pytest.fixture(autouse=True)
def _key(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("OPENAI_API_KEY", "sk-test")
    monkeypatch.delenv("OPENAI_BASE_URL", raising=False)


def _clip(tmp: Path, event_id: str, shade: int = 0) -> Clip:
    event = synthetic_event(event_id=event_id)
    track = synthetic_track("facing", n_frames=30, t0_s=1.0, frame0=15)
    frames = synthetic_frames(30, t0_s=1.0, size=(120, 160))
    for f in frames:  # distinct media per clip
        f.rgb[:16, :16] = shade
    return cut_clip(frames, event, track, tmp / f"{event_id}.mp4", fps=15.0)


@pytest.fixture(scope="module")
def clips(tmp_path_factory: pytest.TempPathFactory) -> list[Clip]:
    tmp = tmp_path_factory.mktemp("clips")
    return [_clip(tmp, "e1", 0), _clip(tmp, "e2", 255)]


def _backend(server: FakeVLMServer) -> Any:
    return create_backend("openai", base_url=server.openai_base_url, retry_initial_delay_s=0.01)


def test_eta_is_the_four_of_five_rule() -> None:
    four = [Intent.INTERACT] * 4 + [Intent.NO_INTENT]
    three = [Intent.INTERACT] * 3 + [Intent.NO_INTENT] * 2
    three_and_doubt = [Intent.INTERACT] * 3 + [Intent.INCONCLUSIVE] * 2
    assert vote(four)[1] <= DEFAULT_ETA < vote(three)[1] == vote(three_and_doubt)[1]


@pytest.fixture
def split_server() -> Iterator[FakeVLMServer]:
    with FakeVLMServer(texts={"analysis": [YES, NO, YES, NO, YES]}) as s:
        yield s


async def test_a_three_vs_two_split_defers_by_default(
    split_server: FakeVLMServer, clips: list[Clip]
) -> None:
    backend = _backend(split_server)
    try:
        result = await Reasoner(backend).reason(clips[0])
        loose = await Reasoner(backend, eta=0.4, temperature=0.5).reason(clips[0])
    finally:
        await backend.aclose()
    assert result.uncertainty == pytest.approx(0.4)
    assert result.status is ReasoningStatus.DEFERRED and result.deferred
    assert result.action is Action.PROBE and "u_SC = 0.40 > eta = 0.30" in result.justification
    assert "action" not in [c.purpose for c in result.calls]
    assert loose.status is ReasoningStatus.ANSWERED  # eta = 0.4 (the old default) lets it by


CRITIQUE_OPEN_CLAIM = (
    "contradictions:\nFinal log (Verification):\n - [00:01] turns the head toward the camera\n"
    " - [00:02] inconclusive: whether the glance at 00:02 was at the robot or the door\n"
    "Overall intention: Interact (rationale: the head turn)"
)


async def test_critique_defers_when_the_final_log_keeps_an_inconclusive_claim(
    clips: list[Clip],
) -> None:
    with FakeVLMServer(texts={"critique": [CRITIQUE_OPEN_CLAIM]}) as server:
        backend = _backend(server)
        try:
            result = await Reasoner(backend, strategy="critique").reason(clips[0])
        finally:
            await backend.aclose()
    assert result.status is ReasoningStatus.DEFERRED and result.action is Action.PROBE
    assert "1 inconclusive claim" in result.justification


async def test_strategies_share_one_sample_set_per_clip(clips: list[Clip], tmp_path: Path) -> None:
    cache = ResponseCache(tmp_path / "cache.sqlite")
    with FakeVLMServer() as server:
        for strategy in ("consistency", "critique", "single"):
            backend = _backend(server)
            try:
                reasoner = Reasoner(backend, strategy=strategy, cache=cache)
                results = [await reasoner.reason(c) for c in clips]
            finally:
                await backend.aclose()
            assert all(r.status is ReasoningStatus.ANSWERED for r in results)
        # K = 5 analyses per clip, sent once for the three strategies together
        assert server.count("analysis") == 5 * len(clips)
        assert server.count("critique") == len(clips)  # the verification sees the video
    assert cache.hits >= 5 * len(clips) + len(clips)  # critique's five, single's one
