"""What the tests of the real SDKs against the FAKE loopback server share: the
environment both SDKs read (cleared, then one key for both), and a backend of either
SDK pointed at a server, with a short backoff. The server and the clip sent to it are
fixtures of conftest.py (``server``, ``clip``)."""

from __future__ import annotations

from typing import Any

import pytest

from readtheroom.stage2 import create_backend
from readtheroom.stage2.testing.loopback import FakeVLMServer

# What the genai and openai SDKs (and our backends) read from the environment.
SDK_ENV = (
    "GOOGLE_API_KEY",
    "GEMINI_API_KEY",
    "OPENAI_API_KEY",
    "GOOGLE_GEMINI_BASE_URL",
    "OPENAI_BASE_URL",
)
# A backoff far shorter than any wait a test measures (a Retry-After, a timeout).
FAST = {"retry_initial_delay_s": 0.01}
#: The client's timeout against a stall that never answers (``Fault(delay_s=math.inf)``):
#: each stalled attempt waits this long, and every healthy reply of the test must come
#: within it, so it is generous for a loaded machine (a fixed-length stall and a
#: sub-second timeout failed there: a healthy reply took longer than the timeout).
STALL_TIMEOUT_S = 2.0


def use_key(monkeypatch: pytest.MonkeyPatch, key: str) -> None:
    """Only ``key``, for both SDKs: nothing of the machine's own environment leaks in."""
    for var in SDK_ENV:
        monkeypatch.delenv(var, raising=False)
    monkeypatch.setenv("GEMINI_API_KEY", key)
    monkeypatch.setenv("OPENAI_API_KEY", key)


def sdk_backend(name: str, server: FakeVLMServer, **options: Any) -> Any:
    """The ``gemini`` or ``openai`` backend talking to ``server``; ``options`` may
    override the fast backoff."""
    url = server.url if name == "gemini" else server.openai_base_url
    return create_backend(name, base_url=url, **{**FAST, **options})
