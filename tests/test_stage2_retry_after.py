"""``Retry-After`` on 429 / 503: both SDKs over the FAKE loopback server wait what the
server asks (seconds or an HTTP-date), never longer than ``retry_after_max_s``."""

from __future__ import annotations

from email.utils import formatdate
from typing import Any

import pytest

from loopback_vlm import sdk_backend, use_key
from readtheroom.records import Action, Clip
from readtheroom.stage2 import Reasoner
from readtheroom.stage2.backends.base import RetryPolicy, retry_after_s
from readtheroom.stage2.testing.loopback import FakeVLMServer, Fault

BACKENDS = ("gemini", "openai")


@pytest.fixture(autouse=True)
def _keys(monkeypatch: pytest.MonkeyPatch) -> None:
    use_key(monkeypatch, "test-key")


async def gap_after_fault(name: str, server: FakeVLMServer, clip: Clip, **kw: Any) -> float:
    # a backoff far shorter than any Retry-After below, so only the header explains a wait
    backend = sdk_backend(name, server, **kw)
    try:
        result = await Reasoner(backend, strategy="single").reason(clip)
    finally:
        await backend.aclose()
    assert result.action is Action.APPROACH  # the retry got the answer
    first, second = server.requests[0], server.requests[1]
    return second.t_s - first.t_s


@pytest.mark.parametrize("name", BACKENDS)
@pytest.mark.parametrize("status", [429, 503])
async def test_retry_after_seconds_is_waited(
    name: str, status: int, server: FakeVLMServer, clip: Clip
) -> None:
    server.fail_next(Fault(status=status, retry_after="1"))
    assert await gap_after_fault(name, server, clip) >= 1.0


@pytest.mark.parametrize("name", BACKENDS)
async def test_a_huge_retry_after_is_capped(name: str, server: FakeVLMServer, clip: Clip) -> None:
    server.fail_next(Fault(status=429, retry_after="86400"))
    gap = await gap_after_fault(name, server, clip, retry_after_max_s=0.3)
    assert 0.3 <= gap < 5.0


async def test_retry_after_http_date_is_waited(server: FakeVLMServer, clip: Clip) -> None:
    # dated by the server 3 s after the faulted request arrived; an HTTP-date has whole
    # seconds, so it is more than 2 s after that arrival, however late the client reads it.
    # The retry cannot reach the server before that date if the date is honoured, and
    # comes after the 0.01 s backoff if it is not.
    server.fail_next(Fault(status=503, retry_after_date_in_s=3.0))
    assert await gap_after_fault("openai", server, clip) >= 2.0


def test_retry_after_values() -> None:
    now = 1_800_000_000.0
    assert retry_after_s("3") == 3.0
    assert retry_after_s(" 0.5 ") == 0.5
    assert retry_after_s(formatdate(now + 7.0, usegmt=True), now_unix_s=now) == 7.0
    assert retry_after_s(formatdate(now - 7.0, usegmt=True), now_unix_s=now) == 0.0  # past
    for bad in (None, "", "soon", "-1", "inf", "nan"):
        assert retry_after_s(bad) is None


def test_policy_caps_the_wait_and_falls_back_to_backoff() -> None:
    policy = RetryPolicy(initial_delay_s=0.01, max_retry_after_s=60.0)
    assert policy.wait_s(0, 3.0) == 3.0
    assert policy.wait_s(0, 3600.0) == 60.0
    assert policy.wait_s(0, None) < 0.02
