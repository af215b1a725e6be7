"""The expert review page: a small stdlib HTTP server over one run directory.

Security model (it runs on a researcher's machine while a browser is open elsewhere):

- it binds 127.0.0.1 only;
- every request must carry ``Host: 127.0.0.1:<port>`` or ``localhost:<port>`` (a DNS
  rebinding page cannot read or write through it);
- it serves only regular files inside RUN_DIR (the path is decoded once, ``..`` parts,
  absolute paths and backslashes are refused, and the resolved target, symlinks
  followed, must stay inside RUN_DIR), the page's own static files, and the videos named
  on the command line for annotation;
- writes (POST) need the per-server random token embedded in the page, sent back as the
  ``X-Review-Token`` header, a JSON body, and, when the browser sends one, an ``Origin``
  equal to the server's own.

Robustness: every body field is typed and range-checked (``bodies.py``) and any bad body
gets a 400 with the reason; each connection has a socket timeout (an idle or half-sent
request is dropped after ``REQUEST_TIMEOUT_S``), and requests are served by a bounded pool
of ``WORKERS`` threads, so a flood of slow clients cannot grow the thread count. Connections
not yet accepted wait in a ``LISTEN_BACKLOG``-long kernel queue, so a burst of them (a page
and its videos, several browsers) is queued, not dropped.
"""

from __future__ import annotations

import contextlib
import hmac
import json
import logging
import mimetypes
import re
import secrets
import threading
from collections.abc import Sequence
from concurrent.futures import ThreadPoolExecutor
from functools import cache
from http import HTTPStatus
from http.server import BaseHTTPRequestHandler, HTTPServer
from importlib import resources
from pathlib import Path, PurePosixPath
from typing import Any
from urllib.parse import parse_qs, quote, unquote, urlsplit

from readtheroom.errors import EvaluationError
from readtheroom.evaluation.annotations_io import labels_csv
from readtheroom.evaluation.review.bodies import (
    label_from_body,
    label_key_from_body,
    parse_body,
    verdict_from_body,
)
from readtheroom.evaluation.review.boxes import kept_keypoints, read_boxes
from readtheroom.evaluation.review.dataset import DatasetAnnotation, is_dataset_folder
from readtheroom.evaluation.rundir import RunDir, load_run
from readtheroom.evaluation.verdicts import VERDICTS_DB, VerdictStore

log = logging.getLogger(__name__)

HOST = "127.0.0.1"
TOKEN_HEADER = "X-Review-Token"
MAX_BODY = 64 * 1024
REQUEST_TIMEOUT_S = 10.0  # per socket operation: a browser on loopback is far quicker
WORKERS = 16
#: the kernel's queue of connections not yet accepted. socketserver's default of 5 also
#: bounds the half-open (SYN) queue: a burst of more clients than that, while the accept
#: loop is slow on a loaded machine, had SYNs dropped (the client retries 1, 3, 7 s later)
#: or SYN cookies sent, whose connections the kernel could then reset
LISTEN_BACKLOG = 128
#: how often a server started in a thread looks for ``close()``: how long close() takes
SHUTDOWN_POLL_S = 0.02
VIDEO_SUFFIXES = (".mp4", ".webm", ".m4v", ".mov")
_RANGE = re.compile(r"bytes=(\d*)-(\d*)$")


def _static_dir() -> Path:
    return Path(str(resources.files("readtheroom.evaluation") / "static"))


