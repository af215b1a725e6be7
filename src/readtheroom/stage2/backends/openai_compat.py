"""``openai``: any OpenAI-compatible chat-completions server through the official openai
SDK (vLLM, Ollama, llama.cpp server, LM Studio, OpenAI).

``video_mode="video"`` sends the clip as a base64 ``video_url`` part (vLLM takes video);
``"frames"`` sends frames sampled at ``frames_fps`` as ``image_url`` parts, each after a
``[mm:ss.s]`` text label so the model can cite times (Ollama and llama.cpp take only
images). ``n_mode="n"`` asks for ``n=K`` in one request (vLLM); ``"concurrent"`` sends K
requests (Ollama ignores ``n``, llama.cpp rejects it). OPENAI_BASE_URL and
OPENAI_API_KEY are honoured; a local server without a key gets a placeholder.
``structured`` (``auto``, ``on``, ``off``): analyses send ``response_format`` with the JSON
schema of stage2/structured.py; ``auto`` falls back to text when the server refuses it.
A refused key (401, 403) or an unknown model (404) is a ConfigError that stops the run.
"""

from __future__ import annotations

import base64
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import av
import cv2

from readtheroom.errors import ConfigError
from readtheroom.options import option
from readtheroom.stage2 import structured as schema
from readtheroom.stage2.backends.base import (
    VLM_BACKENDS,
    MalformedReplyError,
    RemoteOptions,
    TransientError,
    VLMReply,
    VLMRequest,
    configuration_error,
    read_api_key,
    split_usage,
)
from readtheroom.stage2.backends.preflight import tiny_jpeg, tiny_mp4, unreachable
from readtheroom.stage2.backends.remote import RemoteBackend

_NO_KEY = "not-needed"  # vLLM / Ollama accept any key; the SDK insists on one


def sample_frames_jpeg(path: str, fps: float, max_frames: int) -> list[tuple[float, bytes]]:
    """``(t_s, jpeg)`` pairs at about ``fps``, at most ``max_frames``, from an mp4."""
    out: list[tuple[float, bytes]] = []
    with av.open(path) as container:
        stream = container.streams.video[0]
        next_t = 0.0
        for frame in container.decode(stream):
            t = float(frame.time or 0.0)
            if t + 1e-6 < next_t:
                continue
            bgr = frame.to_ndarray(format="bgr24")
            ok, buf = cv2.imencode(".jpg", bgr, [cv2.IMWRITE_JPEG_QUALITY, 85])
            if ok:
                out.append((t, buf.tobytes()))
            next_t = t + 1.0 / fps
    if len(out) > max_frames:
        step = len(out) / max_frames
        out = [out[int(i * step)] for i in range(max_frames)]
    return out


@dataclass(frozen=True)
class OpenAIOptions(RemoteOptions):
    model: str = option("Qwen/Qwen2.5-VL-7B-Instruct", "model name the server serves")
    video_mode: str = option(
        "video", "the clip as one video_url or as image frames", choices=("video", "frames")
    )
    n_mode: str = option(
        "concurrent", "K samples as n=K or K requests", choices=("n", "concurrent")
    )
    frames_fps: float = option(2.0, "frame rate of video_mode=frames", unit="fps", min=0.1)
    max_frames: int = option(16, "most frames sent with video_mode=frames", min=1)
    max_tokens: int | None = option(None, "reply length limit", unit="tokens", min=1)


