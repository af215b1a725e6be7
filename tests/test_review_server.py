"""The review server over real loopback HTTP: files, verdicts, path traversal, write guard."""

import http.client
import json
import threading

import pytest

from readtheroom.evaluation.review.server import TOKEN_HEADER, ReviewServer
from readtheroom.evaluation.verdicts import VerdictStore
from test_review_fixture import build_run
from videos import write_solid_video


@pytest.fixture
def served(tmp_path):
    root = build_run(tmp_path)
    (tmp_path / "secret.txt").write_text("outside the run")
    with ReviewServer(root, port=0) as srv:
        yield srv, root, tmp_path


def _req(srv, method, path, body=None, headers=None, host=None):
    conn = http.client.HTTPConnection("127.0.0.1", srv.app.port, timeout=10)
    hdrs = {"Host": host or f"127.0.0.1:{srv.app.port}"}
    hdrs.update(headers or {})
    data = None if body is None else json.dumps(body).encode()
    # skip_host so that our Host header (good or bad) is the only one sent
    conn.putrequest(method, path, skip_host=True, skip_accept_encoding=True)
    for k, v in hdrs.items():
        conn.putheader(k, v)
    if data is not None:
        conn.putheader("Content-Length", str(len(data)))
    conn.endheaders(data)
    resp = conn.getresponse()
    out = resp.status, dict(resp.getheaders()), resp.read()
    conn.close()
    return out


def _write_headers(srv, token=None, origin=None):
    h = {"Content-Type": "application/json", TOKEN_HEADER: srv.token if token is None else token}
    if origin is not False:
        h["Origin"] = origin or f"http://127.0.0.1:{srv.app.port}"
    return h


def test_page_embeds_token_and_lists_events(served):
    srv, _root, _ = served
    status, headers, body = _req(srv, "GET", "/")
    assert status == 200 and srv.token in body.decode()
    assert "script-src 'self'" in headers["Content-Security-Policy"]
    status, _, body = _req(srv, "GET", "/api/events")
    items = json.loads(body)["items"]
    assert [i["key"] for i in items] == ["ep1/g1", "ep1/g2", "ep2/p1", "ep2/p2"]
    assert items[0]["clip_url"] == "/files/ep1/clips/g1.mp4"
    assert len(items[0]["analyses"]) == 5


def test_clip_served_with_ranges(served):
    srv, root, _ = served
    data = (root / "ep1/clips/g1.mp4").read_bytes()
    status, headers, body = _req(srv, "GET", "/files/ep1/clips/g1.mp4")
    assert status == 200 and body == data and headers["Content-Type"] == "video/mp4"
    status, headers, body = _req(
        srv, "GET", "/files/ep1/clips/g1.mp4", headers={"Range": "bytes=10-19"}
    )
    assert status == 206 and body == data[10:20]
    assert headers["Content-Range"] == f"bytes 10-19/{len(data)}"


@pytest.mark.parametrize(
    "path",
    [
        "/files/../secret.txt",
        "/files/ep1/../../secret.txt",
        "/files/%2e%2e/secret.txt",
        "/files/ep1/%2E%2E/%2e%2e/secret.txt",
        "/files/..%2fsecret.txt",
        "/files/%2fetc%2fpasswd",
        "/files//etc/passwd",
        "/files/..%5csecret.txt",
        "/files/link_out.txt",
        "/files/verdicts.sqlite",
        "/static/../../server.py",
        "/media/0",
    ],
)
def test_no_path_traversal(served, path):
    srv, root, tmp = served
    (root / "link_out.txt").symlink_to(tmp / "secret.txt")
    status, _, body = _req(srv, "GET", path)
    assert status == 404, path
    assert b"outside the run" not in body and b"root:" not in body


def test_symlink_inside_run_is_served(served):
    srv, root, _ = served
    (root / "alias.mp4").symlink_to(root / "ep1/clips/g1.mp4")
    assert _req(srv, "GET", "/files/alias.mp4")[0] == 200


