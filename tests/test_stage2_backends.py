"""Contract tests: the real google-genai and openai SDKs against the FAKE loopback
server (real HTTP on 127.0.0.1), through the Reasoner, the cache and the parsers."""

from __future__ import annotations

import base64
import itertools
import json
import logging
import math
import threading
from pathlib import Path
from typing import Any

import pytest

from loopback_vlm import FAST, STALL_TIMEOUT_S, sdk_backend, use_key
from readtheroom.errors import BackendError, ConfigError, StageTwoError
from readtheroom.options import option_specs
from readtheroom.records import Action, Clip, Intent, ReasoningStatus
from readtheroom.stage2 import (
    VLM_BACKENDS,
    Reasoner,
    ResponseCache,
    VLMBackend,
    create_backend,
    result_to_dict,
)
from readtheroom.stage2.testing.loopback import FakeVLMServer, Fault
from readtheroom.stage2.testing.tracks import synthetic_event, synthetic_track
from registry_contract import (
    check_declares_its_name_and_options_once,
    check_options_are_refused_in_one_line,
)

SECRET = "sk-test-SECRET-4f7c1e"


@pytest.fixture(autouse=True)
def _keys(monkeypatch: pytest.MonkeyPatch) -> None:
    use_key(monkeypatch, SECRET)


def b64(data: str) -> bytes:
    """Standard or URL-safe base64 (the genai SDK sends bytes URL-safe)."""
    return base64.urlsafe_b64decode(data + "=" * (-len(data) % 4))


def media_of(req: Any) -> list[tuple[str, bytes]]:
    """(mime type, bytes) of every inline media part of a recorded request."""
    out = []
    if req.protocol == "gemini":
        for c in req.body["contents"]:
            for p in c["parts"]:
                if "inlineData" in p:  # proto3 JSON: the SDK writes mime_type, the docs mimeType
                    blob = p["inlineData"]
                    mime = blob.get("mimeType", blob.get("mime_type"))
                    out.append((mime, b64(blob["data"])))
    else:
        for m in req.body["messages"]:
            for p in m["content"]:
                if p["type"] in ("video_url", "image_url"):
                    head, data = p[p["type"]]["url"].split(",", 1)
                    out.append((head.removeprefix("data:").removesuffix(";base64"), b64(data)))
    return out


BACKENDS = ["gemini", "openai"]


@pytest.mark.parametrize("name", BACKENDS)
async def test_consistency_round_trip(name: str, server: FakeVLMServer, clip: Clip) -> None:
    backend = sdk_backend(name, server)
    try:
        result = await Reasoner(backend, strategy="consistency", k=5).reason(clip)
    finally:
        await backend.aclose()
    assert result.action is Action.APPROACH and result.intent is Intent.INTERACT
    assert result.uncertainty == 0.0 and not result.deferred
    assert len(result.analyses) == 5 and result.analysis_intents == (Intent.INTERACT,) * 5
    assert [c.purpose for c in result.calls].count("analysis") == 5
    assert (
        server.count("analysis") == 5
        and server.count("synthesis") == 1
        and server.count("action") == 1
    )
    video = Path(clip.path).read_bytes()
    for req in server.requests:
        temp = (
            req.body["generationConfig"]["temperature"]
            if name == "gemini"
            else req.body["temperature"]
        )
        assert temp == pytest.approx(0.7)
        if req.purpose == "analysis":
            assert media_of(req) == [("video/mp4", video)]
            if name == "gemini":
                part = req.body["contents"][0]["parts"][0]
                assert part["videoMetadata"]["fps"] == pytest.approx(15.0)
        else:
            assert media_of(req) == []  # synthesis and action are text-only
    assert all(c.tokens_in and c.tokens_out for c in result.calls)
    if name == "gemini":
        assert all(c.cost_usd and c.cost_usd > 0 for c in result.calls)


