"""The HTTP API: the turns over HTTP, and clear JSON errors for bad messages that change nothing."""

from __future__ import annotations

import errno
import itertools
import json
import socket
import sqlite3
import warnings
from collections.abc import Iterator
from typing import Any

import pytest

httpx = pytest.importorskip("httpx")
pytest.importorskip("fastapi")

import anyio  # noqa: E402

with warnings.catch_warnings():  # starlette's notice about httpx's successor
    warnings.simplefilter("ignore")
    from fastapi.testclient import TestClient
    from starlette.types import Message
from web_helpers import LiveServer, plan  # noqa: E402

from choicelfd.web import TeachingConsole  # noqa: E402
from choicelfd.web.app import MAX_BODY_BYTES, create_app  # noqa: E402

JSON = {"content-type": "application/json"}


@pytest.fixture
def client(console: TeachingConsole) -> Iterator[TestClient]:
    with TestClient(create_app(console), base_url="http://127.0.0.1") as c:
        yield c


def test_page_and_static_files_are_served(client: TestClient) -> None:
    page = client.get("/")
    assert page.status_code == 200 and "teaching console" in page.text
    assert client.get("/static/app.js").status_code == 200
    assert client.get("/static/style.css").status_code == 200


def test_a_session_over_http(client: TestClient) -> None:
    st = client.post("/api/reset", json={}).json()
    assert st["phase"] == "ready"
    for _ in range(25):
        st = client.post("/api/step", json={}).json()
        if st["phase"] == "asking":
            r = client.post(
                "/api/demonstrate", json={"action": plan(st), "request": st["request"]["id"]}
            )
            assert r.status_code == 200
            st = r.json()
        if st["phase"] == "done":
            st = client.post("/api/reset", json={}).json()
    records = client.get("/api/records").json()
    assert records["counts"]["ce"] == st["counts"]["ce"] > 0
    assert len(records["demonstrations"]) == st["counts"]["demonstrations"]
    pmap = client.get("/api/map").json()
    assert len(pmap["label"]) == pmap["rows"] * pmap["cols"] == len(pmap["ask"])
    export = client.get("/api/export")
    assert export.status_code == 200
    assert json.loads(export.text.splitlines()[0])["format"] == "choicelfd-trials"


@pytest.mark.parametrize(
    ("path", "kwargs", "status", "code", "field"),
    [
        (
            "/api/demonstrate",
            {"content": b"{not json", "headers": {"content-type": "application/json"}},
            400,
            "malformed",
            None,
        ),
        ("/api/demonstrate", {"json": ["F"]}, 400, "malformed", None),
        (
            "/api/demonstrate",
            {"json": {"action": "F", "request": "0-0", "extra": 1}},
            400,
            "unknown_field",
            "extra",
        ),
        ("/api/demonstrate", {"json": {"action": "F"}}, 422, "missing_field", "request"),
        (
            "/api/demonstrate",
            {
                "content": b'{"action": "F", "request": "0-0"}',
                "headers": {"content-type": "text/plain"},
            },
            415,
            "unsupported_media_type",
            None,
        ),
        (
            "/api/demonstrate",
            {"json": {"action": "Backwards", "request": "0-0"}},
            422,
            "unknown_action",
            "action",
        ),
        (
            "/api/demonstrate",
            {"json": {"action": "F", "request": "9-9"}},
            409,
            "stale_request",
            "request",
        ),
        ("/api/correct", {"json": {"action": "L", "step": 1}}, 409, "asking", None),
        ("/api/step", {"json": {}}, 409, "out_of_turn", None),
        ("/api/options", {"json": {"enabled": "no"}}, 422, "bad_enabled", "enabled"),
    ],
)
def test_bad_messages_get_a_clear_error_and_change_nothing(
    client: TestClient, path: str, kwargs: dict, status: int, code: str, field: str | None
) -> None:
    client.post("/api/reset", json={})
    st = client.post("/api/step", json={}).json()
    assert st["phase"] == "asking"  # no data yet: the robot asks
    if code == "unknown_action":
        kwargs["json"]["request"] = st["request"]["id"]
    before = client.get("/api/state").json()
    r = client.post(path, **kwargs)
    assert r.status_code == status, r.text
    err = r.json()["error"]
    assert err["code"] == code and err["message"]
    assert err.get("field") == field
    assert client.get("/api/state").json() == before
    assert client.get("/api/records").json()["demonstrations"] == []


def test_only_local_host_names_are_served(client: TestClient) -> None:
    assert client.get("/api/state", headers={"host": "evil.example"}).status_code == 400


