"""kill -9 of a real server loses nothing acknowledged, and a restart resumes the same policy."""

from __future__ import annotations

import contextlib
import threading
from pathlib import Path
from typing import Any

import pytest

pytest.importorskip("httpx")
pytest.importorskip("uvicorn")

from web_helpers import Server, other, plan

from choicelfd.web.session import SessionStore


def drive(server: Server, n_steps: int, acked: list[tuple[tuple[float, float], str, str]]) -> dict:
    """Teach for ``n_steps``; append every acknowledged demonstration to ``acked``."""
    st = server.http.get("/api/state").json()
    n_auto = 0
    for _ in range(n_steps):
        if st["phase"] in ("idle", "done"):
            st = server.post("/api/reset", {})
        seen = tuple(st["robot"]["observed"])  # what the robot decides on
        st = server.post("/api/step", {})
        if st["phase"] == "asking":
            req, action = st["request"], plan(st)
            st = server.post("/api/demonstrate", {"action": action, "request": req["id"]})
            acked.append((tuple(req["state"]), action, "ce"))
        elif st["last_step"]["source"] == "autonomous":
            n_auto += 1
            if n_auto % 7 == 1:
                last = st["last_step"]
                fix = other(last["action"])
                st = server.post("/api/correct", {"action": fix, "step": last["id"]})
                acked.append((seen, fix, "cd"))
    return st


def stored(session: Path) -> list[tuple[tuple[float, float], str, str]]:
    with SessionStore(session) as store:
        return [(d.state, d.action.name, d.source) for d in store.demonstrations()]


def same(acked: list, rows: list) -> bool:
    """Every acknowledged demonstration is stored, in order, with its decision-time state."""
    return acked == rows[: len(acked)]


def test_kill_9_loses_nothing_acknowledged_and_resumes_the_same_policy(tmp_path: Path) -> None:
    session = tmp_path / "session.sqlite"
    acked: list = []
    server = Server(session)
    try:
        st = drive(server, 45, acked)
        policy_before = server.http.get("/api/map").json()
    finally:
        server.kill()
    assert st["counts"]["cd"] > 0 and len(acked) == st["counts"]["demonstrations"]
    rows = stored(session)
    assert len(rows) == len(acked) and same(acked, rows)

    # A restart on the same file: the same counters and the same policy, everywhere on the map.
    server = Server(session)
    try:
        again = server.http.get("/api/state").json()
        policy_after = server.http.get("/api/map").json()
        assert again["counts"] == {**st["counts"]}
        for key in ("labels", "label", "ask", "demonstrations"):
            assert policy_after[key] == policy_before[key], key
        # Now kill it while a demonstration may be in flight.
        st = drive(server, 15, acked)
        if st["phase"] in ("idle", "done"):
            st = server.post("/api/reset", {})
        while st["phase"] != "asking":
            st = server.post("/api/step", {})
            if st["phase"] == "done":
                st = server.post("/api/reset", {})
        body = {"action": plan(st), "request": st["request"]["id"]}
        flight = threading.Thread(target=lambda: _try_post(server, body))
        flight.start()
    finally:
        server.kill()
    flight.join(10)
    rows = stored(session)
    assert len(rows) >= len(acked) and same(acked, rows)  # the one in flight may or may not be
    with SessionStore(session) as store:
        assert store.trials()[-1].outcome is None  # left running: marked at the next start


def _try_post(server: Server, body: dict[str, Any]) -> None:
    with contextlib.suppress(Exception):  # the server died under it: unacknowledged
        server.http.post("/api/demonstrate", json=body)