async def test_gemini_candidate_count_and_openai_n(server: FakeVLMServer, clip: Clip) -> None:
    g = sdk_backend("gemini", server, sample_mode="candidates")
    o = sdk_backend("openai", server, n_mode="n")
    try:
        rg = await Reasoner(g, k=5).reason(clip)
        ro = await Reasoner(o, k=5).reason(clip)
    finally:
        await g.aclose()
        await o.aclose()
    analysis = [r for r in server.requests if r.purpose == "analysis"]
    assert len(analysis) == 2
    assert analysis[0].body["generationConfig"]["candidateCount"] == 5
    assert analysis[1].body["n"] == 5
    assert len(rg.analyses) == len(ro.analyses) == 5


@pytest.mark.parametrize(
    ("name", "option"), [("gemini", {"sample_mode": "candidates"}), ("openai", {"n_mode": "n"})]
)
async def test_server_that_ignores_n_is_topped_up(
    name: str, option: dict[str, str], clip: Clip
) -> None:
    with FakeVLMServer(max_n=2) as server:
        backend = sdk_backend(name, server, **option)
        try:
            result = await Reasoner(backend, k=5).reason(clip)
        finally:
            await backend.aclose()
        assert len(result.analyses) == 5 and result.analysis_intents == (Intent.INTERACT,) * 5
        assert server.count("analysis") == 1 + 3  # one batched request, then the rest singly


async def test_openai_frames_mode_sends_jpeg_images(server: FakeVLMServer, clip: Clip) -> None:
    backend = sdk_backend("openai", server, video_mode="frames", frames_fps=2.0)
    try:
        await Reasoner(backend, strategy="single").reason(clip)
    finally:
        await backend.aclose()
    (req,) = [r for r in server.requests if r.purpose == "analysis"]
    media = media_of(req)
    assert 3 <= len(media) <= 5 and all(
        m == "image/jpeg" and d[:2] == b"\xff\xd8" for m, d in media
    )
    labels = [p["text"] for p in req.body["messages"][0]["content"] if p["type"] == "text"][:-1]
    assert labels[0] == "[00:00.0]"


@pytest.mark.parametrize("name", BACKENDS)
async def test_retries_after_429_503_and_a_dropped_connection(
    name: str, server: FakeVLMServer, clip: Clip
) -> None:
    server.fail_next(Fault(status=429), Fault(status=503), Fault(drop=True))
    backend = sdk_backend(name, server)
    try:
        result = await Reasoner(backend, strategy="single").reason(clip)
    finally:
        await backend.aclose()
    assert result.action is Action.APPROACH
    assert server.count() == 2 + 3  # analysis + action, plus the three failed attempts


@pytest.mark.parametrize("name", BACKENDS)
async def test_timeout_is_retried_then_gives_up_to_probe(
    name: str, server: FakeVLMServer, clip: Clip
) -> None:
    server.fail_next(Fault(delay_s=math.inf))  # never answers
    backend = sdk_backend(name, server, timeout_s=STALL_TIMEOUT_S)
    try:
        ok = await Reasoner(backend, strategy="single").reason(clip)
        assert ok.action is Action.APPROACH and server.count() == 3
        server.fail_next(*[Fault(delay_s=math.inf)] * 2)
        stubborn = sdk_backend(name, server, timeout_s=STALL_TIMEOUT_S, retries=1)
        try:
            failed = await Reasoner(stubborn, strategy="single", temperature=0.5).reason(clip)
        finally:
            await stubborn.aclose()
    finally:
        await backend.aclose()
    assert failed.action is Action.PROBE and not failed.deferred  # a failure, not doubt
    assert (failed.status, failed.failure) == (ReasoningStatus.FAILED, "backend")
    assert (
        failed.justification.startswith("backend failed") and "2 attempts" in failed.justification
    )


@pytest.mark.parametrize("name", BACKENDS)
async def test_malformed_body_one_retry_then_probe(
    name: str, server: FakeVLMServer, clip: Clip
) -> None:
    bad = Fault(body=b'{"candidates": [ {not json')
    backend = sdk_backend(name, server)
    try:
        server.fail_next(bad)
        recovered = await Reasoner(backend, strategy="single").reason(clip)
        assert recovered.action is Action.APPROACH and server.count() == 1 + 2
        server.fail_next(bad, bad)
        failed = await Reasoner(backend, strategy="single", temperature=0.6).reason(clip)
    finally:
        await backend.aclose()
    assert failed.action is Action.PROBE and not failed.deferred
    assert (failed.status, failed.failure) == (ReasoningStatus.FAILED, "backend")
    assert "unreadable reply after 1 retry" in failed.justification
    assert server.count() == 3 + 2  # no more attempts after the retry


