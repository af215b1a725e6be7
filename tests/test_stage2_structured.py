"""Structured answers and pre-flight checks through the REAL google-genai and openai SDKs
over real HTTP, against the FAKE loopback server answering in free prose (no intent
line) or in JSON under the response schema."""

from __future__ import annotations

import json
import socket
import time
from pathlib import Path
from typing import Any

import pytest
from bench.bench_reader import CORPUS, load_corpus

from loopback_vlm import sdk_backend, use_key
from readtheroom.errors import ConfigError
from readtheroom.records import Action, Clip, Intent, ReasoningStatus
from readtheroom.stage2 import Reasoner
from readtheroom.stage2.structured import render
from readtheroom.stage2.testing.loopback import FakeVLMServer, Fault
from readtheroom.stage2.testing.tracks import synthetic_event, synthetic_track

BACKENDS = ["gemini", "openai"]
KEY = "sk-test-structured"
LABEL = {Intent.INTERACT: "Interact", Intent.NO_INTENT: "Do not interact"}
LABEL[Intent.INCONCLUSIVE] = "Inconclusive"


def _samples() -> list[Any]:
    """Five free-prose replies from the corpus, none with an intent line, mixed intents."""
    picked: dict[Intent, list[Any]] = {i: [] for i in Intent}
    for s in load_corpus(CORPUS / "dev.txt"):
        if "intention" not in s.text.lower() and "{" not in s.text:
            picked[s.label].append(s)
    yes, no, unsure = (picked[i] for i in (Intent.INTERACT, Intent.NO_INTENT, Intent.INCONCLUSIVE))
    return [yes[0], no[0], unsure[0], no[3], yes[5]]


SAMPLES = _samples()
PROSE = [s.text for s in SAMPLES]
JSON = [
    json.dumps({"answer": f"reply {i}: see evidence", "evidence": [{"time": "00:02", "cue": "x"}],
                "intent": LABEL[s.label]})
    for i, s in enumerate(SAMPLES)
]  # fmt: skip


@pytest.fixture(autouse=True)
def _keys(monkeypatch: pytest.MonkeyPatch) -> None:
    use_key(monkeypatch, KEY)


def _asked_schema(req: Any) -> bool:
    if req.protocol == "openai":
        return "response_format" in req.body
    config = req.body.get("generationConfig", {})
    return "responseSchema" in config or "response_schema" in config


def _expected(text: str) -> Intent:
    """The true label of a reply the server sent (prose or rendered JSON)."""
    for s, j in zip(SAMPLES, JSON, strict=True):
        if text == s.text or text == render(j)[0]:
            return s.label
    raise AssertionError(f"not a canned reply: {text[:60]}")


@pytest.mark.parametrize("name", BACKENDS)
@pytest.mark.parametrize("mode", ["on", "off"])
async def test_every_analysis_intent_is_read_right(name: str, mode: str, clip: Clip) -> None:
    with FakeVLMServer(texts={"analysis": PROSE}, structured_texts={"analysis": JSON}) as server:
        backend = sdk_backend(name, server, structured=mode)
        try:
            result = await Reasoner(backend, strategy="critique").reason(clip)
        finally:
            await backend.aclose()
        analyses = [r for r in server.requests if r.purpose == "analysis"]
        assert len(analyses) == 5 and all(_asked_schema(r) is (mode == "on") for r in analyses)
        others = [r for r in server.requests if r.purpose != "analysis"]
        assert not any(_asked_schema(r) for r in others)  # only analyses are structured
    calls = [c for c in result.calls if c.purpose == "analysis"]
    assert [c.structured for c in calls] == [mode == "on"] * 5
    assert list(result.analysis_intents) == [_expected(c.text) for c in calls]
    assert sorted(result.analysis_intents) == sorted(s.label for s in SAMPLES)
    if mode == "on":
        assert all("Overall intention:" in c.text and "Evidence: [00:02]" in c.text for c in calls)


@pytest.mark.parametrize("name", BACKENDS)
async def test_auto_probes_once_and_falls_back_to_text(name: str, clip: Clip) -> None:
    with FakeVLMServer(texts={"analysis": PROSE}, structured=False) as server:
        backend = sdk_backend(name, server)  # structured="auto" is the default
        try:
            await backend.preflight()
            result = await Reasoner(backend, strategy="consistency").reason(clip)
        finally:
            await backend.aclose()
        refused = [r for r in server.requests if _asked_schema(r)]
        assert len(refused) == 1 and refused[0].purpose == "preflight"  # probed once
    assert sorted(result.analysis_intents) == sorted(s.label for s in SAMPLES)
    assert not any(c.structured for c in result.calls)
    assert "structured=auto" in backend.options_key


