"""VLM faults (issue 16): the REAL openai and google-genai SDKs over real HTTP to the FAKE
loopback server, through the `reason` and `run` CLIs (``main(argv)`` in process).

One table, ``FAULTS``, lists what a server can do wrong and what it must lead to; every
row runs for both SDKs, so a new fault gets both for free:

- ``fatal`` (a refused key, an unknown model, a quota used up): exit 2 at the first one,
  one line on stderr naming the backend and model and the fix, no traceback, no row per
  event (the second event is never asked);
- ``transient`` (429, 5xx, a reset or dropped connection, a timeout): retried (one retry
  here), then that event is Probe with status ``failed``; a run where every call failed
  exits 1; a single fault is retried away and the event answered;
- ``unreadable`` (bad JSON, no choices / candidates, an HTML page where a reply should
  be): asked once more, then Probe with status ``failed``; never cached as an answer.

Retries and waits are shortened by the backends' own options, so no case sleeps much
more than a second. The stall never answers, so the client's timeout need not be short:
healthy replies race it, and on a loaded machine they take far longer than on a quiet one.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import av
import pytest

from loopback_vlm import STALL_TIMEOUT_S, use_key
from readtheroom.atomic import read_jsonl
from readtheroom.cli.main import main
from readtheroom.formats.keypoints import write_keypoints
from readtheroom.records import PreambleEvent, TriggerKind
from readtheroom.stage2.testing.loopback import FakeVLMServer, Fault
from readtheroom.stage2.testing.tracks import synthetic_frames, synthetic_track

SDKS = ("openai", "gemini")
MODEL = {"openai": "fake-vl-7b", "gemini": "gemini-2.5-flash"}
KEY = "sk-test-faults-DO-NOT-LEAK"
FPS = 15.0
N_FRAMES = 75  # 5 s: one person walking from 3 m to 0.8 m (one proxemic event in `run`)
SIZE = (120, 160)  # small frames: cutting clips is most of a case's time
FAST = ["--k", "1", "--retries", "1", "--retry-initial-delay-s", "0.01"]

HTML_PAGE = b"<html><head><title>502 Bad Gateway</title></head><body>nginx</body></html>"
OPENAI_QUOTA = json.dumps(
    {
        "error": {
            "message": "You exceeded your current quota, please check your plan and billing "
            "details. For more information on this error, read the docs: "
            "https://platform.openai.com/docs/guides/error-codes/api-errors.",
            "type": "insufficient_quota",
            "param": None,
            "code": "insufficient_quota",
        }
    }
).encode()
GEMINI_QUOTA = json.dumps(
    {
        "error": {
            "code": 429,
            "message": "You exceeded your current quota, please check your plan and billing "
            "details. For more information on this error, head to: "
            "https://ai.google.dev/gemini-api/docs/rate-limits.",
            "status": "RESOURCE_EXHAUSTED",
            "details": [
                {
                    "@type": "type.googleapis.com/google.rpc.QuotaFailure",
                    "violations": [
                        {
                            "quotaMetric": "generativelanguage.googleapis.com/"
                            "generate_content_free_tier_requests",
                            "quotaId": "GenerateRequestsPerDayPerProjectPerModel-FreeTier",
                        }
                    ],
                }
            ],
        }
    }
).encode()
RATE_LIMITED = json.dumps(
    {"error": {"code": 429, "message": "Rate limit reached", "status": "RESOURCE_EXHAUSTED"}}
).encode()
KEY_INVALID = json.dumps(
    {"error": {"code": 400, "message": "API key not valid. Please pass a valid API key."}}
).encode()
NO_CHOICES = json.dumps(
    {"id": "c1", "object": "chat.completion", "created": 0, "model": "m", "choices": []}
).encode()
BLOCKED = json.dumps({"promptFeedback": {"blockReason": "SAFETY"}}).encode()


@dataclass(frozen=True)
class FaultCase:
    """One way a server can fail (per protocol where the bodies differ) and its class."""

    name: str
    kind: str  # "fatal" | "transient" | "unreadable"
    openai: Fault
    gemini: Fault
    says: str = ""  # for fatal ones: what the one line must say
    flags: tuple[str, ...] = ()  # e.g. a short --timeout-s for the stall

    def fault(self, sdk: str) -> Fault:
        return self.openai if sdk == "openai" else self.gemini


def both(name: str, kind: str, fault: Fault, says: str = "", *flags: str) -> FaultCase:
    return FaultCase(name, kind, fault, fault, says, flags)


FAULTS = (
    both("401", "fatal", Fault(status=401), "refused the credentials (HTTP 401)"),
    both("403", "fatal", Fault(status=403), "refused the credentials (HTTP 403)"),
    both("400-key-not-valid", "fatal", Fault(status=400, body=KEY_INVALID), "credentials"),
    both("404", "fatal", Fault(status=404), "HTTP 404, no such model"),
    FaultCase(
        "429-quota-used-up",
        "fatal",
        Fault(status=429, body=OPENAI_QUOTA),
        Fault(status=429, body=GEMINI_QUOTA),
        "quota of this key is used up",
    ),
    both("html-403", "fatal", Fault(status=403, body=HTML_PAGE, content_type="text/html"), "403"),
    both("429-retry-after", "transient", Fault(status=429, body=RATE_LIMITED, retry_after="0.2")),
    both("500", "transient", Fault(status=500)),
    both("502", "transient", Fault(status=502)),
    both("503", "transient", Fault(status=503)),
    both("html-502", "transient", Fault(status=502, body=HTML_PAGE, content_type="text/html")),
    both("reset", "transient", Fault(reset=True)),
    both("dropped", "transient", Fault(drop=True)),
    both("timeout", "transient", Fault(delay_s=math.inf), "", "--timeout-s", str(STALL_TIMEOUT_S)),
    both("malformed-json", "unreadable", Fault(body=b'{"choices": [ {not json')),
    FaultCase("empty-choices", "unreadable", Fault(body=NO_CHOICES), Fault(body=BLOCKED)),
    both("html-200", "unreadable", Fault(body=HTML_PAGE, content_type="text/html")),
)


def cases(keep: Any = lambda case: True) -> list[Any]:
    return [
        pytest.param(sdk, case, id=f"{sdk}-{case.name}")
        for case in FAULTS
        if keep(case)
        for sdk in SDKS
    ]


CASES = cases()
RECOVERABLE = cases(lambda case: case.kind != "fatal")
#: `run` shares the backends and the reasoner with `reason`: one of each way to fail
#: is enough to check the engine's side (stop, Probe, exit code, resume)
VIA_RUN = cases(
    lambda case: (
        case.name
        in {"401", "429-quota-used-up", "503", "reset", "timeout", "empty-choices", "html-200"}
    )
)


# -- fixtures --------------------------------------------------------------------------


@pytest.fixture(scope="module")
def recording(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """A 5 s video, its keypoints, and events files with one and with two events."""
    root = tmp_path_factory.mktemp("vlm_faults")
    video = root / "rec" / "clip.mp4"
    video.parent.mkdir()
    with av.open(str(video), "w") as out:
        stream = out.add_stream("libx264", rate=int(FPS))
        stream.height, stream.width = SIZE
        stream.pix_fmt = "yuv420p"
        for frame in synthetic_frames(N_FRAMES, fps=FPS, size=SIZE):
            out.mux(stream.encode(av.VideoFrame.from_ndarray(frame.rgb, format="rgb24")))
        out.mux(stream.encode(None))
    track = synthetic_track("facing", n_frames=N_FRAMES, fps=FPS, x_px=80, distance_m=(3.0, 0.8))
    write_keypoints(root / "keypoints.parquet", track)
    events = [
        PreambleEvent("ev1", 1, TriggerKind.GAZE, 1.0, 2.0, 2.0, 0.9),
        PreambleEvent("ev2", 1, TriggerKind.PROXEMIC, 3.0, 4.0, 3.0, 1.0),
    ]
    for name, some in (("one.jsonl", events[:1]), ("two.jsonl", events)):
        (root / name).write_text("".join(json.dumps(e.to_dict()) + "\n" for e in some))
    return {
        "video": video,
        "keypoints": root / "keypoints.parquet",
        "events": root / "one.jsonl",
        "two_events": root / "two.jsonl",
    }


@pytest.fixture(autouse=True)
def _keys(monkeypatch: pytest.MonkeyPatch) -> None:
    use_key(monkeypatch, KEY)


@dataclass(frozen=True)
class Cli:
    """One case's world: the recording, the FAKE server, a fresh output folder. Runs
    ``reason`` or ``run`` against them in process: (exit code, stdout, stderr)."""

    rec: dict[str, Path]
    server: FakeVLMServer
    out: Path
    capsys: pytest.CaptureFixture[str]

    def reason(self, sdk: str, *flags: str, events: str = "events") -> tuple[int, str, str]:
        return self._main(reason_argv(self.rec, self.out, sdk, self.server, *flags, events=events))

    def run(self, sdk: str, *flags: str, target: Path | None = None) -> tuple[int, str, str]:
        video = self.rec["video"] if target is None else target
        return self._main(run_argv(video, self.rec, self.out, sdk, self.server, *flags))

    def _main(self, argv: list[str]) -> tuple[int, str, str]:
        code = main(argv)
        captured = self.capsys.readouterr()
        return code, captured.out, captured.err


@pytest.fixture
def cli(
    recording: dict[str, Path],
    server: FakeVLMServer,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
) -> Cli:
    return Cli(recording, server, tmp_path / "out", capsys)


def vlm_args(sdk: str, server: FakeVLMServer, flags: tuple[str, ...]) -> list[str]:
    url = server.openai_base_url if sdk == "openai" else server.url
    return ["--vlm", sdk, "--base-url", url, "--vlm-model", MODEL[sdk], *FAST, *flags]


def reason_argv(
    rec: dict[str, Path],
    out: Path,
    sdk: str,
    server: FakeVLMServer,
    *flags: str,
    events: str = "events",
) -> list[str]:
    argv = ["reason", str(rec[events]), "--recording", str(rec["video"])]
    argv += ["--keypoints", str(rec["keypoints"]), "--out", str(out)]
    return [*argv, *vlm_args(sdk, server, flags)]


def run_argv(
    target: Path, rec: dict[str, Path], out: Path, sdk: str, server: Any, *flags: str
) -> list[str]:
    argv = ["run", str(target), "--keypoints", str(rec["keypoints"]), "--detector", "geometric"]
    return [*argv, "--out", str(out), "--no-progress", *vlm_args(sdk, server, flags)]


def assert_one_fatal_line(err: str, sdk: str, says: str) -> None:
    """One error line; `run` says what it starts on (one line) before the error."""
    lines = [line for line in err.strip().splitlines() if "; detector " not in line]
    assert len(lines) == 1, lines
    line = lines[0]
    assert f"{sdk} {MODEL[sdk]}" in line and says in line, line
    assert "Traceback" not in line and KEY not in line
    assert "--api-key-file" in line or "--model" in line  # the fix


def no_secret_in(folder: Path) -> None:
    for path in folder.rglob("*"):
        if path.is_file():
            assert KEY.encode() not in path.read_bytes(), path


# -- the table, through `reason` -------------------------------------------------------


@pytest.mark.parametrize(("sdk", "case"), CASES)
def test_every_call_faulty_through_reason(sdk: str, case: FaultCase, cli: Cli) -> None:
    """Every Stage II request gets the fault (the pre-flight passed)."""
    cli.server.fail_from(case.fault(sdk))
    code, out, err = cli.reason(sdk, *case.flags)
    analyses = cli.server.count("analysis")
    if case.kind == "fatal":
        assert code == 2
        assert_one_fatal_line(err, sdk, case.says)
        assert analyses == 1  # stopped at the first request: no retry
        calls = cli.out / "calls.jsonl"
        assert (read_jsonl(calls) if calls.exists() else []) == []  # no Probe for the event
    else:
        assert code == 1 and "Traceback" not in err
        assert "every one of the 1 event(s) failed" in out
        rows = read_jsonl(cli.out / "calls.jsonl")
        assert [r["event"]["event_id"] for r in rows] == ["ev1"]
        assert rows[0]["action"] == "probe" and rows[0]["status"] == "failed"
        assert analyses == 2  # the one sample: asked, then asked again once
        if case.name == "429-retry-after":
            first = [r.t_s for r in cli.server.requests if r.purpose == "analysis"][:2]
            assert first[1] - first[0] >= 0.2  # the server's Retry-After, not the 0.01 s backoff
    no_secret_in(cli.out)


@pytest.mark.parametrize(("sdk", "case"), RECOVERABLE)
def test_one_faulty_call_through_reason(sdk: str, case: FaultCase, cli: Cli) -> None:
    """Only the first Stage II request gets the fault: a transient or unreadable one is
    asked again and the event answered (a fatal one stops at the first request, as above)."""
    cli.server.fail_from(case.fault(sdk), times=1)
    code, out, err = cli.reason(sdk, *case.flags)
    assert code == 0, (out, err)
    rows = read_jsonl(cli.out / "calls.jsonl")
    assert [(r["status"], r["action"]) for r in rows] == [("answered", "approach")]
    assert cli.server.count("analysis") == 2  # the faulty one, then the answer


# -- the table, through `run` ----------------------------------------------------------


@pytest.mark.parametrize(("sdk", "case"), VIA_RUN)
def test_every_call_faulty_through_run(sdk: str, case: FaultCase, cli: Cli) -> None:
    cli.server.fail_from(case.fault(sdk))
    code, _, err = cli.run(sdk, *case.flags)
    if case.kind == "fatal":
        assert code == 2
        assert_one_fatal_line(err, sdk, case.says)
        assert not (cli.out / "summary.json").exists()  # not marked done: a rerun runs it
    else:
        assert code == 1
        assert "every one of the 1 Stage II call(s) failed" in err
        rows = read_jsonl(cli.out / "calls.jsonl")
        assert len(rows) == 1 and rows[0]["action"] == "probe" and rows[0]["status"] == "failed"
        assert json.loads((cli.out / "summary.json").read_text())["failed_calls"] == 1
        # a rerun against a healthy server asks again (failed calls are not "done")
        cli.server.fail_from(Fault(), times=0)
        assert cli.run(sdk, *case.flags)[0] == 0
        rows = read_jsonl(cli.out / "calls.jsonl")
        assert rows[0]["status"] == "answered" and rows[0]["action"] == "approach"
    no_secret_in(cli.out)


# -- a key revoked mid-run -------------------------------------------------------------


@pytest.mark.parametrize("sdk", SDKS)
def test_key_revoked_mid_reason_stops_and_resumes(sdk: str, cli: Cli) -> None:
    # K=1, consistency: an event is analysis, synthesis, action (3 requests)
    cli.server.fail_from(Fault(status=401), after=3)
    code, _, err = cli.reason(sdk, events="two_events")
    assert code == 2
    assert_one_fatal_line(err, sdk, "refused the credentials (HTTP 401)")
    rows = read_jsonl(cli.out / "calls.jsonl")
    assert [(r["event"]["event_id"], r["status"]) for r in rows] == [("ev1", "answered")]

    cli.server.fail_from(Fault(), times=0)  # the key is valid again
    before = cli.server.count()
    code, out, _ = cli.reason(sdk, events="two_events")
    assert code == 0 and "skipped 1 already done" in out
    rows = read_jsonl(cli.out / "calls.jsonl")
    assert [r["event"]["event_id"] for r in rows] == ["ev1", "ev2"]
    assert all(r["status"] == "answered" for r in rows)
    assert cli.server.count() - before <= 3 + 3  # pre-flight probes + ev2's three requests


@pytest.mark.parametrize("sdk", SDKS)
def test_key_revoked_mid_run_stops_the_batch_and_resumes(
    sdk: str, cli: Cli, tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    """A batch of two recordings; the key is refused after the first one's three calls:
    exit 2 and one line, the first recording's outputs kept, the rerun resumes it."""
    folder = tmp_path / "recs"
    folder.mkdir()
    for name in ("a.mp4", "b.mp4"):
        (folder / name).write_bytes(cli.rec["video"].read_bytes())
    cli.server.fail_from(Fault(status=401), after=3)
    code, _, err = cli.run(sdk, target=folder)
    assert code == 2
    assert_one_fatal_line(err, sdk, "refused the credentials (HTTP 401)")
    a, b = cli.out / "a", cli.out / "b"
    assert (a / "summary.json").is_file() and not (b / "summary.json").exists()
    kept = (a / "calls.jsonl").read_bytes()
    assert [r["status"] for r in read_jsonl(a / "calls.jsonl")] == ["answered"]
    # the engine cancelled what was in flight: asyncio reported no task left pending
    assert not [r for r in caplog.records if r.name == "asyncio" and r.levelname == "ERROR"]

    cli.server.fail_from(Fault(), times=0)
    code, out, _ = cli.run(sdk, target=folder)
    assert code == 0 and "1 resumed" in out
    assert (a / "calls.jsonl").read_bytes() == kept
    assert [r["status"] for r in read_jsonl(b / "calls.jsonl")] == ["answered"]


@pytest.mark.parametrize("sdk", SDKS)
def test_key_revoked_mid_recording_keeps_the_answers_got(sdk: str, cli: Cli) -> None:
    """Refused after the analysis, inside the one recording's Stage II call: exit 2; the
    analysis already answered is in the cache, so the rerun does not ask for it again."""
    cli.server.fail_from(Fault(status=401), after=1)
    code, _, err = cli.run(sdk)
    assert code == 2
    assert_one_fatal_line(err, sdk, "refused the credentials (HTTP 401)")
    assert not (cli.out / "summary.json").exists()
    cli.server.fail_from(Fault(), times=0)
    analyses = cli.server.count("analysis")
    assert cli.run(sdk)[0] == 0
    assert cli.server.count("analysis") == analyses  # from the cache
    assert [r["status"] for r in read_jsonl(cli.out / "calls.jsonl")] == ["answered"]
