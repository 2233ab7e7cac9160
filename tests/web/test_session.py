"""The session file: durable settings, what it stores, resuming and exporting."""

from __future__ import annotations

import sqlite3
from pathlib import Path

import numpy as np
import pytest

from choicelfd.data import TrialLibrary
from choicelfd.envs import Action
from choicelfd.web.session import SESSION_FORMAT, SessionStore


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
        store.end_trial(trial, "passed", (-200.0, 250.0), (-210.0, 240.0))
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
        assert counts["demonstrations"] == 2 and counts["passed"] == 1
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
        store.end_trial(t0, "collided", (50.0, 60.0), (40.0, 70.0))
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