# -- every error: JSON of one shape ---------------------------------------------------------------


def _error(r: httpx.Response, status: int, code: str) -> dict:
    assert r.status_code == status, r.text
    assert r.headers["content-type"] == "application/json", r.text
    err = r.json()["error"]
    assert set(r.json()) == {"error"}
    assert set(err) == {"status", "code", "message", "field"}
    assert err["status"] == status and err["code"] == code and err["message"]
    return err


@pytest.mark.parametrize(
    ("method", "path", "headers", "status", "code"),
    [
        ("GET", "/no/such/page", {}, 404, "not_found"),
        ("GET", "/static/missing.js", {}, 404, "not_found"),
        ("GET", "/openapi.json", {}, 404, "not_found"),
        ("GET", "/docs", {}, 404, "not_found"),
        ("GET", "/api/reset", {}, 405, "method_not_allowed"),
        ("POST", "/api/state", {}, 405, "method_not_allowed"),
        ("GET", "/api/state", {"host": "evil.example"}, 400, "bad_host"),
        ("POST", "/api/reset", {"host": "evil.example:8000"}, 400, "bad_host"),
        ("POST", "/api/reset", {"content-length": "a lot"}, 400, "bad_request"),
    ],
)
def test_every_error_is_json_of_one_shape(
    client: TestClient, method: str, path: str, headers: dict, status: int, code: str
) -> None:
    _error(client.request(method, path, headers=headers), status, code)


def test_a_refused_message_has_the_same_shape(client: TestClient) -> None:
    err = _error(client.post("/api/step", json={}), 409, "out_of_turn")
    assert err["field"] is None
    err = _error(client.post("/api/options", json={"enabled": "no"}), 422, "bad_enabled")
    assert err["field"] == "enabled"


@pytest.mark.parametrize(
    "body",
    [
        b'{"enabled": ' + b"9" * 5000 + b"}",  # over Python's int-conversion limit
        b"[" * 5000 + b"]" * 5000,  # too deep for the JSON reader
        b'{"enabled": ' + b"[" * 5000 + b"]" * 5000 + b"}",
        b'{"enabled": NaN}',  # not JSON
        b'{"enabled": -Infinity}',
    ],
)
def test_unreadable_numbers_and_nesting_are_a_json_400(client: TestClient, body: bytes) -> None:
    before = client.get("/api/state").json()
    r = client.post("/api/options", content=body, headers={"content-type": "application/json"})
    _error(r, 400, "malformed")
    assert client.get("/api/state").json() == before


def test_bodies_over_the_limit_are_refused_without_being_read(client: TestClient) -> None:
    st = client.post("/api/reset", json={}).json()
    st = client.post("/api/step", json={}).json()
    before = client.get("/api/records").json()
    chunk = b" " * 4096
    sent = 0

    def body(n_chunks: int) -> Iterator[bytes]:
        nonlocal sent
        yield b'{"action": "F", "request": "' + st["request"]["id"].encode() + b'"'
        for _ in range(n_chunks):
            sent += 1
            yield chunk
        yield b"}"

    # 100,000 nested brackets, sent whole: over the limit.
    deep = b"[" * 100_000 + b"]" * 100_000
    r = client.post("/api/demonstrate", content=deep, headers=JSON)
    _error(r, 413, "body_too_large")
    # A declared 500 MB body is refused from its Content-Length: not one chunk is read.
    r = client.post(
        "/api/demonstrate",
        content=body(128_000),
        headers={"content-type": "application/json", "content-length": str(500 * 2**20)},
    )
    assert "Content-Length 524288000" in _error(r, 413, "body_too_large")["message"]
    assert sent == 0
    assert client.get("/api/records").json() == before
    # Whitespace keeps a body valid JSON: under the limit, the same message is accepted.
    r = client.post("/api/demonstrate", content=body(2), headers=JSON)
    assert r.status_code == 200, r.text
    assert client.get("/api/records").json()["counts"]["demonstrations"] == 1


