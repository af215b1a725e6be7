"""FAKE VLM servers for tests and demos: a real HTTP server on 127.0.0.1 that speaks the
Gemini REST ``generateContent`` protocol and the OpenAI ``chat/completions`` protocol.

No model behind it: replies are canned texts in the paper's formats, chosen by what the
prompt asks for. It is scriptable (a delay per request, queued faults: any status with
any body and content type, e.g. an HTML error page, a stall that never answers,
a dropped or reset connection, a malformed body, a garbage text; or one fault for every
Stage II request from the n-th on, e.g. a key revoked mid-run) and records every
request, so contract tests can run the real SDKs over real sockets. Like a real server
it can refuse what it does not offer: a response schema (``structured=False``: HTTP 400),
video input (``accept_video=False``), a wrong key (``api_key``: 401) or an unknown model
(``models``: 404); ``GET /v1/models`` and ``GET /v1beta/models/<name>`` list and look up
models for pre-flight checks. A request with a response schema is answered from
``structured_texts`` (JSON) when given.

    with FakeVLMServer(delay_s=0.5) as server:
        create_backend("gemini", base_url=server.url)
        create_backend("openai", base_url=server.openai_base_url)
"""

from __future__ import annotations

import contextlib
import itertools
import json
import math
import select
import socket
import struct
import threading
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from email.utils import formatdate
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from typing import Any

FAKE_ANALYSIS = (
    "Answer: The person's body language shows a clear turn of the head toward the camera "
    "and an open posture, showing interest in interacting with the robot.\n"
    "Evidence: [00:01] turns the head toward the camera as the box turns green\n"
    "Evidence: [00:03] holds the gaze on the robot for about two seconds\n"
    "Overall intention: Interact"
)
FAKE_SYNTHESIS = (
    "vote_summary:\n  - behavior: turns the head toward the camera\n    votes: 5/5\n"
    "    time: 00:01\n    decision: include(4+/5)\ncontradictions:\n"
    "Final log (Majority Vote):\n  - [00:01] turns the head toward the camera (votes: 5/5)\n"
    "Overall intention: Interact (votes: 5/5)"
)
FAKE_CONTRADICTIONS = "contradictions: []"
FAKE_CRITIQUE = (
    "contradictions:\nFinal log (Verification):\n - [00:01] turns the head toward the camera\n"
    "Overall intention: Interact (rationale: sustained gaze toward the robot)"
)
FAKE_ACTION = "Approach to interact. The person turned toward the robot and held the gaze."
FAKE_TEXTS: dict[str, tuple[str, ...]] = {
    "analysis": (FAKE_ANALYSIS,),
    "synthesis": (FAKE_SYNTHESIS,),
    "contradictions": (FAKE_CONTRADICTIONS,),
    "critique": (FAKE_CRITIQUE,),
    "action": (FAKE_ACTION,),
    "preflight": ("OK",),
}


#: how often the serving thread looks for ``stop()``: the time a test's teardown waits
#: (socketserver's default of 0.5 s cost each test half a second)
SHUTDOWN_POLL_S = 0.02


def purpose_of(prompt: str) -> str:
    """Which Stage II prompt this is, from its wording (paper prompt set); the backends'
    pre-flight probes are ``preflight``."""
    if prompt.strip() in ("Reply OK.", "Reply with an empty analysis."):
        return "preflight"
    if "Majority Vote Synthesizer" in prompt:
        return "synthesis"
    if "ROLE: Verifier" in prompt:
        return "critique"
    if "extract all contradictions" in prompt:
        return "contradictions"
    if "appropriate robot action" in prompt:
        return "action"
    return "analysis"


@dataclass(frozen=True, slots=True)
class Fault:
    """What the next request gets instead of a normal reply."""

    status: int = 200
    #: ``math.inf``: never answer; the request is held until the client hangs up (its
    #: timeout), so a timeout test need not guess how long the client waits
    delay_s: float = 0.0
    body: bytes | None = None  # raw body, e.g. b"{not json" (with any status)
    text: str | None = None  # a reply text, e.g. one the parser cannot read
    drop: bool = False  # close the connection without answering
    reset: bool = False  # abort the connection (TCP RST) without answering
    retry_after: str | None = None  # a Retry-After header with the error status
    #: a Retry-After HTTP-date this many seconds after the request reached the server
    #: (dated by the server: a date fixed before the request was sent may be past when it
    #: arrives, on a loaded machine)
    retry_after_date_in_s: float | None = None
    content_type: str = "application/json"  # e.g. "text/html" for a proxy's error page


