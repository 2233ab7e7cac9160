"""One writer per session file, whatever name it is opened by: the lock is on the file itself."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest

from choicelfd.web.session import SessionInUseError, SessionStore

_HOLD = """
import sys, time
from choicelfd.web.session import SessionStore
store = SessionStore(sys.argv[1], seed=0)
store.begin_trial(seed=1)
print("ready", flush=True)
time.sleep(300)
"""


@pytest.fixture
def held(session_path: Path) -> Iterator[subprocess.Popen[str]]:
    """Another process holding ``session_path`` open (a console that is serving it)."""
    proc = subprocess.Popen(
        [sys.executable, "-c", _HOLD, str(session_path)], stdout=subprocess.PIPE, text=True
    )
    try:
        assert proc.stdout is not None and proc.stdout.readline().strip() == "ready"
        yield proc
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait(10)
        if proc.stdout is not None:
            proc.stdout.close()


def _names(session_path: Path) -> list[Path]:
    """Other names of ``session_path``: a symbolic link, a hard link, a relative path."""
    symlink = session_path.with_name("link.sqlite")
    symlink.symlink_to(session_path)
    chain = session_path.with_name("link-to-link.sqlite")
    chain.symlink_to(symlink.name)
    hardlink = session_path.parent / "sub" / "hard.sqlite"
    hardlink.parent.mkdir()
    os.link(session_path, hardlink)
    dotted = session_path.parent / "sub" / ".." / session_path.name
    return [symlink, chain, hardlink, dotted, Path(os.path.relpath(session_path))]


def test_another_process_holding_the_file_refuses_every_other_name(
    session_path: Path, held: subprocess.Popen[str]
) -> None:
    before = session_path.read_bytes()
    for name in _names(session_path):
        with pytest.raises(SessionInUseError, match=rf"already open .*process {held.pid}\)"):
            SessionStore(name)
    assert session_path.read_bytes() == before
    held.send_signal(signal.SIGKILL)  # the holder dies: its lock goes with it
    held.wait(10)
    with SessionStore(session_path.with_name("link.sqlite")) as store:
        assert [t.seed for t in store.trials()] == [1]


def test_a_store_in_the_same_process_refuses_every_other_name(session_path: Path) -> None:
    with SessionStore(session_path, seed=0) as first:
        first.begin_trial(seed=2)
        for name in _names(session_path):
            with pytest.raises(SessionInUseError, match=rf"process {os.getpid()}, this one"):
                SessionStore(name)
        first.begin_trial(seed=3)  # the first store is unharmed by the refusals
        assert first.counts()["trials"] == 2
    with SessionStore(session_path.parent / "sub" / "hard.sqlite") as again:
        assert [t.seed for t in again.trials()] == [2, 3]


def test_no_lock_file_is_left_beside_the_session(session_path: Path) -> None:
    with SessionStore(session_path) as store:
        store.begin_trial(seed=1)
        assert sorted(p.name for p in session_path.parent.iterdir() if "lock" in p.name) == []
    assert not session_path.with_name(session_path.name + ".lock").exists()