def test_verdict_saved_and_survives_restart(served):
    srv, root, _ = served
    body = {
        "key": "ep1/g2",
        "log_correct": False,
        "invented": 2,
        "action": "ambiguous",
        "note": "early",
    }
    status, _, resp = _req(srv, "POST", "/api/verdict", body, _write_headers(srv))
    assert status == 200, resp
    srv.close()
    # a new server (new token) over the same run finds it; so does the store itself
    v = VerdictStore(root).get("ep1/g2")
    assert (v.log_correct, v.invented, v.action, v.note) == (False, 2, "ambiguous", "early")
    with ReviewServer(root, port=0) as again:
        items = json.loads(_req(again, "GET", "/api/events")[2])["items"]
        assert next(i for i in items if i["key"] == "ep1/g2")["verdict"]["invented"] == 2


@pytest.mark.parametrize(
    ("token", "origin", "host", "ctype"),
    [
        ("", None, None, "application/json"),  # no token
        ("wrong-token", None, None, "application/json"),  # wrong token
        (None, "http://evil.example", None, "application/json"),  # foreign origin
        (None, "http://127.0.0.1:1", None, "application/json"),  # other local port
        (None, None, "evil.example", "application/json"),  # DNS rebinding host
        (None, None, None, "text/plain"),  # a plain form post
    ],
)
def test_writes_from_elsewhere_are_refused(served, token, origin, host, ctype):
    srv, root, _ = served
    headers = _write_headers(srv, token, origin)
    headers["Content-Type"] = ctype
    body = {"key": "ep1/g1", "log_correct": True}
    status, _, _ = _req(srv, "POST", "/api/verdict", body, headers, host=host)
    assert status in (403, 415)
    assert VerdictStore(root).get("ep1/g1") is None


def test_write_without_origin_but_with_token_is_accepted(served):
    srv, _, _ = served
    status, _, _ = _req(
        srv,
        "POST",
        "/api/verdict",
        {"key": "ep1/g1", "action": "right"},
        _write_headers(srv, origin=False),
    )
    assert status == 200


def test_bad_verdicts_rejected(served):
    srv, _root, _ = served
    for body in ({"key": "nope/x", "action": "right"}, {"key": "ep1/g1", "action": "maybe"}):
        status, _, resp = _req(srv, "POST", "/api/verdict", body, _write_headers(srv))
        assert status == 400 and json.loads(resp)["error"]
    assert _req(srv, "GET", "/", host="evil.example:80")[0] == 403
    assert _req(srv, "DELETE", "/api/verdict")[0] == 405


@pytest.fixture
def annotating(tmp_path):
    """A server with a 6 s recording to annotate (the run's clips last 2 s)."""
    from test_review_fixture import write_clip

    root = build_run(tmp_path)
    video = tmp_path / "long_take.mp4"
    write_clip(video, n_frames=90)
    with ReviewServer(root, port=0, annotate=[video]) as srv:
        yield srv, root


def test_labels_and_csv_export(annotating):
    srv, _ = annotating
    recs = json.loads(_req(srv, "GET", "/api/recordings")[2])
    name = recs[0]["name"]
    assert name == "long_take"
    for t0, dec in ((0.0, "probe"), (2.0, "approach")):
        row = {
            "recording": name,
            "person_id": 1,
            "annotator": "ann",
            "t_start_s": t0,
            "t_end_s": t0 + 2,
        }
        row |= {"preamble": "gaze-shift", "cue": "wave", "signal": "request", "decision": dec}
        assert _req(srv, "POST", "/api/label", row, _write_headers(srv))[0] == 200
    bad = {"recording": "../x", "person_id": 1, "t_start_s": 0, "t_end_s": 2}
    assert _req(srv, "POST", "/api/label", bad, _write_headers(srv))[0] == 400
    _status, headers, body = _req(srv, "GET", f"/api/annotations.csv?recording={name}")
    lines = body.decode().strip().splitlines()
    assert (
        lines[0] == "episode_id,person_id,annotator,t_start_s,t_end_s,preamble,cue,signal,decision"
    )
    assert lines[2] == f"{name},1,ann,2.000,4.000,gaze-shift,wave,request,approach"
    assert "attachment" in headers["Content-Disposition"]