class ReviewApp:
    """State shared by the request handlers: the run, the store, the token."""

    def __init__(self, run_dir: str | Path, annotate: Sequence[str | Path] = ()) -> None:
        self.token = secrets.token_urlsafe(32)
        self.port = 0
        # a dataset folder (dataset.json, no events): its episodes, to annotate per track
        self.dataset = DatasetAnnotation(run_dir) if is_dataset_folder(run_dir) else None
        if self.dataset is not None:
            if annotate:
                raise EvaluationError(
                    f"{run_dir}: a dataset's recordings are its episodes; drop the other "
                    "--annotate paths (or list them in dataset.json)"
                )
            self.run: RunDir | None = None
            self.root = self.dataset.root
            self.store = self.dataset.store
            self.media: list[tuple[str, Path]] = self.dataset.media
            return
        self.run = load_run(run_dir)
        self.root = self.run.root.resolve()
        self.store = VerdictStore(self.root)
        self.media = [_browser_media(self.root, Path(p)) for p in annotate]
        # a recording given to annotate that the run's pose went over: its boxes are in
        # the keypoints the run kept (there is no dataset manifest to name them)
        kept = kept_keypoints(self.root)
        sources = [Path(p).resolve() for p in annotate]
        self._kept = {
            name: (kept[src], src)
            for (name, _), src in zip(self.media, sources, strict=True)
            if src in kept
        }
        self._boxes: dict[str, dict[str, Any] | None] = {}

    @property
    def mode(self) -> str:
        return "run" if self.dataset is None else "dataset"

    # -- data ---------------------------------------------------------------------------
    def events(self) -> dict[str, Any]:
        if self.run is None:
            return {"run": self.root.name, "mode": self.mode, "items": []}
        verdicts = self.store.all()
        items = []
        for it in self.run.items:
            call = it.call or {}
            clip = it.clip
            items.append(
                {
                    "key": it.key,
                    "episode": it.episode,
                    "event_id": it.event_id,
                    "kind": it.kind,
                    "track_id": it.event.get("track_id"),
                    "t_trigger_s": it.event.get("t_trigger_s"),
                    "strategy": it.strategy,
                    "clip_url": "/files/" + quote(clip)
                    if clip and (self.root / clip).is_file()
                    else None,
                    **{
                        k: call.get(k)
                        for k in (
                            "analyses",
                            "analysis_intents",
                            "contradictions",
                            "synthesis",
                            "intent",
                            "uncertainty",
                            "action",
                            "justification",
                            "deferred",
                        )
                    },
                    "verdict": verdicts[it.key].to_dict() if it.key in verdicts else None,
                }
            )
        return {"run": self.root.name, "mode": self.mode, "items": items}

    def recordings(self) -> list[dict[str, Any]]:
        """Videos to annotate: those named on the command line, then every video in
        RUN_DIR outside clips/ folders, then the clips; each with the track ids the run's
        events name for it (to offer as person ids). A dataset's: its episodes, each with
        the track ids of its keypoints."""
        if self.dataset is not None:
            return self.dataset.recordings()
        assert self.run is not None
        run = self.run
        out: list[dict[str, Any]] = [
            {"name": name, "url": f"/media/{i}", "source": "command line"}
            for i, (name, _) in enumerate(self.media)
        ]
        given = {p for _, p in self.media}
        found = sorted(
            p
            for p in self.root.rglob("*")
            if p.suffix.lower() in VIDEO_SUFFIXES and p.resolve() not in given
        )
        found.sort(key=lambda p: "clips" in p.relative_to(self.root).parts)
        for p in found:
            rel = p.relative_to(self.root).as_posix()
            out.append(
                {"name": rel.rsplit(".", 1)[0], "url": "/files/" + quote(rel), "source": "run"}
            )
        for rec in out:
            boxes = self._kept_boxes(rec["name"]) if rec["source"] == "command line" else None
            rec["keypoints"] = boxes is not None
            rec["people"] = sorted(
                {
                    int(it.event.get("track_id", 0))
                    for it in run.items
                    if rec["name"] in (it.episode, str(it.event.get("recording", "")))
                    or (it.clip is not None and rec["name"] == it.clip.rsplit(".", 1)[0])
                }
                | ({int(t) for t in boxes["track_id"]} if boxes else set())
            )
        return out

    def tracks(self, name: str) -> dict[str, Any]:
        """The boxes to draw on ``name``, column by column: a dataset episode's keypoints,
        or those the run kept for a recording given to annotate."""
        if self.dataset is not None:
            return self.dataset.tracks(name)
        return self._kept_boxes(name) or {"track_id": []}

    def _kept_boxes(self, name: str) -> dict[str, Any] | None:
        if name not in self._kept:
            return None
        if name not in self._boxes:  # read once (two threads at once read it twice: alike)
            path, source = self._kept[name]
            self._boxes[name] = read_boxes(path, source, f"recording {name}")
        return self._boxes[name]

    def recording_duration_s(self, name: str) -> float | None:
        """Length of the recording ``name`` (as listed by :meth:`recordings`), or None."""
        if self.dataset is not None:
            return self.dataset.duration_s(name)
        for rec in self.recordings():
            if rec["name"] != name:
                continue
            url = str(rec["url"])
            if url.startswith("/media/"):
                return _duration_s(self.media[int(url.removeprefix("/media/"))][1])
            target = self.resolve_file(url.removeprefix("/files/"))
            return _duration_s(target) if target is not None else None
        return None

    def resolve_file(self, raw: str) -> Path | None:
        """The file inside RUN_DIR that a ``/files/<raw>`` URL names, or None."""
        rel = unquote(raw)
        if not rel or "\x00" in rel or "\\" in rel or rel.startswith("/"):
            return None
        parts = PurePosixPath(rel).parts
        if any(part in ("..", ".") or part.startswith(".") for part in parts):
            return None
        if parts[-1].startswith(VERDICTS_DB):
            return None
        try:
            target = (self.root / rel).resolve(strict=True)
        except (OSError, RuntimeError):
            return None
        if not target.is_relative_to(self.root) or not target.is_file():
            return None
        return target


