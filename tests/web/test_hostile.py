"""Hostile requests: another page's Origin, a forged Host, malformed HTTP; each refused as JSON."""

from __future__ import annotations

import json
import socket
import warnings
from collections.abc import Iterator

import pytest

pytest.importorskip("httpx")
pytest.importorskip("fastapi")

with warnings.catch_warnings():  # starlette's notice about httpx's successor
    warnings.simplefilter("ignore")
    from fastapi.testclient import TestClient
from web_helpers import Server

from choicelfd.web import TeachingConsole
from choicelfd.web.app import create_app


@pytest.fixture
def client(console: TeachingConsole) -> Iterator[TestClient]:
    with TestClient(create_app(console), base_url="http://127.0.0.1:8000") as c:
        yield c


def _refused(r: object, status: int, code: str) -> dict:
    assert r.status_code == status, r.text  # type: ignore[attr-defined]
    body = r.json()  # type: ignore[attr-defined]
    assert set(body) == {"error"} and set(body["error"]) == {"status", "code", "message", "field"}
    assert body["error"]["code"] == code and body["error"]["status"] == status
    return body["error"]


@pytest.mark.parametrize(
    "origin",
    [
        "http://evil.example",
        "null",
        "http://127.0.0.1:8001",  # another port is another origin
        "https://127.0.0.1:8000",
        "http://localhost:8000",  # the page was loaded from 127.0.0.1
        "http://127.0.0.1:8000.evil.example",
        "",
    ],
)
@pytest.mark.parametrize(
    ("path", "body"),
    [
        ("/api/reset", {}),
        ("/api/options", {"enabled": False}),
        ("/api/step", {}),
    ],
)
def test_a_post_from_another_origin_is_refused_and_changes_nothing(
    client: TestClient, console: TeachingConsole, origin: str, path: str, body: dict
) -> None:
    before = client.get("/api/state").json()
    err = _refused(client.post(path, json=body, headers={"origin": origin}), 403, "bad_origin")
    assert err["field"] == "origin" and repr(origin) in err["message"]
    assert client.get("/api/state").json() == before
    assert console.store.counts()["trials"] == 0 and console.store.options is True


def test_a_post_from_the_page_itself_or_without_origin_is_served(client: TestClient) -> None:
    r = client.post("/api/reset", json={}, headers={"origin": "http://127.0.0.1:8000"})
    assert r.status_code == 200 and r.json()["phase"] == "ready"
    r = client.post("/api/step", json={})  # no Origin: a script, not a browser page
    assert r.status_code == 200
    # A GET with a foreign Origin reads nothing the browser would hand to that page.
    assert client.get("/api/state", headers={"origin": "http://evil.example"}).status_code == 200


@pytest.mark.parametrize(
    "host",
    [
        "localhost:evil.example",
        "127.0.0.1:8000:8000",
        "127.0.0.1:99999",
        "127.0.0.1:",
        "127.0.0.1@evil.example",
        "evil.example#127.0.0.1",
        "[::1]",
        "[::1]:8000",
        "[127.0.0.1]",
        "localhost.",
        "",
    ],
)
def test_a_host_other_than_the_console_is_refused(client: TestClient, host: str) -> None:
    err = _refused(client.get("/api/state", headers={"host": host}), 400, "bad_host")
    assert repr(host) in err["message"] and err["field"] == "host"


def test_the_console_host_names_are_served_with_or_without_port(client: TestClient) -> None:
    for host in ("127.0.0.1", "127.0.0.1:8000", "localhost", "LOCALHOST:8000"):
        assert client.get("/api/state", headers={"host": host}).status_code == 200, host


# -- through `choicelfd teach` itself ------------------------------------------------------------


@pytest.fixture(scope="module")
def server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Server]:
    pytest.importorskip("uvicorn")
    srv = Server(tmp_path_factory.mktemp("hostile") / "session.sqlite")
    yield srv
    srv.kill()


def _raw(server: Server, request: bytes) -> tuple[int, dict[str, str], bytes]:
    """Send ``request`` as it is, read the reply to its end (the server closes after an error)."""
    host, port = server.url.split("//")[1].split(":")
    with socket.create_connection((host, int(port)), timeout=20) as sock:
        sock.sendall(request)
        data = b""
        while b"\r\n\r\n" not in data or len(data.partition(b"\r\n\r\n")[2]) < _length(data):
            chunk = sock.recv(65536)
            if not chunk:
                break
            data += chunk
    head, _, body = data.partition(b"\r\n\r\n")
    lines = head.decode("latin-1").split("\r\n")
    headers = {k.lower(): v.strip() for k, v in (line.split(":", 1) for line in lines[1:])}
    return int(lines[0].split()[1]), headers, body


def _length(data: bytes) -> int:
    for line in data.partition(b"\r\n\r\n")[0].split(b"\r\n")[1:]:
        key, _, value = line.partition(b":")
        if key.strip().lower() == b"content-length" and value.strip().isdigit():
            return int(value)
    return 1 << 30


@pytest.mark.parametrize(
    "request_bytes",
    [
        b"POST /api/reset HTTP/1.1\r\nHost: 127.0.0.1\r\nContent-Length: -1\r\n\r\n",
        b"POST /api/reset HTTP/1.1\r\nHost: 127.0.0.1\r\nContent-Length: lots\r\n\r\n",
        b"POST /api/reset HTTP/1.1\r\nHost: 127.0.0.1\r\nContent-Length: 1"
        + b"0" * 30
        + b"\r\n\r\n",
        b"POST /api/reset HTTP/1.1\r\nHost: 127.0.0.1\r\nContent-Length: 2\r\nContent-Length: 3"
        b"\r\n\r\n{}",
        b"GET /api/state HTTP/1.1\r\n\r\n",  # no Host
        b"GET /api/state HTTP/1.1\r\nHost: 127.0.0.1\r\nHost: 127.0.0.1\r\n\r\n",
        b"BREW /api/state\r\n\r\n",
        b"GET /api/state HTTP/1.1\r\nHost 127.0.0.1\r\n\r\n",
        b"\x16\x03\x01\x02\x00\x01\x00\x01\xfc\x03\x03" + b"\x00" * 40 + b"\r\n\r\n",  # TLS hello
    ],
)
def test_every_malformed_request_gets_the_one_json_error(
    server: Server, request_bytes: bytes
) -> None:
    status, headers, body = _raw(server, request_bytes)
    assert status == 400
    assert headers["content-type"] == "application/json", body
    err = json.loads(body)["error"]
    assert set(err) == {"status", "code", "message", "field"}
    assert err["status"] == 400 and err["code"] == "bad_request" and err["message"]
    assert "nothing was changed" in err["message"]
    assert server.http.get("/api/state").json()["counts"]["steps"] == 0


def test_a_real_server_refuses_a_foreign_origin_and_host(server: Server) -> None:
    r = server.http.post("/api/reset", json={}, headers={"origin": "http://evil.example"})
    assert r.status_code == 403 and r.json()["error"]["code"] == "bad_origin"
    r = server.http.get("/api/state", headers={"host": "[::1]"})
    assert r.status_code == 400 and "'[::1]'" in r.json()["error"]["message"]
    assert server.http.get("/api/state").json()["phase"] == "idle"