def test_annotate_converts_a_non_browser_video(tmp_path):
    import av

    root = build_run(tmp_path, with_clips=False)
    src = tmp_path / "new_recording.avi"
    write_solid_video(src, 45, fps=15, size=(320, 180), level=lambda i: i * 5, codec="mpeg4")
    with ReviewServer(root, port=0, annotate=[src]) as srv:
        recs = json.loads(_req(srv, "GET", "/api/recordings")[2])
        assert recs[0] == {
            "name": "new_recording",
            "url": "/media/0",
            "source": "command line",
            "people": [],
            "keypoints": False,  # no run's pose went over it: no boxes
        }
        status, headers, body = _req(srv, "GET", "/media/0")
        assert status == 200 and headers["Content-Type"] == "video/mp4"
    converted = root / "annotate" / "new_recording.mp4"
    assert converted.read_bytes() == body
    with av.open(str(converted)) as f:
        v = f.streams.video[0]
        assert v.codec_context.name == "h264" and v.codec_context.pix_fmt == "yuv420p"
        frames = list(f.decode(v))
        assert len(frames) == 45
        assert frames[-1].time == pytest.approx(44 / 15, abs=0.01)
    assert _req_free_port_busy(root)


def test_a_recording_annotated_beside_its_run_gets_the_kept_keypoints_boxes(tmp_path, monkeypatch):
    """`run REC --out RUN` keeps RUN/keypoints.parquet; `review RUN --annotate REC` offers
    that recording with its tracks, so the page fetches and draws their boxes."""
    from own_footage import DURATION_S, FPS, SIZE, run_beside

    video, run = run_beside(tmp_path, monkeypatch)
    other = tmp_path / "other.mp4"  # a recording the run did not go over
    other.write_bytes(video.read_bytes())
    with ReviewServer(run, port=0, annotate=[video, other]) as srv:
        recs = {r["name"]: r for r in json.loads(_req(srv, "GET", "/api/recordings")[2])}
        assert recs["a"]["keypoints"] is True and recs["a"]["people"] == [1, 2]
        assert recs["other"]["keypoints"] is False
        status, _, body = _req(srv, "GET", "/api/tracks?recording=a")
        tracks = json.loads(body)
        assert status == 200 and (tracks["width_px"], tracks["height_px"]) == SIZE
        assert len(tracks["t_s"]) == len(tracks["x1"]) == 2 * round(DURATION_S * FPS)
        assert set(tracks["track_id"]) == {1, 2}
        assert all(x1 < x2 for x1, x2 in zip(tracks["x1"], tracks["x2"], strict=True))
        assert json.loads(_req(srv, "GET", "/api/tracks?recording=other")[2]) == {"track_id": []}


def _req_free_port_busy(root):
    # a second server on a port already taken fails with a one-line error naming the fix
    from readtheroom.errors import EvaluationError

    with (
        ReviewServer(root, port=0) as first,
        pytest.raises(EvaluationError, match="pick another --port"),
    ):
        ReviewServer(root, port=first.app.port)
    return True