@pytest.mark.parametrize("name", BACKENDS)
async def test_unparseable_action_one_retry_then_probe(
    name: str, server: FakeVLMServer, clip: Clip
) -> None:
    garbage = "As an AI model I find this video very interesting!"
    backend = sdk_backend(name, server)
    try:
        server.fail_next(Fault(), Fault(text=garbage))  # analysis fine, action garbage once
        recovered = await Reasoner(backend, strategy="single").reason(clip)
        server.fail_next(Fault(), Fault(text=garbage), Fault(text=garbage))
        failed = await Reasoner(backend, strategy="single", temperature=0.6).reason(clip)
    finally:
        await backend.aclose()
    assert recovered.action is Action.APPROACH
    assert [c.purpose for c in recovered.calls] == ["analysis", "action", "action"]
    assert failed.action is Action.PROBE and not failed.deferred
    assert (failed.status, failed.failure) == (ReasoningStatus.FAILED, "parse")
    assert "action reply unparseable after 1 retry" in failed.justification


async def test_unparseable_analyses_are_retried_then_probe(
    server: FakeVLMServer, clip: Clip
) -> None:
    server = server
    backend = sdk_backend("gemini", server)
    with FakeVLMServer(texts={"analysis": ["lorem ipsum dolor"]}) as bad:
        backend = sdk_backend("gemini", bad)
        try:
            result = await Reasoner(backend, k=3).reason(clip)
        finally:
            await backend.aclose()
        assert bad.count("analysis") == 6 and bad.count("synthesis") == 0
    assert result.action is Action.PROBE and "no analysis stated an intent" in result.justification
    assert (result.status, result.failure) == (ReasoningStatus.FAILED, "parse")


async def test_analyses_run_concurrently(clip: Clip) -> None:
    # the server answers none of the five analyses before all five are in flight: sent one
    # after another, the first would wait for the others in vain (the barrier breaks)
    all_five = threading.Barrier(5, timeout=30)
    arrived = itertools.count()
    with FakeVLMServer() as server:
        answer = server.handle

        def handle_when_all_five_arrived(*request: Any) -> tuple[int, bytes, float]:
            reply = answer(*request)
            if next(arrived) < 5:  # the analyses come first, then synthesis and action
                all_five.wait()
            return reply

        server.handle = handle_when_all_five_arrived
        backend = sdk_backend("gemini", server)
        try:
            result = await Reasoner(backend, k=5).reason(clip)
        finally:
            await backend.aclose()
    assert not all_five.broken and result.status is ReasoningStatus.ANSWERED
    assert [r.purpose for r in server.requests[:5]] == ["analysis"] * 5


@pytest.mark.parametrize("name", BACKENDS)
async def test_cache_second_run_makes_no_call(
    name: str, server: FakeVLMServer, clip: Clip, tmp_path: Path
) -> None:
    cache = ResponseCache(tmp_path / "cache.sqlite")
    backend = sdk_backend(name, server)
    try:
        first = await Reasoner(backend, cache=cache).reason(clip)
        n = server.count()
        second = await Reasoner(backend, cache=cache).reason(clip)
    finally:
        await backend.aclose()
    assert n == 7 and server.count() == n
    assert all(c.cached for c in second.calls) and not any(c.cached for c in first.calls)
    assert [c.text for c in first.calls] == [c.text for c in second.calls]
    assert second.action is first.action and second.uncertainty == first.uncertainty
    assert all(c.latency_s > 0 and c.tokens_in for c in first.calls)
    assert len(cache) == 7


