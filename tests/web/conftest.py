"""Fixtures of the teaching-console tests."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from web_helpers import LiveServer


@pytest.fixture
def session_path(tmp_path: Path) -> Path:
    return tmp_path / "session.sqlite"


@pytest.fixture
def console(session_path: Path) -> Iterator[Any]:
    """An obstacle console over a new session (seed 0), closed after the test."""
    from choicelfd.web import SessionStore, TeachingConsole

    store = SessionStore(session_path, seed=0)
    yield TeachingConsole(store)
    store.close()


@pytest.fixture
def live_console(session_path: Path) -> Iterator[LiveServer]:
    pytest.importorskip("fastapi")
    pytest.importorskip("uvicorn")
    from choicelfd.web import SessionStore, TeachingConsole

    store = SessionStore(session_path, seed=0)
    with LiveServer(TeachingConsole(store)) as server:
        yield server
    store.close()