def test_cli_review_bad_run_dir_is_one_line(tmp_path, capsys):
    from readtheroom.cli.main import main

    assert main(["review", str(tmp_path / "missing"), "--port", "0"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "run directory not found" in err


# -- input handling (issue 21 item 5) ----------------------------------------------------


def _raw_post(srv, path, raw: bytes, timeout=10):
    conn = http.client.HTTPConnection("127.0.0.1", srv.app.port, timeout=timeout)
    conn.putrequest("POST", path, skip_host=True, skip_accept_encoding=True)
    for k, v in {"Host": f"127.0.0.1:{srv.app.port}", **_write_headers(srv)}.items():
        conn.putheader(k, v)
    conn.putheader("Content-Length", str(len(raw)))
    conn.endheaders(raw)
    resp = conn.getresponse()
    out = resp.status, resp.read()
    conn.close()
    return out


@pytest.mark.parametrize(
    ("raw", "reason"),
    [
        (b'{"key": "ep1/g1", "invented": ' + b"9" * 5000 + b"}", "digits"),
        (b'{"key": "ep1/g1", "invented": 1e999}', "out of range"),
        (b'{"key": "ep1/g1", "invented": NaN}', "NaN"),
        (b'{"key": "ep1/g1", "note": Infinity}', "Infinity"),
        (b"[" * 30_000 + b"]" * 30_000, "nested too deeply"),
        (b'{"key": "ep1/g1"', "not valid JSON"),
        (b"\xff\xfe{}", "JSON"),
        (b'["ep1/g1"]', "JSON object"),
    ],
)
def test_bad_json_bodies_get_a_400_with_a_reason(served, raw, reason):
    srv, root, _ = served
    status, body = _raw_post(srv, "/api/verdict", raw)
    assert status == 400 and reason in json.loads(body)["error"], body
    assert VerdictStore(root).get("ep1/g1") is None


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("log_correct", "false"),
        ("log_correct", 0),
        ("excluded", "false"),
        ("excluded", 1),
        ("invented", "2"),
        ("invented", True),
        ("invented", 1.5),
        ("action", 3),
        ("note", ["a"]),
        ("key", 7),
        ("unknown_field", 1),
    ],
)
def test_verdict_fields_are_typed(served, field, value):
    srv, root, _ = served
    body = {"key": "ep1/g1", "action": "right", field: value}
    status, _, resp = _req(srv, "POST", "/api/verdict", body, _write_headers(srv))
    assert status == 400 and field in json.loads(resp)["error"]
    assert VerdictStore(root).get("ep1/g1") is None


def test_the_page_echo_of_updated_at_is_accepted(served):
    srv, root, _ = served
    body = {"key": "ep1/g1", "log_correct": False, "excluded": False, "updated_at": 12.5}
    assert _req(srv, "POST", "/api/verdict", body, _write_headers(srv))[0] == 200
    v = VerdictStore(root).get("ep1/g1")
    assert v.log_correct is False and v.excluded is False and v.updated_at != 12.5


def _label(name, **kw):
    return {"recording": name, "person_id": 1, "t_start_s": 0.0, "t_end_s": 2.0, **kw}


@pytest.mark.parametrize(
    ("change", "reason"),
    [
        ({"t_start_s": float("nan")}, "NaN"),
        ({"t_end_s": float("inf")}, "Infinity"),
        ({"t_start_s": float("-inf")}, "Infinity"),
        ({"t_start_s": -2.0, "t_end_s": 0.0}, ">= 0"),
        ({"t_start_s": "0"}, "number of seconds"),
        ({"t_start_s": 6.0, "t_end_s": 8.0}, "outside the recording"),
        ({"t_start_s": 4.0, "t_end_s": 60.0}, "outside the recording"),
        ({"person_id": "1"}, "person_id"),
        ({"person_id": True}, "person_id"),
        ({"annotator": 5}, "annotator"),
        ({"t_end_s": 0.0}, "after"),
    ],
)
def test_label_fields_are_typed_and_inside_the_clip(annotating, change, reason):
    srv, root = annotating
    raw = json.dumps(_label("long_take", **change)).encode()  # NaN/Infinity as Python writes
    status, body = _raw_post(srv, "/api/label", raw)
    assert status == 400, body
    error = json.loads(body)["error"]
    assert reason in error and "move the file aside" not in error
    assert VerdictStore(root).labels().empty
    # the last 2 s interval may run past the end of the recording (6 s here)
    assert (
        _raw_post(
            srv, "/api/label", json.dumps(_label("long_take", t_start_s=5.0, t_end_s=7.0)).encode()
        )[0]
        == 200
    )


