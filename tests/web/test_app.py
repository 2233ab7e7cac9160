"""The HTTP API: the turns over HTTP, and clear 4xx errors for bad messages that change nothing."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest

pytest.importorskip("fastapi")
pytest.importorskip("httpx")

import warnings

with warnings.catch_warnings():  # starlette's notice about httpx's successor
    warnings.simplefilter("ignore")
    from fastapi.testclient import TestClient
from web_helpers import plan

from choicelfd.web import SessionStore, TeachingConsole
from choicelfd.web.app import create_app


@pytest.fixture
def client(session_path: Path) -> Iterator[TestClient]:
    store = SessionStore(session_path, seed=0)
    with TestClient(create_app(TeachingConsole(store)), base_url="http://127.0.0.1") as c:
        yield c
    store.close()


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
    assert export.status_code == 200 and export.text.startswith('{"config"')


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