def _asgi_post(app: Any, path: str, chunks: Iterator[bytes]) -> tuple[int, dict, int]:
    """POST a streamed body straight to the ASGI app; the status, the JSON and chunks read."""
    read = 0
    sent: list[Message] = []

    async def receive() -> Message:
        nonlocal read
        try:
            chunk = next(chunks)
        except StopIteration:
            return {"type": "http.request", "body": b"", "more_body": False}
        read += 1
        return {"type": "http.request", "body": chunk, "more_body": True}

    async def send(message: Message) -> None:
        sent.append(message)

    scope = {
        "type": "http",
        "asgi": {"version": "3.0"},
        "http_version": "1.1",
        "method": "POST",
        "scheme": "http",
        "path": path,
        "raw_path": path.encode(),
        "query_string": b"",
        "root_path": "",
        "headers": [(b"host", b"127.0.0.1"), (b"content-type", b"application/json")],
        "client": ("127.0.0.1", 50000),
        "server": ("127.0.0.1", 8000),
    }
    anyio.run(app, scope, receive, send)
    status = next(m["status"] for m in sent if m["type"] == "http.response.start")
    body = b"".join(m.get("body", b"") for m in sent if m["type"] == "http.response.body")
    return status, json.loads(body), read


def test_a_streamed_body_is_cut_as_soon_as_it_passes_the_limit(console: TeachingConsole) -> None:
    app = create_app(console)
    long = itertools.repeat(b" " * 4096, 2560)  # a 10 MB chunked body
    status, body, read = _asgi_post(app, "/api/options", long)
    assert status == 413 and body["error"]["code"] == "body_too_large"
    assert read == MAX_BODY_BYTES // 4096 + 1  # not one chunk more than the limit needs
    status, body, read = _asgi_post(app, "/api/options", iter([b'{"enabled": ', b"false}"]))
    assert status == 200 and body["options"] is False and read == 2


def test_error_replies_do_not_echo_huge_values(client: TestClient) -> None:
    client.post("/api/reset", json={})
    st = client.post("/api/step", json={}).json()
    huge = "L" * 15_000
    for payload, code in [
        ({"action": huge, "request": st["request"]["id"]}, "unknown_action"),
        ({"action": "F", "request": huge}, "stale_request"),
        ({"action": "F", "request": st["request"]["id"], huge: 1}, "unknown_field"),
    ]:
        r = client.post("/api/demonstrate", json=payload)
        assert len(r.content) < 1000, r.content[:200]
        err = r.json()["error"]
        assert err["code"] == code and "characters in all" in err["message"]
        assert err["field"] is None or len(err["field"]) < 400


@pytest.mark.parametrize(
    "failure",
    [
        sqlite3.OperationalError("database or disk is full"),
        OSError(errno.ENOSPC, "No space left on device"),
    ],
)
def test_a_storage_failure_is_a_json_503_and_keeps_what_was_stored(
    client: TestClient,
    console: TeachingConsole,
    monkeypatch: pytest.MonkeyPatch,
    failure: Exception,
) -> None:
    st = client.post("/api/reset", json={}).json()
    st = client.post("/api/step", json={}).json()
    r = client.post("/api/demonstrate", json={"action": "F", "request": st["request"]["id"]})
    assert r.status_code == 200
    st = client.post("/api/step", json={}).json()
    before_state, before_records = st, client.get("/api/records").json()

    def full(*args: object, **kwargs: object) -> None:
        raise failure

    monkeypatch.setattr(console.store, "add_step", full)
    for _ in range(2):  # the same connection answers, again and again
        if st["phase"] == "asking":
            r = client.post(
                "/api/demonstrate", json={"action": "F", "request": st["request"]["id"]}
            )
        else:
            r = client.post("/api/step", json={})
        err = _error(r, 503, "storage_failed")
        assert str(failure) in err["message"] and "kept" in err["message"]
        assert client.get("/api/state").json() == before_state
        assert client.get("/api/records").json() == before_records
    monkeypatch.undo()  # space again: the turn goes through
    if st["phase"] == "asking":
        r = client.post("/api/demonstrate", json={"action": "F", "request": st["request"]["id"]})
    else:
        r = client.post("/api/step", json={})
    assert r.status_code == 200, r.text
    assert (
        client.get("/api/records").json()["counts"]["steps"]
        == before_records["counts"]["steps"] + 1
    )


