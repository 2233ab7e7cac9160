"""Fixtures of the teaching-console tests."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest
from web_helpers import LiveServer


@pytest.fixture
def session_path(tmp_path: Path) -> Path:
    return tmp_path / "session.sqlite"


@pytest.fixture
def live_console(session_path: Path) -> Iterator[LiveServer]:
    pytest.importorskip("fastapi")
    pytest.importorskip("uvicorn")
    from choicelfd.web import SessionStore, TeachingConsole

    store = SessionStore(session_path, seed=0)
    with LiveServer(TeachingConsole(store)) as server:
        yield server
    store.close()