@cache
def _duration_s(path: Path) -> float | None:
    import av

    try:
        with av.open(str(path)) as container:
            if container.duration:
                return float(container.duration / av.time_base)
            stream = container.streams.video[0]
            if stream.duration and stream.time_base:
                return float(stream.duration * stream.time_base)
    except (av.FFmpegError, OSError, IndexError):
        pass
    return None


def _browser_media(root: Path, src: Path) -> tuple[str, Path]:
    """(name, playable file) for a recording to annotate: an H.264 mp4 as it is, anything
    else (a bag, avi, mov...) converted once into RUN_DIR/annotate/<name>.mp4."""
    from readtheroom.evaluation.review.media import is_h264_mp4, to_browser_video

    if not src.exists():
        raise EvaluationError(f"{src}: recording to annotate not found")
    name = src.name if src.is_dir() else src.stem
    if name in ("bag", "rosbag") and src.parent.name:
        name = src.parent.name  # the simulator's <episode>/bag layout
    if src.is_file() and is_h264_mp4(src):
        return name, src.resolve()
    return name, to_browser_video(src, root / "annotate" / f"{name}.mp4").resolve()


class Handler(BaseHTTPRequestHandler):
    server_version = "readtheroom-review"
    timeout = REQUEST_TIMEOUT_S  # StreamRequestHandler sets it on the socket
    app: ReviewApp  # set on the subclass made per server

    def log_message(self, format: str, *args: Any) -> None:
        log.debug("%s " + format, self.address_string(), *args)

    # -- helpers ------------------------------------------------------------------------
    def _allowed_hosts(self) -> set[str]:
        return {f"127.0.0.1:{self.app.port}", f"localhost:{self.app.port}"}

    def _send(
        self, status: int, body: bytes, ctype: str, extra: dict[str, str] | None = None
    ) -> None:
        self.send_response(status)
        self.send_header("Content-Type", ctype)
        self.send_header("Content-Length", str(len(body)))
        self.send_header("X-Content-Type-Options", "nosniff")
        self.send_header("Cache-Control", "no-store")
        for k, v in (extra or {}).items():
            self.send_header(k, v)
        self.end_headers()
        if self.command != "HEAD":
            self.wfile.write(body)

    def _json(self, obj: Any, status: int = 200) -> None:
        self._send(status, json.dumps(obj).encode(), "application/json")

    def _error(self, status: int, message: str) -> None:
        self._json({"error": message}, status)

    def _host_ok(self) -> bool:
        if self.headers.get("Host", "") not in self._allowed_hosts():
            self._error(HTTPStatus.FORBIDDEN, "bad Host header")
            return False
        return True

    # -- GET ----------------------------------------------------------------------------
    def do_HEAD(self) -> None:
        self.do_GET()

    def do_GET(self) -> None:
        if not self._host_ok():
            return
        url = urlsplit(self.path)
        path, query = url.path, parse_qs(url.query)
        if path in ("/", "/index.html"):
            page = (_static_dir() / "review.html").read_text(encoding="utf-8")
            body = page.replace("{{TOKEN}}", self.app.token).replace(
                "{{RUN}}", self.app.root.name.replace("<", "").replace('"', "")
            )
            csp = (
                "default-src 'self'; media-src 'self'; img-src 'self' data:; "
                "script-src 'self'; style-src 'self'; frame-ancestors 'none'"
            )
            self._send(
                200, body.encode(), "text/html; charset=utf-8", {"Content-Security-Policy": csp}
            )
        elif path == "/favicon.ico":
            self._send(204, b"", "image/x-icon")
        elif path.startswith("/static/"):
            name = path.removeprefix("/static/")
            files = {p.name: p for p in _static_dir().iterdir() if p.is_file()}
            if name not in files:
                self._error(404, "no such static file")
                return
            ctype = mimetypes.guess_type(name)[0] or "application/octet-stream"
            self._send(200, files[name].read_bytes(), ctype)
        elif path == "/api/events":
            self._json(self.app.events())
        elif path == "/api/recordings":
            self._json(self.app.recordings())
        elif path == "/api/tracks":
            name = query.get("recording", [""])[0]
            self._json(self.app.tracks(name))
        elif path == "/api/labels":
            rec = query.get("recording", [None])[0]
            df = self.app.store.labels(rec)
            self._json(json.loads(df.to_json(orient="records")))
        elif path == "/api/annotations.csv":
            rec = query.get("recording", [None])[0]
            name = (rec or "annotations").replace("/", "_").replace('"', "")
            self._send(
                200,
                labels_csv(self.app.store, rec).encode(),
                "text/csv; charset=utf-8",
                {"Content-Disposition": f'attachment; filename="{name}.csv"'},
            )
        elif path.startswith("/files/"):
            target = self.app.resolve_file(path.removeprefix("/files/"))
            if target is None:
                self._error(404, "not a file inside the run directory")
                return
            self._file(target)
        elif path.startswith("/media/"):
            idx = path.removeprefix("/media/")
            if not idx.isdigit() or int(idx) >= len(self.app.media):
                self._error(404, "no such video")
                return
            self._file(self.app.media[int(idx)][1])
        else:
            self._error(404, "not found")

    def _file(self, target: Path) -> None:
        size = target.stat().st_size
        ctype = mimetypes.guess_type(target.name)[0] or "application/octet-stream"
        start, end = 0, size - 1
        status = 200
        rng = self.headers.get("Range")
        if rng and (m := _RANGE.match(rng.strip())) and size:
            a, b = m.groups()
            if a:
                start, end = int(a), min(int(b), size - 1) if b else size - 1
            elif b:
                start = max(0, size - int(b))
            if start > end or start >= size:
                self._send(416, b"", ctype, {"Content-Range": f"bytes */{size}"})
                return
            status = 206
        extra = {"Accept-Ranges": "bytes"}
        if status == 206:
            extra["Content-Range"] = f"bytes {start}-{end}/{size}"
        length = end - start + 1 if size else 0
        self.send_response(status)
        self.send_header("Content-Type", ctype)
        self.send_header("Content-Length", str(length))
        self.send_header("X-Content-Type-Options", "nosniff")
        for k, v in extra.items():
            self.send_header(k, v)
        self.end_headers()
        if self.command == "HEAD":
            return
        # stream in chunks: a long recording to annotate need not fit in memory
        with target.open("rb") as fh, contextlib.suppress(BrokenPipeError, ConnectionResetError):
            # the browser drops a video request as soon as it has what it wants
            fh.seek(start)
            left = length
            while left > 0:
                chunk = fh.read(min(left, 1 << 20))
                if not chunk:
                    break
                self.wfile.write(chunk)
                left -= len(chunk)

    # -- POST ---------------------------------------------------------------------------
    def _write_allowed(self) -> bool:
        if not self._host_ok():
            return False
        origin = self.headers.get("Origin")
        if origin is not None and origin not in {f"http://{h}" for h in self._allowed_hosts()}:
            self._error(HTTPStatus.FORBIDDEN, "cross-origin write refused")
            return False
        sent = self.headers.get(TOKEN_HEADER, "")
        if not hmac.compare_digest(sent.encode(), self.app.token.encode()):
            self._error(HTTPStatus.FORBIDDEN, "missing or wrong review token")
            return False
        if not self.headers.get("Content-Type", "").startswith("application/json"):
            self._error(HTTPStatus.UNSUPPORTED_MEDIA_TYPE, "send JSON")
            return False
        return True

    def _body(self) -> dict[str, Any] | None:
        try:
            n = int(self.headers.get("Content-Length", "0"))
        except ValueError:
            n = -1
        if not 0 < n <= MAX_BODY:
            self._error(HTTPStatus.BAD_REQUEST, "body missing or too large")
            return None
        try:
            raw = self.rfile.read(n)
        except TimeoutError:
            self.close_connection = True  # half-sent: nobody is waiting for an answer
            return None
        if len(raw) < n:
            self._error(HTTPStatus.BAD_REQUEST, "body shorter than its Content-Length")
            return None
        try:
            return parse_body(raw)
        except EvaluationError as err:
            self._error(HTTPStatus.BAD_REQUEST, str(err))
            return None

    def do_POST(self) -> None:
        if not self._write_allowed():
            return
        path = urlsplit(self.path).path
        body = self._body()
        if body is None:
            return
        try:
            if path == "/api/verdict" and self.app.run is not None:
                verdict = verdict_from_body(body)
                self.app.run.item(verdict.key)  # only keys of this run
                self._json(self.app.store.put(verdict).to_dict())
            elif path in ("/api/label", "/api/label/delete"):
                names = {r["name"] for r in self.app.recordings()}
                if str(body.get("recording")) not in names:
                    self._error(HTTPStatus.BAD_REQUEST, "unknown recording")
                    return
                if path == "/api/label":
                    duration = self.app.recording_duration_s(str(body["recording"]))
                    self.app.store.put_label(label_from_body(body, duration))
                    deleted = None
                else:
                    deleted = self.app.store.delete_label(*label_key_from_body(body))
                if self.app.dataset is not None:
                    self.app.dataset.save()  # annotations.csv, atomically, after each change
                self._json({"ok": True} if deleted is None else {"ok": True, "deleted": deleted})
            else:
                self._error(404, "not found")
        except (EvaluationError, TypeError, ValueError) as err:
            self._error(HTTPStatus.BAD_REQUEST, str(err))

    def _refuse(self) -> None:
        self._error(HTTPStatus.METHOD_NOT_ALLOWED, "method not allowed")

    def do_PUT(self) -> None:
        self._refuse()

    def do_DELETE(self) -> None:
        self._refuse()

    def do_PATCH(self) -> None:
        self._refuse()