@pytest.mark.parametrize("name", BACKENDS)
async def test_on_against_a_server_without_schemas_is_a_config_error(name: str, clip: Clip) -> None:
    with FakeVLMServer(structured=False) as server:
        backend = sdk_backend(name, server, structured="on")
        try:
            with pytest.raises(ConfigError, match="--structured auto or off"):
                await Reasoner(backend, strategy="single").reason(clip)
        finally:
            await backend.aclose()


@pytest.mark.parametrize("name", BACKENDS)
async def test_preflight_names_the_fault(name: str) -> None:
    cases: list[tuple[dict[str, Any], dict[str, Any], str]] = [
        ({"api_key": "other-key"}, {}, "refused the credentials"),
        ({"models": ("served-model",)}, {"model": "missing-model"}, r"HTTP 404|does not serve"),
        ({"accept_video": False}, {}, r"refused .*video"),
    ]
    for server_kw, backend_kw, message in cases:
        with FakeVLMServer(**server_kw) as server:
            backend = sdk_backend(name, server, **backend_kw)
            try:
                with pytest.raises(ConfigError, match=message):
                    await backend.preflight()
            finally:
                await backend.aclose()
    with FakeVLMServer(models=("served-model",)) as server:
        backend = sdk_backend(name, server, model="served-model")
        try:
            await backend.preflight()  # all well: no error
        finally:
            await backend.aclose()


@pytest.mark.parametrize("name", BACKENDS)
async def test_a_refused_key_mid_run_stops_the_run(name: str, clip: Clip) -> None:
    with FakeVLMServer(api_key="other-key") as server:
        backend = sdk_backend(name, server)
        try:
            with pytest.raises(ConfigError, match="credentials"):
                await Reasoner(backend, strategy="single").reason(clip)
        finally:
            await backend.aclose()
        assert server.count() == 1  # no retries for a configuration error


def _closed_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@pytest.fixture(scope="module")
def recording(tmp_path_factory: pytest.TempPathFactory) -> Path:
    import av
    import numpy as np

    from readtheroom.formats.keypoints import write_keypoints

    tmp = tmp_path_factory.mktemp("rec")
    video = tmp / "rec.mp4"
    with av.open(str(video), "w") as out:
        s = out.add_stream("libx264", rate=15)
        s.width, s.height, s.pix_fmt = 160, 120, "yuv420p"
        for i in range(60):
            frame = av.VideoFrame.from_ndarray(np.full((120, 160, 3), 90 + i, np.uint8), "rgb24")
            out.mux(s.encode(frame))
        out.mux(s.encode(None))
    write_keypoints(tmp / "kp.parquet", synthetic_track("facing", n_frames=60, x_px=80.0))
    events = [synthetic_event(event_id=f"e{i}", t_start_s=1.0, t_end_s=2.0) for i in (1, 2)]
    (tmp / "ev.jsonl").write_text("".join(json.dumps(e.to_dict()) + "\n" for e in events))
    return video


def _reason(recording: Path, out: Path, vlm: str, url: str, *extra: str) -> list[str]:
    return [
        "reason", str(recording.with_name("ev.jsonl")), "--recording", str(recording),
        "--keypoints", str(recording.with_name("kp.parquet")), "--vlm", vlm,
        "--base-url", url, "--out", str(out), "--k", "3", "--retries", "0", *extra,
    ]  # fmt: skip


@pytest.mark.parametrize("name", BACKENDS)
def test_cli_unreachable_server_exits_2_within_5_s(
    name: str, recording: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    import google.genai
    import openai

    from readtheroom.cli.main import build_parser, main

    # Imports first (the CLI's parser imports scikit-learn, the SDKs are heavy: on a loaded
    # 2-core box that alone can take 20 s); what is timed is the run against the server.
    assert google.genai and openai and build_parser()
    url = f"http://127.0.0.1:{_closed_port()}" + ("/v1" if name == "openai" else "")
    t0 = time.monotonic()
    assert main(_reason(recording, tmp_path / "out", name, url)) == 2
    assert time.monotonic() - t0 < 5.0
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "cannot reach the server" in err[0] and "--base-url" in err[0]
    assert not (tmp_path / "out" / "calls.jsonl").exists()  # nothing ran


def test_cli_every_vlm_call_failed_exits_non_zero(
    recording: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from readtheroom.cli.main import main

    with FakeVLMServer() as server:
        server.fail_next(Fault(), *[Fault(status=503)] * 40)  # the pre-flight passes
        code = main(
            [
                *_reason(recording, tmp_path / "out", "openai", server.openai_base_url),
                *("--structured", "off", "--strategy", "single"),
            ]
        )
    assert code == 1
    rows = [json.loads(x) for x in (tmp_path / "out" / "calls.jsonl").read_text().splitlines()]
    assert [(r["status"], r["failure"], r["action"]) for r in rows] == [
        ("failed", "backend", Action.PROBE.value)
    ] * 2
    assert "every one of the 2 event(s) failed" in capsys.readouterr().out
    assert ReasoningStatus.FAILED.value == "failed"
