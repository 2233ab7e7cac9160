"""One console and one store for every domain: the obstacle domain is taught as a task is.

A new session of any domain is format version 3: the obstacle domain's keeps its true states and
the lenient teacher's sets beside the task's features, so that its export is a trial library the
Table I protocol replays, as a recorded one.
"""

from __future__ import annotations

import sqlite3
from pathlib import Path

import numpy as np
import pytest
from web_helpers import plan

from choicelfd.data import TrialLibrary
from choicelfd.envs import Action, tolerated_actions
from choicelfd.experiments import Table1Config, run_table1
from choicelfd.tasks import obstacle_task
from choicelfd.web import SessionStore, TeachingConsole, open_console


def _teach(console: TeachingConsole, n: int) -> dict:
    st = console.state()
    for _ in range(n):
        if st["phase"] in ("idle", "done"):
            st = console.reset()
        st = console.step()
        if st["phase"] == "asking":
            st = console.demonstrate(plan(st), st["request"]["id"])
    return st


def test_an_obstacle_session_is_a_task_session_and_its_export_replays(
    session_path: Path, tmp_path: Path
) -> None:
    console = open_console(session_path, seed=5)
    assert console.task.name == "obstacle" and console.store.version == 3
    _teach(console, 90)
    console.close()
    store = console.store
    steps = store.steps()
    assert all(s.true_state is not None and s.tolerated_actions is not None for s in steps)
    for s in steps:
        assert s.tolerated_actions == tolerated_actions(s.true_state, s.valid_actions)
    library = TrialLibrary.load(store.export(tmp_path / "session.jsonl"))
    store.close()
    assert library.action_values == tuple(Action) and library.n_steps == len(steps)
    assert library.true_states.shape == (len(steps), 2) and library.config["domain"] == "obstacle"
    assert all(t.side in (None, Action.L, Action.R) for t in library)
    result = run_table1(
        Table1Config(
            evaluations=1, trials=len(library), closed_loop_episodes=1, heldout_episodes=0
        ),
        library=library,
    )
    assert {e.arm for e in result.evaluations} == {"CE", "CE-Opt"}
    with sqlite3.connect(f"file:{session_path}?mode=ro", uri=True) as db:
        meta = dict(db.execute("SELECT key, value FROM meta").fetchall())
    assert (meta["version"], meta["domain"], meta["actions"]) == (
        "3",
        "obstacle",
        '["F", "L", "R"]',
    )


def test_the_obstacle_console_is_the_console_of_the_obstacle_task(session_path: Path) -> None:
    by_store = TeachingConsole(SessionStore(session_path, seed=1))
    st = _teach(by_store, 40)
    map_before = by_store.policy_map()
    by_store.close()
    by_store.store.close()
    by_task = TeachingConsole(SessionStore(session_path, task=obstacle_task()), obstacle_task())
    try:
        assert by_task.state()["counts"] == st["counts"]
        after = by_task.policy_map()
        assert after["labels"] == map_before["labels"]
        np.testing.assert_array_equal(after["label"], map_before["label"])
    finally:
        by_task.close()
        by_task.store.close()


def test_a_task_session_exports_as_a_library_of_its_actions(
    session_path: Path, tmp_path: Path
) -> None:
    pytest.importorskip("minigrid")
    console = open_console(session_path, domain="minigrid-empty", seed=2)
    try:
        st = console.reset()
        for _ in range(8):
            if st["phase"] == "done":
                st = console.reset()
            st = console.step()
            if st["phase"] == "asking":
                st = console.demonstrate("FORWARD", st["request"]["id"])
        path = console.store.export(tmp_path / "grid.jsonl", console.task)
    finally:
        console.close()
        console.store.close()
    names = TrialLibrary.load(path)
    assert names.action_names == ("LEFT", "RIGHT", "FORWARD") and names.n_features > 2
    valued = TrialLibrary.load(path, actions=console.task.actions)
    assert valued[0].steps[0].action in console.task.actions
    assert valued.tolerated_masks.shape == (valued.n_steps, 3)