class _PooledHTTPServer(HTTPServer):
    """An HTTPServer whose requests run on a fixed pool of threads (ThreadingHTTPServer
    starts one thread per connection, without bound)."""

    request_queue_size = LISTEN_BACKLOG

    def __init__(self, address: tuple[str, int], handler: type[BaseHTTPRequestHandler]) -> None:
        self.pool = ThreadPoolExecutor(WORKERS, thread_name_prefix="review")
        super().__init__(address, handler)  # closes the server (and pool) if bind fails

    def process_request(self, request: Any, client_address: Any) -> None:
        self.pool.submit(self._serve, request, client_address)

    def _serve(self, request: Any, client_address: Any) -> None:
        try:
            self.finish_request(request, client_address)
        except Exception:
            self.handle_error(request, client_address)
        finally:
            self.shutdown_request(request)

    def handle_error(self, request: Any, client_address: Any) -> None:
        # a client that hangs up or stalls is routine here, not a traceback on stderr
        log.debug("request from %s failed", client_address, exc_info=True)

    def server_close(self) -> None:
        super().server_close()
        self.pool.shutdown(wait=False, cancel_futures=True)


class ReviewServer:
    """``ReviewServer(run_dir, port).start()`` serves in a thread; ``serve_forever()`` blocks."""

    def __init__(
        self, run_dir: str | Path, port: int = 0, annotate: Sequence[str | Path] = ()
    ) -> None:
        self.app = ReviewApp(run_dir, annotate)
        handler = type("BoundHandler", (Handler,), {"app": self.app})
        try:
            self.httpd = _PooledHTTPServer((HOST, port), handler)
        except OSError as err:
            raise EvaluationError(
                f"cannot listen on {HOST}:{port} ({err.strerror}); pick another --port"
            ) from err
        self.app.port = int(self.httpd.server_address[1])
        self._thread: threading.Thread | None = None

    @property
    def url(self) -> str:
        return f"http://{HOST}:{self.app.port}/"

    @property
    def token(self) -> str:
        return self.app.token

    def start(self) -> ReviewServer:
        self._thread = threading.Thread(
            target=self.httpd.serve_forever, kwargs={"poll_interval": SHUTDOWN_POLL_S}, daemon=True
        )
        self._thread.start()
        return self

    def serve_forever(self) -> None:
        with contextlib.suppress(KeyboardInterrupt):
            self.httpd.serve_forever()

    def close(self) -> None:
        if self._thread is not None:
            self.httpd.shutdown()
            self._thread.join(timeout=5)
        self.httpd.server_close()

    def __enter__(self) -> ReviewServer:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.close()
