"""Stopping ``choicelfd teach``: SIGTERM cleans up as Ctrl-C (SIGINT) does."""

from __future__ import annotations

import signal
from pathlib import Path

import pytest

pytest.importorskip("httpx")
pytest.importorskip("uvicorn")

from web_helpers import Server, plan

from choicelfd.web.session import SessionStore


@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGINT])
def test_a_stop_signal_closes_the_session_cleanly(tmp_path: Path, signum: int) -> None:
    session = tmp_path / "session.sqlite"
    server = Server(session)
    try:
        st = server.post("/api/reset", {})
        demonstrations = 0
        for _ in range(12):  # a trial under way, with demonstrations in the log
            st = server.post("/api/step", {})
            if st["phase"] == "asking":
                action = plan(st)
                st = server.post(
                    "/api/demonstrate", {"action": action, "request": st["request"]["id"]}
                )
                demonstrations += 1
        assert st["phase"] != "done" and demonstrations > 0
        server.proc.send_signal(signum)
        assert server.proc.wait(30) == 0  # a clean exit, not death by the signal
    finally:
        if server.proc.poll() is None:
            server.kill()
        server.http.close()
    # The write-ahead log was checkpointed into the file, the lock released, the trial closed.
    assert not Path(f"{session}-wal").exists() and not Path(f"{session}-shm").exists()
    assert not Path(f"{session}.lock").exists()
    with SessionStore(session) as store:
        assert [t.outcome for t in store.trials()] == ["interrupted"]
        assert store.counts()["demonstrations"] == demonstrations