@VLM_BACKENDS.register("openai", options=OpenAIOptions)
class OpenAIBackend(RemoteBackend):
    name = "openai"
    retry_statuses = frozenset({408, 409, 429, 500, 502, 503, 504})

    def __init__(self, options: OpenAIOptions | None = None) -> None:
        import openai

        o = options or OpenAIOptions()
        key = read_api_key(("OPENAI_API_KEY",), o.api_key_file) or _NO_KEY
        super().__init__(o.model, key, o)
        self.video_mode = o.video_mode
        self.n_mode = o.n_mode
        self.frames_fps = o.frames_fps
        self.max_frames = o.max_frames
        self.max_tokens = o.max_tokens
        self._client = openai.AsyncOpenAI(
            api_key=key, base_url=o.base_url, timeout=o.timeout_s, max_retries=0
        )
        self._media: dict[str, list[dict[str, Any]]] = {}

    def __repr__(self) -> str:  # never show the key
        return f"OpenAIBackend(model={self.model!r}, video_mode={self.video_mode!r})"

    @property
    def batched_samples(self) -> bool:
        return self.n_mode == "n"

    @property
    def options_key(self) -> str:
        frames = (
            f";fps={self.frames_fps};max={self.max_frames}" if self.video_mode == "frames" else ""
        )
        return (
            f"video_mode={self.video_mode}{frames};max_tokens={self.max_tokens}"
            f";structured={self.schema.mode}"
        )

    async def aclose(self) -> None:
        await self._client.close()

    def _media_parts(self, path: str, mime_type: str) -> list[dict[str, Any]]:
        if path in self._media:
            return self._media[path]
        if self.video_mode == "video":
            b64 = base64.b64encode(Path(path).read_bytes()).decode()
            parts: list[dict[str, Any]] = [
                {"type": "video_url", "video_url": {"url": f"data:{mime_type};base64,{b64}"}}
            ]
        else:
            parts = []
            for t, jpeg in sample_frames_jpeg(path, self.frames_fps, self.max_frames):
                m, s = divmod(t, 60.0)
                parts.append({"type": "text", "text": f"[{int(m):02d}:{s:04.1f}]"})
                b64 = base64.b64encode(jpeg).decode()
                parts.append(
                    {"type": "image_url", "image_url": {"url": f"data:image/jpeg;base64,{b64}"}}
                )
        self._media = {path: parts}  # keep one clip, not all
        return parts

    def _messages(self, request: VLMRequest) -> list[dict[str, Any]]:
        content: list[dict[str, Any]] = []
        if request.clip is not None:
            content += self._media_parts(request.clip.path, request.clip.mime_type)
        content.append({"type": "text", "text": request.prompt})
        return [{"role": "user", "content": content}]

    def _detail(self, err: Any) -> str:
        """The whole error, body included, for telling fatal from transient: the SDK's
        message leaves out the body's ``code`` (``insufficient_quota``)."""
        body = getattr(err, "body", None)
        text = f"{err} {json.dumps(body, default=str)}" if body is not None else str(err)
        return text.replace(self._secret, "***")

    async def _send(self, request: VLMRequest, n: int, structured: bool) -> list[VLMReply]:
        import openai

        what = self._what(request)
        extra: dict[str, Any] = {}
        if n > 1:
            extra["n"] = n
        if self.max_tokens is not None:
            extra["max_tokens"] = self.max_tokens
        if structured:
            extra["response_format"] = schema.openai_response_format()

        async def call() -> Any:
            try:
                reply = await self._client.chat.completions.create(
                    model=self.model,
                    messages=self._messages(request),  # type: ignore[arg-type]
                    temperature=request.temperature,
                    **extra,
                )
            except openai.APIStatusError as err:
                raise self._status_error(
                    err.status_code, err, self._detail(err), err.response, what, structured
                ) from err
            except (openai.APITimeoutError, openai.APIConnectionError) as err:
                raise TransientError(type(err).__name__) from err
            except Exception as err:
                raise MalformedReplyError(f"{type(err).__name__}: {self._scrub(err)}") from err
            if not isinstance(getattr(reply, "choices", None), list):
                # a 200 that is not JSON (an HTML page) comes back as text
                raise MalformedReplyError(
                    "the reply is not a chat completion; is --base-url an OpenAI-compatible server?"
                )
            return reply

        response, latency = await self._timed(call, what)
        choices = response.choices
        texts = [(c.message.content or "") for c in choices[:n]]
        usage = getattr(response, "usage", None)
        tin = getattr(usage, "prompt_tokens", None)
        tout = getattr(usage, "completion_tokens", None)
        return split_usage(texts, n, latency, tin, tout, self.model, self.prices, structured)

    async def preflight(self) -> None:
        """Before perception: the server answers, the key is accepted, the model is
        served (``GET /models``) and takes the clip as this ``video_mode`` sends it; with
        ``structured="auto"`` the schema is probed once. Failures are one-line
        ConfigErrors (no retries, a 4 s timeout for the first contact)."""
        import openai

        who = f"openai {self.model} at {self._client.base_url}"
        quick = self._client.with_options(timeout=4.0, max_retries=0)
        try:
            served = [m.id async for m in quick.models.list()]
        except openai.APIStatusError as err:
            fatal = configuration_error(err.status_code, who, self._detail(err))
            if fatal is not None and err.status_code != 404:
                raise fatal from err
            served = []  # a server without /models: the chat request below still checks
        except Exception as err:
            raise unreachable(who, err, self._scrub(err)) from err
        if served and self.model not in served:
            raise ConfigError(
                f"{who}: the server does not serve this model; pass --model with one of "
                + ", ".join(served[:8])
            )
        if self.video_mode == "video":
            b64 = base64.b64encode(tiny_mp4()).decode()
            media = {"type": "video_url", "video_url": {"url": f"data:video/mp4;base64,{b64}"}}
            fix = "use --video-mode frames (Ollama, llama.cpp and most image models)"
        else:
            b64 = base64.b64encode(tiny_jpeg()).decode()
            media = {"type": "image_url", "image_url": {"url": f"data:image/jpeg;base64,{b64}"}}
            fix = "choose a vision model (the server refused an image)"
        content = [media, {"type": "text", "text": "Reply OK."}]
        probe = self._client.with_options(max_retries=0)
        media_probe: dict[str, Any] = {
            "model": self.model,
            "messages": [{"role": "user", "content": content}],
            "max_tokens": 8,
        }
        schema_probe: dict[str, Any] = {
            "model": self.model,
            "messages": [{"role": "user", "content": "Reply with an empty analysis."}],
            "max_tokens": 64,
            "response_format": schema.openai_response_format(),
        }
        try:
            await probe.chat.completions.create(**media_probe)
            if self.schema.mode == "auto":
                try:
                    await probe.chat.completions.create(**schema_probe)
                    self.schema.decide(True)
                except openai.APIStatusError as err:
                    if err.status_code not in (400, 422):
                        raise
                    self.schema.decide(False, self._scrub(err)[:120])
        except openai.APIStatusError as err:
            fatal = configuration_error(err.status_code, who, self._detail(err))
            if fatal is not None:
                raise fatal from err
            if err.status_code in (400, 415, 422, 500):
                raise ConfigError(
                    f"{who}: the server refused the clip as {self.video_mode} "
                    f"(HTTP {err.status_code}); {fix}"
                ) from err
            raise ConfigError(f"{who}: pre-flight request failed (HTTP {err.status_code})") from err
        except Exception as err:
            raise unreachable(who, err, self._scrub(err)) from err