async def test_replay_answers_from_cache(server: FakeVLMServer, clip: Clip, tmp_path: Path) -> None:
    cache = ResponseCache(tmp_path / "cache.sqlite")
    backend = sdk_backend("gemini", server)
    try:
        first = await Reasoner(backend, cache=cache, strategy="critique").reason(clip)
    finally:
        await backend.aclose()
    n = server.count()
    replay = create_backend("replay", cache=cache)
    again = await Reasoner(replay, cache=cache, strategy="critique").reason(clip)
    assert server.count() == n
    assert again.action is first.action and again.synthesis == first.synthesis
    with pytest.raises(StageTwoError, match=r"ev1 .*run once with a real backend"):
        await Reasoner(replay, cache=cache, strategy="critique", temperature=0.2).reason(clip)


async def test_environment_base_urls(
    server: FakeVLMServer, clip: Clip, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv("GOOGLE_GEMINI_BASE_URL", server.url)
    monkeypatch.setenv("OPENAI_BASE_URL", server.openai_base_url)
    for name in BACKENDS:
        backend = create_backend(name, **FAST)
        try:
            await Reasoner(backend, strategy="single").reason(clip)
        finally:
            await backend.aclose()
    assert {r.protocol for r in server.requests} == {"gemini", "openai"}


async def test_api_keys_never_leak(
    server: FakeVLMServer,
    clip: Clip,
    tmp_path: Path,
    caplog: pytest.LogCaptureFixture,
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    caplog.set_level(logging.DEBUG)
    key_file = tmp_path / "key.txt"
    key_file.write_text(SECRET + "-file\n")
    monkeypatch.delenv("GEMINI_API_KEY")
    cache = ResponseCache(tmp_path / "cache.sqlite")
    server.fail_next(Fault(status=429))
    gemini = sdk_backend("gemini", server, api_key_file=key_file)
    openai = sdk_backend("openai", server)
    try:
        rows = [
            result_to_dict(await Reasoner(b, cache=cache).reason(clip)) for b in (gemini, openai)
        ]
        assert SECRET not in repr(gemini) + repr(openai)
    finally:
        await gemini.aclose()
        await openai.aclose()
    gem = [r for r in server.requests if r.protocol == "gemini"]
    assert gem[0].headers["x-goog-api-key"] == SECRET + "-file"  # the key did reach the server
    oai = [r for r in server.requests if r.protocol == "openai"]
    assert oai[0].headers["authorization"] == f"Bearer {SECRET}"
    cache.close()
    blobs = [json.dumps(rows), caplog.text, Path(clip.path).read_bytes().decode("latin-1")]
    blobs += [p.read_bytes().decode("latin-1") for p in tmp_path.glob("cache.sqlite*")]
    assert not any(SECRET in b for b in blobs)


def test_missing_key_and_bad_options(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    monkeypatch.delenv("GEMINI_API_KEY")
    with pytest.raises(ConfigError, match="GEMINI_API_KEY"):
        create_backend("gemini")
    with pytest.raises(ConfigError, match="empty"):
        (tmp_path / "k").write_text("")
        create_backend("gemini", api_key_file=tmp_path / "k")
    with pytest.raises(ConfigError, match="choose one of"):
        create_backend("claude")
    with pytest.raises(ConfigError, match="video_mode"):
        create_backend("openai", video_mode="gif")
    with pytest.raises(ConfigError, match="bad option"):
        create_backend("heuristic", temperature=3)
    assert issubclass(BackendError, StageTwoError)


def test_cli_reason_with_gemini_over_loopback(
    server: FakeVLMServer, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import av
    import numpy as np

    from readtheroom.cli.main import main
    from readtheroom.formats.keypoints import write_keypoints

    monkeypatch.delenv("GEMINI_API_KEY")
    (tmp_path / "key").write_text(SECRET)
    video = tmp_path / "rec.mp4"
    with av.open(str(video), "w") as out:
        s = out.add_stream("libx264", rate=15)
        s.width, s.height, s.pix_fmt = 160, 120, "yuv420p"
        for i in range(60):
            out.mux(
                s.encode(
                    av.VideoFrame.from_ndarray(
                        np.full((120, 160, 3), 90 + i, np.uint8), format="rgb24"
                    )
                )
            )
        out.mux(s.encode(None))
    write_keypoints(tmp_path / "kp.parquet", synthetic_track("facing", n_frames=60, x_px=80.0))
    event = synthetic_event(t_start_s=1.0, t_end_s=2.0)
    (tmp_path / "ev.jsonl").write_text(json.dumps(event.to_dict()) + "\n")
    args = [
        "reason",
        str(tmp_path / "ev.jsonl"),
        "--recording",
        str(video),
        "--keypoints",
        str(tmp_path / "kp.parquet"),
        "--vlm",
        "gemini",
        "--strategy",
        "critique",
        "--out",
        str(tmp_path / "out"),
        "--api-key-file",
        str(tmp_path / "key"),
        "--base-url",
        server.url,
        "--thinking-budget",
        "0",
        "--k",
        "3",
    ]
    assert main(args) == 0
    row = json.loads((tmp_path / "out" / "calls.jsonl").read_text())
    assert (
        row["action"] == "approach" and len(row["analyses"]) == 3 and row["strategy"] == "critique"
    )
    assert server.count("analysis") == 3 and server.count("critique") == 1
    analysis = next(r for r in server.requests if r.purpose == "analysis")
    thinking = analysis.body["generationConfig"]["thinkingConfig"]  # proto3 JSON: either spelling
    assert thinking.get("thinkingBudget", thinking.get("thinking_budget")) == 0
    assert analysis.headers["x-goog-api-key"] == SECRET
    assert SECRET not in (tmp_path / "out" / "calls.jsonl").read_text()


# -- contract: every registered backend, built in or added as a module or entry point ---

REGISTERED = VLM_BACKENDS.names()


def _offline(name: str, server: FakeVLMServer, cache: ResponseCache) -> dict[str, Any]:
    """Options that let backend ``name`` answer here, with no network and no key."""
    if name == "gemini":
        return {"base_url": server.url, **FAST}
    if name == "openai":
        return {"base_url": server.openai_base_url, **FAST}
    if name == "replay":
        return {"cache": cache}
    return {}


@pytest.mark.parametrize("name", REGISTERED)
def test_contract_declares_its_name_and_options_once(name: str) -> None:
    check_declares_its_name_and_options_once(VLM_BACKENDS, name)


@pytest.mark.parametrize("name", REGISTERED)
def test_contract_options_are_checked_with_one_line_naming_them(name: str) -> None:
    check_options_are_refused_in_one_line(VLM_BACKENDS, name, VLM_BACKENDS.options)


@pytest.mark.parametrize("name", REGISTERED)
def test_contract_cli_offers_its_options(name: str) -> None:
    from readtheroom.cli.main import build_parser

    reason = next(a for a in build_parser()._actions if a.dest == "command").choices["reason"]
    text = reason.format_help()
    assert name in text
    options = VLM_BACKENDS.plugin(name).options
    assert options is not None
    for spec in option_specs(options):
        if spec.cli and spec.kind:
            flag = "--vlm-model" if spec.name == "model" else "--" + spec.name.replace("_", "-")
            assert flag in reason._option_string_actions or f"--{name}-" in text, spec.name


@pytest.mark.parametrize("name", REGISTERED)
async def test_contract_answers_a_clip_through_the_reasoner(
    name: str, server: FakeVLMServer, clip: Clip, tmp_path: Path
) -> None:
    from readtheroom.stage2 import ClipContext

    context = ClipContext(synthetic_event(), synthetic_track("facing"), 15.0, (), 0.0, 6.0)  # type: ignore[arg-type]
    cache = ResponseCache(tmp_path / "cache.sqlite")
    if name == "replay":  # it answers only what another backend stored
        await Reasoner(create_backend("heuristic"), cache=cache, k=3).reason(clip, context)
    backend = create_backend(name, **_offline(name, server, cache))
    assert isinstance(backend, VLMBackend) and backend.name == name
    assert isinstance(backend.options_key, str) and isinstance(backend.model, str)
    try:
        result = await Reasoner(backend, cache=cache, k=3).reason(clip, context)
    finally:
        await backend.aclose()
    assert not result.justification.startswith("backend failed"), result.justification
    assert result.action in set(Action) and len(result.analyses) == 3
    assert [c.purpose for c in result.calls].count("analysis") == 3
    assert all(c.text for c in result.calls)