@dataclass(frozen=True, slots=True)
class RecordedRequest:
    protocol: str  # "gemini" | "openai"
    path: str
    headers: dict[str, str]
    body: dict[str, Any]
    purpose: str
    t_s: float

    @property
    def prompt(self) -> str:
        return _prompt(self.protocol, self.body)


def _prompt(protocol: str, body: Mapping[str, Any]) -> str:
    texts: list[str] = []
    if protocol == "gemini":
        for content in body.get("contents", []):
            texts += [p["text"] for p in content.get("parts", []) if "text" in p]
    else:
        for msg in body.get("messages", []):
            content = msg.get("content")
            if isinstance(content, str):
                texts.append(content)
            else:
                texts += [p["text"] for p in content if p.get("type") == "text"]
    return "\n".join(texts)


def _error(code: int, message: str) -> bytes:
    status = {400: "INVALID_ARGUMENT", 401: "UNAUTHENTICATED", 404: "NOT_FOUND"}.get(code, "")
    return json.dumps({"error": {"code": code, "message": message, "status": status}}).encode()


def _model_of(protocol: str, path: str, body: Mapping[str, Any]) -> str:
    if protocol == "openai":
        return str(body.get("model", ""))
    return path.split("/models/", 1)[-1].split(":", 1)[0]


def _asks_schema(protocol: str, body: Mapping[str, Any]) -> bool:
    if protocol == "openai":
        return "response_format" in body or "format" in body
    config = body.get("generationConfig", {})
    return any(k in config for k in ("responseSchema", "responseJsonSchema", "response_schema"))


def _has_video(protocol: str, body: Mapping[str, Any]) -> bool:
    raw = json.dumps(body)
    if protocol == "openai":
        return '"video_url"' in raw
    return '"video/' in raw


