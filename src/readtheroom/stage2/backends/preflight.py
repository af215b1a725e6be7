"""What the remote backends share for talking to a real server before and during a run:
the structured-answer switch (``auto`` probes once per server), tiny media for the
pre-flight request, and the one-line error for a server that cannot be reached."""

from __future__ import annotations

import io
import logging
from collections.abc import Awaitable, Callable
from functools import cache
from typing import TypeVar

import numpy as np

from readtheroom.errors import ConfigError
from readtheroom.stage2.backends.base import SchemaRefusedError

log = logging.getLogger(__name__)
T = TypeVar("T")


class SchemaSwitch:
    """Whether to attach the response schema: ``on`` always, ``off`` never, ``auto``
    until the server refuses it once (then text for the rest of the run). The pre-flight
    check probes it once per server; a run without one decides on its first refusal
    (the requests already in flight fall back one by one)."""

    def __init__(self, mode: str) -> None:
        self.mode = mode
        self.accepted: bool | None = {"on": True, "off": False}.get(mode)

    def decide(self, accepted: bool, why: str = "") -> None:
        if self.mode == "auto" and self.accepted is not False:
            if not accepted:
                log.warning("the server refused a response schema (%s); answering in text", why)
            self.accepted = accepted

    async def run(self, wanted: bool, send: Callable[[bool], Awaitable[T]], what: str) -> T:
        if not wanted or self.accepted is False:
            return await send(False)
        try:
            out = await send(True)
        except SchemaRefusedError as err:
            if self.mode == "on":
                raise ConfigError(
                    f"{what}: the server refused the response schema ({err}); "
                    "use --structured auto or off"
                ) from err
            self.decide(False, str(err)[:120])
            return await send(False)
        if self.accepted is None:
            self.decide(True)
        return out


@cache
def tiny_mp4() -> bytes:
    """A 2-frame 64x64 H.264 clip (a few hundred bytes) for the pre-flight request."""
    import av

    buf = io.BytesIO()
    with av.open(buf, mode="w", format="mp4") as container:
        stream = container.add_stream("libx264", rate=2)
        stream.width, stream.height, stream.pix_fmt = 64, 64, "yuv420p"
        for shade in (60, 160):
            frame = av.VideoFrame.from_ndarray(np.full((64, 64, 3), shade, np.uint8), "rgb24")
            container.mux(stream.encode(frame))
        container.mux(stream.encode(None))
    return buf.getvalue()


@cache
def tiny_jpeg() -> bytes:
    import cv2

    ok, buf = cv2.imencode(".jpg", np.full((64, 64, 3), 128, np.uint8))
    assert ok
    return bytes(buf.tobytes())


def unreachable(who: str, err: BaseException, detail: str) -> ConfigError:
    """The one line for a pre-flight that got no HTTP answer at all."""
    return ConfigError(
        f"{who}: cannot reach the server ({type(err).__name__}: {detail[:120]}); "
        "start it or fix --base-url"
    )
