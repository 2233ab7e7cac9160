"""The session file: durable settings, what it stores, resuming and exporting."""

from __future__ import annotations

import os
import shutil
import signal
import sqlite3
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest

from choicelfd.data import TrialLibrary
from choicelfd.envs import Action
from choicelfd.web.session import (
    SESSION_FORMAT,
    SessionError,
    SessionInUseError,
    SessionStore,
)


def _step(store: SessionStore, trial: int, t: int, source: str, action: str = "F") -> int:
    return store.add_step(
        trial=trial,
        t=t,
        state=(1000.0 - 100 * t, 3.5),
        true_state=(1001.0 - 100 * t, 0.5),
        action=action,
        source=source,
        valid_actions=frozenset({Action.F}),
    )


def test_new_session_is_wal_with_full_sync(session_path: Path) -> None:
    with SessionStore(session_path, seed=7) as store:
        assert store.seed == 7
        assert store.options is True
        mode = store._conn.execute("PRAGMA journal_mode").fetchone()[0]
        sync = store._conn.execute("PRAGMA synchronous").fetchone()[0]
    assert (mode, sync) == ("wal", 2)  # 2 = FULL: every commit is fsynced
    # WAL is persistent: another connection sees it too
    assert sqlite3.connect(session_path).execute("PRAGMA journal_mode").fetchone()[0] == "wal"


def test_steps_and_demonstrations_survive_reopening(session_path: Path) -> None:
    with SessionStore(session_path, seed=3) as store:
        trial = store.begin_trial(seed=11)
        _step(store, trial, 0, "ce")
        auto = _step(store, trial, 1, "autonomous")
        store.correct_step(auto, "L")
        _step(store, trial, 2, "autonomous")
        store.end_trial(trial, "succeeded", (-200.0, 250.0), (-210.0, 240.0))
        store.set_options(False)
    with SessionStore(session_path, seed=99) as store:  # an existing session keeps its seed
        assert store.seed == 3
        assert store.options is False
        demos = store.demonstrations()
        assert [(d.action, d.source) for d in demos] == [(Action.F, "ce"), (Action.L, "cd")]
        assert demos[1].state == (900.0, 3.5)  # the decision-time state of the corrected step
        steps = store.steps()
        assert [s.source for s in steps] == ["ce", "cd", "autonomous"]
        assert steps[1].action is Action.L and steps[1].policy_action is Action.F
        counts = store.counts()
        assert (counts["ce"], counts["cd"], counts["autonomous"]) == (1, 1, 1)
        assert counts["demonstrations"] == 2 and counts["succeeded"] == 1
        X, y = store.training_data()
        np.testing.assert_array_equal(X, [[1000.0, 3.5], [900.0, 3.5]])
        assert y == [Action.F, Action.L]


def test_a_failed_transaction_stores_nothing(session_path: Path) -> None:
    with SessionStore(session_path) as store:
        trial = store.begin_trial(seed=0)
        with pytest.raises(RuntimeError), store.transaction():
            _step(store, trial, 0, "ce")
            raise RuntimeError("retraining failed")
        assert store.steps() == [] and store.demonstrations() == []


def test_only_an_autonomous_step_can_be_corrected(session_path: Path) -> None:
    with SessionStore(session_path) as store:
        trial = store.begin_trial(seed=0)
        ce = _step(store, trial, 0, "ce")
        with pytest.raises(ValueError, match="only an autonomous step"):
            store.correct_step(ce, "L")
        with pytest.raises(ValueError, match="no step 99"):
            store.correct_step(99, "L")
        with pytest.raises(ValueError, match="one of F, L, R"):
            store.correct_step(ce, "X")
        assert len(store.demonstrations()) == 1


def test_a_file_that_is_not_a_session_is_refused(tmp_path: Path) -> None:
    other = tmp_path / "other.sqlite"
    sqlite3.connect(other).execute("CREATE TABLE t (x)").connection.commit()
    with pytest.raises(ValueError, match="not a choicelfd session"):
        SessionStore(other)
    text = tmp_path / "notes.txt"
    text.write_text("hello, this is not a database at all" * 40)
    with pytest.raises(ValueError, match="not a choicelfd session"):
        SessionStore(text)
    with pytest.raises(ValueError, match="seed"):
        SessionStore(tmp_path / "new.sqlite", seed=-1)


def test_export_is_a_library_that_round_trips(session_path: Path, tmp_path: Path) -> None:
    with SessionStore(session_path, seed=5) as store:
        t0 = store.begin_trial(seed=1)
        _step(store, t0, 0, "ce")
        _step(store, t0, 1, "autonomous", "L")
        store.end_trial(t0, "failed", (50.0, 60.0), (40.0, 70.0))
        store.begin_trial(seed=2)  # no steps: not exported
        t2 = store.begin_trial(seed=3)
        _step(store, t2, 0, "ce", "R")
        path = store.export(tmp_path / "session.jsonl")
        meta = dict(store._conn.execute("SELECT key, value FROM meta").fetchall())
    assert meta["format"] == SESSION_FORMAT
    lib = TrialLibrary.load(path)
    assert len(lib) == 2
    first, second = lib
    assert [s.action for s in first.steps] == [Action.F, Action.L]
    assert first.collided and not first.passed and first.side is Action.L
    assert first.final_true_state == (40.0, 70.0)
    assert second.truncated and second.side is Action.R  # still running: cut short
    assert lib.config["source"] == "choicelfd teach" and lib.config["seed"] == 5
    assert first.steps[0].state == (1000.0, 3.5) and first.steps[0].true_state == (1001.0, 0.5)


# -- one writer at a time ------------------------------------------------------------------------