@dataclass
class FakeVLMServer:
    """FAKE: see the module docstring. ``texts`` overrides the canned replies per purpose
    (each list is cycled); ``delay_s`` delays every reply; ``max_n`` caps the samples per
    reply (1: a server that ignores ``n`` / ``candidateCount``, like Ollama)."""

    delay_s: float = 0.0
    max_n: int | None = None
    texts: Mapping[str, Sequence[str]] = field(default_factory=dict)
    requests: list[RecordedRequest] = field(default_factory=list)
    structured_texts: Mapping[str, Sequence[str]] = field(default_factory=dict)
    structured: bool = True  # honours response_format / responseSchema
    accept_video: bool = True
    models: tuple[str, ...] | None = None  # None: any model name is served
    api_key: str | None = None  # None: any key

    def __post_init__(self) -> None:
        self._lock = threading.Lock()
        self._faults: list[Fault] = []
        # (Stage II requests answered first, the last one faulted or None, the fault)
        self._from: tuple[int, int | None, Fault] | None = None
        self._answered = 0  # Stage II requests (not pre-flight probes) seen so far
        merged = {**FAKE_TEXTS, **{k: tuple(v) for k, v in self.texts.items()}}
        self._cycles = {k: itertools.cycle(v) for k, v in merged.items()}
        self._json_cycles = {k: itertools.cycle(tuple(v)) for k, v in self.structured_texts.items()}
        self._retry_after: dict[int, str] = {}  # per handler thread: the header to send
        self._content_type: dict[int, str] = {}  # per handler thread, when not JSON
        self._httpd: ThreadingHTTPServer | None = None
        self._thread: threading.Thread | None = None
        self._stopping = threading.Event()  # releases the requests held unanswered

    # --- scripting --------------------------------------------------------------
    def fail_next(self, *faults: Fault) -> None:
        """Queue faults; each request takes the next one (then normal replies resume)."""
        with self._lock:
            self._faults.extend(faults)

    def fail_from(self, fault: Fault, *, after: int = 0, times: int | None = None) -> None:
        """Answer the next ``after`` Stage II requests normally, then give ``fault`` to
        the ``times`` after them (``None``: every one; pre-flight probes are always
        answered): a key revoked mid-run, a server that goes down and stays down.
        ``times=0`` ends an earlier ``fail_from``."""
        with self._lock:
            start = self._answered + after
            self._from = (start, None if times is None else start + times, fault)

    def count(self, purpose: str | None = None) -> int:
        with self._lock:
            return sum(purpose is None or r.purpose == purpose for r in self.requests)

    @property
    def url(self) -> str:
        assert self._httpd is not None, "start the server first"
        host, port = self._httpd.server_address[:2]
        return f"http://{host!s}:{port}"

    @property
    def openai_base_url(self) -> str:
        return self.url + "/v1"

    # --- serving ----------------------------------------------------------------
    def _next(self, purpose: str, structured: bool = False) -> tuple[Fault | None, str]:
        with self._lock:
            fault = self._faults.pop(0) if self._faults else None
            if purpose != "preflight":
                self._answered += 1
                if fault is None and self._from is not None:
                    start, end, scripted = self._from
                    if self._answered > start and (end is None or self._answered <= end):
                        fault = scripted
            if structured and purpose in self._json_cycles:
                return fault, next(self._json_cycles[purpose])
            return fault, next(self._cycles[purpose])

    def _refusal(
        self, protocol: str, path: str, headers: dict[str, str], body: Mapping[str, Any]
    ) -> tuple[int, str] | None:
        """What a real server would refuse before answering: key, model, schema, video."""
        if self.api_key is not None:
            given = headers.get("x-goog-api-key") or headers.get("authorization", "")
            if given.removeprefix("Bearer ") != self.api_key:
                return 401, "API key not valid"
        model = _model_of(protocol, path, body)
        if self.models is not None and model not in self.models:
            return 404, f"model {model} not found"
        if not self.structured and _asks_schema(protocol, body):
            return 400, "response_format / responseSchema is not supported"
        if not self.accept_video and _has_video(protocol, body):
            return 400, "video input is not supported by this model"
        return None

    def handle_get(self, path: str, headers: dict[str, str]) -> tuple[int, bytes]:
        """``GET /v1/models`` (OpenAI) and ``GET /v1beta/models/<name>`` (Gemini)."""
        refused = self._refusal("get", path, headers, {})
        if refused is not None and refused[0] == 401:
            return 401, _error(401, refused[1])
        names = self.models or ()  # serving any model: an empty list, nothing to check
        if path.rstrip("/").endswith("/v1/models"):
            data = [{"id": m, "object": "model", "owned_by": "fake"} for m in names]
            return 200, json.dumps({"object": "list", "data": data}).encode()
        name = path.split("?")[0].rsplit("/models/", 1)[-1]
        if self.models is not None and name.removeprefix("models/") not in self.models:
            return 404, _error(404, f"models/{name} is not found")
        reply = {"name": f"models/{name}", "supportedGenerationMethods": ["generateContent"]}
        return 200, json.dumps(reply).encode()

    def _cap(self, n: int) -> int:
        return n if self.max_n is None else min(n, self.max_n)

    def handle(
        self, protocol: str, path: str, headers: dict[str, str], raw: bytes
    ) -> tuple[int, bytes, float]:
        try:
            body = json.loads(raw or b"{}")
        except json.JSONDecodeError:
            return 400, b'{"error": {"code": 400, "message": "bad JSON"}}', 0.0
        prompt = _prompt(protocol, body)
        purpose = purpose_of(prompt)
        with self._lock:
            self.requests.append(
                RecordedRequest(protocol, path, headers, body, purpose, time.monotonic())
            )
        arrived_unix_s = time.time()  # after t_s: a date from it is no earlier than t_s
        refused = self._refusal(protocol, path, headers, body)
        if refused is not None:
            return refused[0], _error(*refused), self.delay_s
        fault, text = self._next(purpose, _asks_schema(protocol, body))
        delay = self.delay_s + (fault.delay_s if fault else 0.0)
        if fault is not None and (fault.drop or fault.reset):
            return (-1 if fault.reset else 0), b"", delay
        if fault is not None and fault.content_type != "application/json":
            with self._lock:
                self._content_type[threading.get_ident()] = fault.content_type
        if fault is not None and fault.status != 200:
            retry_after = fault.retry_after
            if fault.retry_after_date_in_s is not None:
                retry_after = formatdate(arrived_unix_s + fault.retry_after_date_in_s, usegmt=True)
            if retry_after is not None:
                with self._lock:
                    self._retry_after[threading.get_ident()] = retry_after
            msg = {
                "error": {"code": fault.status, "message": "fake fault", "status": "UNAVAILABLE"}
            }
            return fault.status, fault.body or json.dumps(msg).encode(), delay
        if fault is not None and fault.body is not None:
            return 200, fault.body, delay
        if fault is not None and fault.text is not None:
            text = fault.text
        tokens_in = len(prompt.split()) + (
            1000 if "inlineData" in str(body)[:2000] or "_url" in str(body)[:4000] else 0
        )
        if protocol == "gemini":
            n = self._cap(int(body.get("generationConfig", {}).get("candidateCount", 1) or 1))
            texts = [text] + [next(self._cycles[purpose]) for _ in range(n - 1)]
            reply: dict[str, Any] = {
                "candidates": [
                    {
                        "content": {"role": "model", "parts": [{"text": t}]},
                        "finishReason": "STOP",
                        "index": i,
                    }
                    for i, t in enumerate(texts)
                ],
                "usageMetadata": {
                    "promptTokenCount": tokens_in,
                    "candidatesTokenCount": sum(len(t.split()) for t in texts),
                    "totalTokenCount": tokens_in + sum(len(t.split()) for t in texts),
                },
                "modelVersion": "fake-gemini",
            }
        else:
            n = self._cap(int(body.get("n", 1) or 1))
            texts = [text] + [next(self._cycles[purpose]) for _ in range(n - 1)]
            out_tokens = sum(len(t.split()) for t in texts)
            reply = {
                "id": f"chatcmpl-fake{len(self.requests)}",
                "object": "chat.completion",
                "created": int(time.time()),
                "model": str(body.get("model", "fake")),
                "choices": [
                    {
                        "index": i,
                        "message": {"role": "assistant", "content": t},
                        "finish_reason": "stop",
                    }
                    for i, t in enumerate(texts)
                ],
                "usage": {
                    "prompt_tokens": tokens_in,
                    "completion_tokens": out_tokens,
                    "total_tokens": tokens_in + out_tokens,
                },
            }
        return 200, json.dumps(reply).encode(), delay

    def start(self) -> FakeVLMServer:
        server = self

        class Handler(BaseHTTPRequestHandler):
            protocol_version = "HTTP/1.1"

            def log_message(self, format: str, *args: Any) -> None:
                return None  # tests stay quiet

            def _hold_until_hung_up(self) -> None:
                self.close_connection = True
                with contextlib.suppress(OSError):  # a reset is a client gone too
                    while not server._stopping.is_set():
                        readable, _, _ = select.select([self.connection], [], [], 0.1)
                        if readable and not self.connection.recv(65536):
                            return  # the client gave up

            def do_GET(self) -> None:
                headers = {k.lower(): v for k, v in self.headers.items()}
                status, body = server.handle_get(self.path, headers)
                self.send_response(status)
                self.send_header("content-type", "application/json")
                self.send_header("content-length", str(len(body)))
                self.end_headers()
                self.wfile.write(body)

            def do_POST(self) -> None:
                length = int(self.headers.get("content-length", 0))
                raw = self.rfile.read(length)
                protocol = "openai" if "/chat/completions" in self.path else "gemini"
                if protocol == "gemini" and ":generateContent" not in self.path:
                    status, body, delay = (
                        404,
                        b'{"error": {"code": 404, "message": "unknown path"}}',
                        0.0,
                    )
                else:
                    headers = {k.lower(): v for k, v in self.headers.items()}
                    status, body, delay = server.handle(protocol, self.path, headers, raw)
                if delay == math.inf:
                    self._hold_until_hung_up()
                    return
                if delay:
                    time.sleep(delay)
                if status == 0:
                    self.close_connection = True
                    return
                if status == -1:  # SO_LINGER 0: close() sends RST, not FIN
                    self.close_connection = True
                    linger = struct.pack("ii", 1, 0)
                    self.connection.setsockopt(socket.SOL_SOCKET, socket.SO_LINGER, linger)
                    self.connection.close()
                    return
                with server._lock:
                    retry_after = server._retry_after.pop(threading.get_ident(), None)
                    content_type = server._content_type.pop(
                        threading.get_ident(), "application/json"
                    )
                try:
                    self.send_response(status)
                    self.send_header("content-type", content_type)
                    self.send_header("content-length", str(len(body)))
                    if retry_after is not None:
                        self.send_header("retry-after", retry_after)
                    self.end_headers()
                    self.wfile.write(body)
                except (BrokenPipeError, ConnectionResetError):
                    pass  # the client gave up (a timeout test)

        self._stopping.clear()
        self._httpd = ThreadingHTTPServer(("127.0.0.1", 0), Handler)
        self._httpd.daemon_threads = True
        self._thread = threading.Thread(
            target=self._httpd.serve_forever,
            kwargs={"poll_interval": SHUTDOWN_POLL_S},
            name="fake-vlm",
            daemon=True,
        )
        self._thread.start()
        return self

    def stop(self) -> None:
        self._stopping.set()
        if self._httpd is not None:
            self._httpd.shutdown()
            self._httpd.server_close()
            self._httpd = None

    def __enter__(self) -> FakeVLMServer:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()