def test_idle_half_sent_requests_time_out(served, monkeypatch):
    import socket
    import time

    import readtheroom.evaluation.review.server as server

    srv, _, _ = served
    # the handler class's timeout is read at each new connection
    monkeypatch.setattr(server.Handler, "timeout", 0.5)
    idle = []
    for i in range(server.WORKERS + 4):  # more than the pool holds
        s = socket.create_connection(("127.0.0.1", srv.app.port), timeout=5)
        head = f"POST /api/verdict HTTP/1.1\r\nHost: 127.0.0.1:{srv.app.port}\r\n"
        if i % 2:  # half the body promised, then silence
            head += "Content-Type: application/json\r\nContent-Length: 100\r\n"
            head += f"{server.TOKEN_HEADER}: {srv.token}\r\n\r\n{{"
        s.sendall(head.encode())
        idle.append(s)
    t0 = time.monotonic()
    status, _, _ = _req(srv, "GET", "/api/events")  # still served, once the idle ones time out
    assert status == 200 and time.monotonic() - t0 < 5
    for s in idle:  # each was closed by the server
        s.settimeout(5)
        assert s.recv(65536) == b""
        s.close()
    alive = [t for t in threading.enumerate() if t.name.startswith("review")]
    assert len(alive) <= server.WORKERS


def test_a_burst_of_connections_waits_for_the_pool_in_the_listen_queue(tmp_path):
    """A server not accepting yet holds every connection of a burst in the kernel's queue
    and then serves each one. (socketserver's queue of 5 dropped the 7th on: its client
    hung in connect or was reset, as the 20 verdicts below were on a loaded machine.)"""
    import socket

    import readtheroom.evaluation.review.server as server

    srv = ReviewServer(build_run(tmp_path), port=0)  # listening; its accept loop not started
    burst = []
    try:
        for _ in range(3 * server.WORKERS):
            # the kernel completes the handshake at once, or never for a full queue
            burst.append(socket.create_connection(("127.0.0.1", srv.app.port), timeout=5))
        srv.start()
        head = f"GET /api/events HTTP/1.0\r\nHost: 127.0.0.1:{srv.app.port}\r\n\r\n"
        for s in burst:
            s.sendall(head.encode())
        for s in burst:
            with s.makefile("rb") as reply:
                assert reply.readline().startswith(b"HTTP/1.0 200")
    finally:
        for s in burst:
            s.close()
        srv.close()


def test_concurrent_verdicts_are_all_kept_across_a_restart(tmp_path):
    from concurrent.futures import ThreadPoolExecutor

    root = build_run(tmp_path)
    with (root / "ep1" / "events.jsonl").open("a") as fh:  # 20 events in all
        for i in range(16):
            fh.write(json.dumps({"event_id": f"x{i:02d}", "kind": "gaze", "track_id": 1}) + "\n")
    with ReviewServer(root, port=0) as srv:
        keys = [i["key"] for i in json.loads(_req(srv, "GET", "/api/events")[2])["items"]]
        assert len(keys) == 20

        def post(n):
            body = {"key": keys[n], "invented": n, "log_correct": n % 2 == 0, "note": f"n{n}"}
            return _req(srv, "POST", "/api/verdict", body, _write_headers(srv))[0]

        with ThreadPoolExecutor(20) as pool:
            assert list(pool.map(post, range(20))) == [200] * 20
    with ReviewServer(root, port=0) as again:  # a restart: a new process would read the same file
        items = json.loads(_req(again, "GET", "/api/events")[2])["items"]
    got = {i["key"]: i["verdict"] for i in items}
    for n, key in enumerate(keys):
        assert (got[key]["invented"], got[key]["log_correct"], got[key]["note"]) == (
            n,
            n % 2 == 0,
            f"n{n}",
        )