def test_a_really_full_database_is_a_json_503_that_loses_nothing(
    client: TestClient, console: TeachingConsole
) -> None:
    conn = console.store._conn
    assert conn is not None
    client.post("/api/reset", json={})
    (pages,) = conn.execute("PRAGMA page_count").fetchone()
    conn.execute(f"PRAGMA max_page_count = {pages}")  # SQLite's SQLITE_FULL, as on a full disk

    def turn() -> httpx.Response:
        st = client.get("/api/state").json()
        if st["phase"] == "done":
            return client.post("/api/reset", json={})
        if st["phase"] == "asking":
            body = {"action": plan(st), "request": st["request"]["id"]}
            return client.post("/api/demonstrate", json=body)
        return client.post("/api/step", json={})

    acked = 0
    for _ in range(400):
        r = turn()
        if r.status_code != 200:
            break
        acked = r.json()["counts"]["demonstrations"]
    err = _error(r, 503, "storage_failed")
    assert "full" in err["message"]
    records = client.get("/api/records").json()
    assert records["counts"]["demonstrations"] == acked == console.learner.n_demonstrations
    conn.execute(f"PRAGMA max_page_count = {100 * pages}")  # space again: the turns go on
    for _ in range(5):
        assert turn().status_code == 200
    with_space = client.get("/api/records").json()
    assert with_space["demonstrations"][:acked] == records["demonstrations"]


def test_a_bug_is_a_json_500(
    client: TestClient, console: TeachingConsole, monkeypatch: pytest.MonkeyPatch
) -> None:

    def broken() -> None:
        raise RuntimeError("a bug")

    monkeypatch.setattr(console, "policy_map", broken)
    _error(client.get("/api/map"), 500, "internal_error")
    assert client.get("/api/state").status_code == 200


# -- the same, through a real server --------------------------------------------------------------


def _exchange(sock: socket.socket, request: bytes) -> tuple[int, dict[str, str], dict]:
    """Send ``request`` and read one HTTP reply (status, headers, JSON body)."""
    sock.sendall(request)
    data = b""
    while b"\r\n\r\n" not in data:
        data += _recv(sock)
    head, _, rest = data.partition(b"\r\n\r\n")
    lines = head.decode("latin-1").split("\r\n")
    headers = {k.lower(): v.strip() for k, v in (line.split(":", 1) for line in lines[1:])}
    while len(rest) < int(headers["content-length"]):
        rest += _recv(sock)
    return int(lines[0].split()[1]), headers, json.loads(rest)


def _recv(sock: socket.socket) -> bytes:
    chunk = sock.recv(65536)
    if not chunk:
        raise ConnectionError("the server closed the connection")
    return chunk


def _connect(server: LiveServer) -> socket.socket:
    host, port = server.url.split("//")[1].rstrip("/").split(":")
    return socket.create_connection((host, int(port)), timeout=20)


def test_a_real_server_refuses_a_huge_body_without_reading_it(live_console: LiveServer) -> None:
    head = b"POST /api/options HTTP/1.1\r\nHost: 127.0.0.1\r\nContent-Type: application/json\r\n"
    with _connect(live_console) as sock:  # 500 MB announced, none sent
        status, headers, body = _exchange(sock, head + b"Content-Length: 524288000\r\n\r\n")
        assert status == 413 and body["error"]["code"] == "body_too_large"
        assert headers["connection"] == "close"
    with _connect(live_console) as sock:  # chunked, without end: cut after the limit
        sock.sendall(head + b"Transfer-Encoding: chunked\r\n\r\n")
        chunk = b"%x\r\n%s\r\n" % (65536, b" " * 65536)
        sent = 0
        sock.settimeout(0.01)
        reply = b""
        while sent < 64 * 2**20:
            try:
                reply += sock.recv(65536)
                break
            except TimeoutError:
                pass
            try:
                sock.sendall(chunk)
            except (BrokenPipeError, ConnectionResetError):
                break
            sent += 65536
        sock.settimeout(20)
        if not reply:
            reply = sock.recv(65536)
        assert reply.startswith(b"HTTP/1.1 413"), reply[:200]
        assert sent < 32 * 2**20  # what socket buffers took, not the whole body
    assert live_console.console.state()["options"] is True


def test_a_real_server_keeps_the_connection_after_a_storage_failure(
    live_console: LiveServer, monkeypatch: pytest.MonkeyPatch
) -> None:
    def full(*args: object, **kwargs: object) -> None:
        raise sqlite3.OperationalError("database or disk is full")

    request = (
        b"POST /api/reset HTTP/1.1\r\nHost: 127.0.0.1\r\nContent-Type: application/json\r\n"
        b"Content-Length: 2\r\n\r\n{}"
    )
    with _connect(live_console) as sock:
        monkeypatch.setattr(live_console.console.store, "begin_trial", full)
        status, headers, body = _exchange(sock, request)
        assert status == 503 and body["error"]["code"] == "storage_failed"
        assert headers.get("connection") != "close"
        monkeypatch.undo()
        status, _, body = _exchange(sock, request)  # the same connection, space again
        assert status == 200 and body["phase"] == "ready"
