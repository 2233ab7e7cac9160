"""A session file that is refused is left as it was: the same bytes, nothing made beside it."""

from __future__ import annotations

import shutil
import sqlite3
import subprocess
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from choicelfd.web.session import SessionError, SessionStore
from choicelfd.web.task_session import TaskSessionStore, open_session, session_domain


def _snapshot(directory: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(directory.iterdir()) if p.is_file()}


def _refused_untouched(path: Path, open_it: Callable[[], object], match: str) -> None:
    before = _snapshot(path.parent)
    with pytest.raises(SessionError, match=match):
        open_it()
    assert _snapshot(path.parent) == before  # the same bytes, and no -wal, -shm, -journal


def _other_program(path: Path, journal: str) -> Path:
    conn = sqlite3.connect(path)
    conn.execute(f"PRAGMA journal_mode={journal}")
    conn.execute("CREATE TABLE invoices (id INTEGER PRIMARY KEY, amount REAL)")
    conn.executemany("INSERT INTO invoices (amount) VALUES (?)", [(1.5,), (2.5,)])
    conn.commit()
    conn.close()
    return path


@pytest.mark.parametrize("journal", ["delete", "wal", "truncate"])
def test_another_programs_database_is_left_byte_for_byte(tmp_path: Path, journal: str) -> None:
    path = _other_program(tmp_path / "accounts.db", journal)
    before = _snapshot(tmp_path)  # with the empty -journal a truncating program leaves
    for open_it in (
        lambda: SessionStore(path),
        lambda: TaskSessionStore(path, domain="minigrid", actions=["LEFT"]),
        lambda: open_session(path),
    ):
        _refused_untouched(path, open_it, r"not a choicelfd session file \(no meta table\)")
    assert session_domain(path) is None
    assert _snapshot(tmp_path) == before


def test_a_database_with_a_foreign_meta_table_is_left_byte_for_byte(tmp_path: Path) -> None:
    path = tmp_path / "app.sqlite"
    conn = sqlite3.connect(path)
    conn.execute("PRAGMA journal_mode=wal")
    conn.execute("CREATE TABLE meta (key TEXT PRIMARY KEY, value TEXT)")
    conn.execute("INSERT INTO meta VALUES ('format', 'someone-else')")
    conn.commit()
    conn.close()
    _refused_untouched(path, lambda: SessionStore(path), r"format is 'someone-else'")


def _session(path: Path) -> Path:
    with SessionStore(path, seed=3) as store:
        trial = store.begin_trial(seed=1)
        store.add_step(
            trial=trial,
            t=0,
            state=(900.0, 10.0),
            true_state=(900.0, 12.0),
            action="F",
            source="ce",
            valid_actions=frozenset(),
        )
    return path


def test_a_session_of_an_unknown_version_is_left_byte_for_byte(tmp_path: Path) -> None:
    path = _session(tmp_path / "future.sqlite")
    conn = sqlite3.connect(path)
    conn.execute("UPDATE meta SET value = '9' WHERE key = 'version'")
    conn.commit()
    conn.close()
    _refused_untouched(path, lambda: SessionStore(path), r"version '9' is not supported")
    _refused_untouched(
        path,
        lambda: TaskSessionStore(path, domain="minigrid", actions=["LEFT"]),
        r"version '9' is not supported",
    )


def test_a_session_of_another_domain_is_left_byte_for_byte(tmp_path: Path) -> None:
    path = _session(tmp_path / "obstacle.sqlite")
    _refused_untouched(
        path,
        lambda: TaskSessionStore(path, domain="minigrid", actions=["LEFT"]),
        r"holds a session of the domain 'obstacle', not 'minigrid'",
    )
    _refused_untouched(
        path, lambda: SessionStore(path, actions=["F", "L"]), r"taught with the actions"
    )


def test_a_damaged_session_is_left_byte_for_byte(tmp_path: Path) -> None:
    path = tmp_path / "damaged.sqlite"
    with SessionStore(path, seed=4) as store:
        trial = store.begin_trial(seed=1)
        with store.transaction():
            for t in range(300):
                store.add_step(
                    trial=trial,
                    t=t,
                    state=(1000.0 - t, 3.5),
                    true_state=(1000.0 - t, 0.5),
                    action="F",
                    source="ce" if t % 3 == 0 else "autonomous",
                    valid_actions=frozenset(),
                )
    data = bytearray(path.read_bytes())
    data[2 * 4096] = 0xFF  # the page-type byte of page 3
    path.write_bytes(bytes(data))
    _refused_untouched(path, lambda: SessionStore(path), r"is damaged \(")


def test_noise_is_left_byte_for_byte(tmp_path: Path) -> None:
    path = tmp_path / "noise.sqlite"
    path.write_bytes(np.random.default_rng(0).bytes(10_000))
    _refused_untouched(path, lambda: SessionStore(path), r"file is not a database")
    path.write_bytes(b"SQLite format 3\x00" + np.random.default_rng(1).bytes(10_000))
    _refused_untouched(path, lambda: SessionStore(path), r"file is not a database")


def test_an_immutable_session_gets_no_side_files(tmp_path: Path) -> None:
    path = _session(tmp_path / "frozen.sqlite")
    if shutil.which("chattr") is None:
        pytest.skip("no chattr")
    done = subprocess.run(["chattr", "+i", str(path)], capture_output=True)
    if done.returncode != 0:
        pytest.skip(f"cannot make a file immutable here: {done.stderr!r}")
    try:
        _refused_untouched(path, lambda: SessionStore(path), r"is read-only")
    finally:
        subprocess.run(["chattr", "-i", str(path)], check=True)
