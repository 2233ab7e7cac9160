"""Sessions of any task: states and actions stored exactly; versions 1 and 2 still open."""

from __future__ import annotations

import shutil
import sqlite3
from pathlib import Path

import numpy as np
import pytest

from choicelfd.envs import Action
from choicelfd.web import SessionStore, TaskSessionStore, open_session
from choicelfd.web.session import SessionError, SessionInUseError
from choicelfd.web.task_session import TASK_SESSION_VERSION, session_domain

NAMES = ("LEFT", "RIGHT", "FORWARD")


def _store(path: Path, **kwargs: object) -> TaskSessionStore:
    return TaskSessionStore(path, domain="minigrid", actions=NAMES, seed=3, **kwargs)  # type: ignore[arg-type]


def test_steps_and_demonstrations_round_trip_exactly(session_path: Path) -> None:
    state = np.array([0.1 + 0.2, 1e-300, -7.0, 2.5e17])  # floats that a lossy format would change
    with _store(session_path) as store:
        trial = store.begin_trial(seed=11)
        ce = store.add_step(
            trial=trial,
            t=0,
            state=state,
            action="LEFT",
            source="ce",
            valid_actions=["FORWARD", "LEFT"],
        )
        auto = store.add_step(
            trial=trial,
            t=1,
            state=state * 2,
            action="RIGHT",
            source="autonomous",
            policy_action="RIGHT",
            confidence=0.9,
            threshold=0.5,
            label="O-LEFT|RIGHT",
            reason="confident",
            policy_version=1,
        )
        store.correct_step(auto, "FORWARD")
        store.end_trial(trial, "succeeded", state * 3)
    with TaskSessionStore(session_path) as store:  # reopened: domain and actions from the file
        assert store.domain == "minigrid" and store.action_names == NAMES and store.seed == 3
        X, y = store.training_data()
        np.testing.assert_array_equal(X, np.vstack([state, state * 2]))
        assert y == ["LEFT", "FORWARD"]
        steps = store.steps()
        assert [s.id for s in steps] == [ce, auto]
        assert steps[0].valid_actions == {"LEFT", "FORWARD"}
        assert steps[0].to_json()["valid"] == ["LEFT", "FORWARD"]  # in the task's order
        assert steps[1].source == "cd" and steps[1].policy_action == "RIGHT"
        assert steps[1].valid_actions is None and steps[1].label == "O-LEFT|RIGHT"
        assert [d.source for d in store.demonstrations()] == ["ce", "cd"]
        (tr,) = store.trials()
        assert tr.outcome == "succeeded" and tr.final_state == tuple(state * 3)
        counts = store.counts()
        assert counts["ce"] == counts["cd"] == 1 and counts["succeeded"] == 1
        assert counts["demonstrations"] == 2 and counts["steps"] == 2


def test_bad_values_are_refused_and_store_nothing(session_path: Path) -> None:
    with _store(session_path) as store:
        trial = store.begin_trial(seed=0)
        fields = {"trial": trial, "t": 0, "source": "ce"}
        with pytest.raises(ValueError, match=r"action must be one of LEFT, RIGHT, FORWARD"):
            store.add_step(state=[1.0], action="JUMP", **fields)  # type: ignore[arg-type]
        with pytest.raises(ValueError, match="finite"):
            store.add_step(state=[np.nan], action="LEFT", **fields)  # type: ignore[arg-type]
        with pytest.raises(ValueError, match="valid action"):
            store.add_step(state=[1.0], action="LEFT", valid_actions=["UP"], **fields)  # type: ignore[arg-type]
        with pytest.raises(ValueError, match="outcome must be one of"):
            store.end_trial(trial, "passed")
        assert store.counts()["steps"] == 0 and store.training_data()[1] == []


def test_a_new_file_needs_its_domain_and_a_reopened_one_keeps_it(session_path: Path) -> None:
    with pytest.raises(SessionError, match="needs its domain"):
        TaskSessionStore(session_path)
    assert not session_path.exists()  # no half-made file
    _store(session_path).close()
    with pytest.raises(
        SessionError, match="holds a session of the domain 'minigrid', not 'highway'"
    ):
        TaskSessionStore(session_path, domain="highway")
    with pytest.raises(SessionError, match="taught with the actions"):
        TaskSessionStore(session_path, domain="minigrid", actions=("LEFT", "RIGHT"))
    with _store(session_path), pytest.raises(SessionInUseError, match="already open"):
        TaskSessionStore(session_path)


def test_version_1_and_2_files_open_in_the_one_store(tmp_path: Path) -> None:
    v1 = tmp_path / "obstacle.sqlite"
    shutil.copyfile(Path(__file__).with_name("data") / "session-v1-obstacle.sqlite", v1)
    v2 = tmp_path / "grid.sqlite"
    _store(v2).close()
    assert session_domain(v1) == "obstacle" and session_domain(v2) == "minigrid"
    assert session_domain(tmp_path / "missing.sqlite") is None
    with open_session(v1) as store:
        assert store.version == 1 and store.seed == 7 and len(store.trials()) == 3
        assert store.domain == "obstacle" and store.action_values == tuple(Action)
    with SessionStore(v2) as task_store:  # the one store reads every version
        assert task_store.version == 3 and task_store.domain == "minigrid"
        assert task_store.action_values == NAMES  # without the task: by name
    with TaskSessionStore(v1) as names:  # the former name of the store gives names
        assert names.demonstrations()[0].action in ("F", "L", "R")
    with pytest.raises(
        SessionError, match="holds a session of the domain 'obstacle', not 'minigrid'"
    ):
        open_session(v1, domain="minigrid")
    conn = sqlite3.connect(v2)
    try:
        assert dict(conn.execute("SELECT key, value FROM meta").fetchall())["version"] == str(
            TASK_SESSION_VERSION
        )
    finally:
        conn.close()