def test_a_second_store_on_the_same_file_is_refused_until_the_first_closes(
    session_path: Path,
) -> None:
    first = SessionStore(session_path, seed=1)
    first.begin_trial(seed=5)
    with pytest.raises(SessionInUseError, match=r"already open in another choicelfd teach"):
        SessionStore(session_path)
    with pytest.raises(SessionInUseError, match=rf"process {os.getpid()}"):
        SessionStore(session_path, seed=1)
    assert first.counts()["trials"] == 1  # the refused opener changed nothing
    first.close()
    assert not session_path.with_name(session_path.name + ".lock").exists()
    with SessionStore(session_path) as second:
        assert [t.seed for t in second.trials()] == [5]


@pytest.mark.skipif(not hasattr(os, "fork"), reason="needs os.fork")
def test_the_lock_is_freed_when_its_process_is_killed(session_path: Path) -> None:
    ready_r, ready_w = os.pipe()
    pid = os.fork()
    if pid == 0:  # the holder: open the session, say so, and wait to be killed
        try:
            store = SessionStore(session_path)
            store.begin_trial(seed=3)
            os.write(ready_w, b"ready")
            time.sleep(120)
        finally:
            os._exit(0)
    try:
        os.close(ready_w)
        assert os.read(ready_r, 5) == b"ready"
        with pytest.raises(SessionInUseError, match=rf"process {pid}\)"):
            SessionStore(session_path)
    finally:
        os.kill(pid, signal.SIGKILL)
        os.waitpid(pid, 0)
        os.close(ready_r)
    # SIGKILL: no clean-up ran, but the OS freed the lock (held on the session file itself).
    assert not session_path.with_name(session_path.name + ".lock").exists()
    with SessionStore(session_path) as store:
        assert [t.seed for t in store.trials()] == [3]


# -- files that cannot be used --------------------------------------------------------------------


def _session_with_steps(path: Path, n: int = 300) -> None:
    with SessionStore(path, seed=4) as store:
        trial = store.begin_trial(seed=1)
        with store.transaction():
            for t in range(n):
                _step(store, trial, t, "ce" if t % 3 == 0 else "autonomous")


def _refused(path: Path, match: str) -> None:
    before = path.read_bytes() if path.is_file() else None
    with pytest.raises(SessionError, match=match):
        SessionStore(path)
    if before is not None:
        assert path.read_bytes() == before  # nothing changed in the file
    assert not path.with_name(path.name + ".lock").exists()  # nor a lock left behind


def test_a_missing_directory_is_named(tmp_path: Path) -> None:
    path = tmp_path / "no-such-dir" / "session.sqlite"
    _refused(path, r"the directory .*no-such-dir does not exist")
    assert not path.parent.exists()


def test_a_damaged_page_is_refused_at_opening(session_path: Path) -> None:
    _session_with_steps(session_path)
    good = session_path.read_bytes()
    page = 4096
    n_pages = len(good) // page
    assert n_pages >= 5
    for p in range(1, n_pages):  # every b-tree page after the first: its page-type byte
        damaged = bytearray(good)
        damaged[p * page] = 0xFF
        session_path.write_bytes(bytes(damaged))
        _refused(session_path, r"is damaged \(")
    session_path.write_bytes(good)
    with SessionStore(session_path) as store:
        assert store.counts()["steps"] == 300


def test_a_file_that_is_not_a_database_is_refused(tmp_path: Path) -> None:
    path = tmp_path / "noise.sqlite"
    path.write_bytes(np.random.default_rng(0).bytes(10_000))
    _refused(path, r"not a choicelfd session file \(file is not a database\)")


def test_a_read_only_session_is_refused_at_opening(session_path: Path) -> None:
    _session_with_steps(session_path, 5)
    session_path.chmod(0o444)
    try:
        if os.access(session_path, os.W_OK):
            pytest.skip("this user (root) can write a read-only file")
        _refused(session_path, r"is read-only \(attempt to write a readonly database\)")
    finally:
        session_path.chmod(0o644)


def test_an_immutable_session_is_refused_at_opening(session_path: Path) -> None:
    _session_with_steps(session_path, 5)
    if shutil.which("chattr") is None:
        pytest.skip("no chattr")
    done = subprocess.run(["chattr", "+i", str(session_path)], capture_output=True)
    if done.returncode != 0:
        pytest.skip(f"cannot make a file immutable here: {done.stderr!r}")
    try:
        _refused(session_path, r"is read-only \(attempt to write a readonly database\)")
    finally:
        subprocess.run(["chattr", "-i", str(session_path)], check=True)
    with SessionStore(session_path) as store:
        assert store.counts()["steps"] == 5


def test_a_full_disk_keeps_what_was_stored_and_the_store_recovers(session_path: Path) -> None:
    with SessionStore(session_path, seed=0) as store:
        trial = store.begin_trial(seed=1)
        # SQLite's own size cap stands in for a full disk: the same SQLITE_FULL error.
        (pages,) = store._conn.execute("PRAGMA page_count").fetchone()
        store._conn.execute(f"PRAGMA max_page_count = {pages}")
        stored = 0
        with pytest.raises(sqlite3.OperationalError, match="full"):
            for t in range(1000):
                _step(store, trial, t, "ce")
                stored += 1
        assert 0 < stored < 1000
        assert not store._conn.in_transaction
        assert store.counts()["steps"] == store.counts()["demonstrations"] == stored
        store._conn.execute(f"PRAGMA max_page_count = {10 * pages + 1000}")  # space again
        _step(store, trial, stored, "ce")
    with SessionStore(session_path) as store:
        assert [s.t for s in store.steps()] == list(range(stored + 1))
