"""Session files written by earlier choicelfd still open, and resume the policy they held.

``data/session-v1-obstacle.sqlite`` (format version 1, the obstacle domain) and
``data/session-v2-minigrid.sqlite`` (format version 2, MiniGrid) were written by the consoles of
commit 052e0c4, before the two stacks became one; ``data/*.json`` hold what that code read from
them: the demonstrations, the trials, the counts, and the policy's labels and requests on a grid
of states. Each ended with a trial left running (as a server killed with ``kill -9`` leaves it).
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from choicelfd.web import open_console
from choicelfd.web.session import SessionStore

DATA = Path(__file__).with_name("data")
#: Version 1 named two outcomes after the obstacle domain.
_OUTCOME = {"passed": "succeeded", "collided": "failed"}


def _copy(tmp_path: Path, name: str) -> tuple[Path, dict[str, Any]]:
    path = tmp_path / f"{name}.sqlite"
    shutil.copyfile(DATA / f"{name}.sqlite", path)
    return path, json.loads((DATA / f"{name}.json").read_text())


def _outcome(value: str | None) -> str | None:
    return _OUTCOME.get(value, value) if value is not None else None


def _counts(counts: dict[str, int]) -> dict[str, int]:
    return {_OUTCOME.get(k, k): v for k, v in counts.items()}


def _same_store(store: Any, expected: dict[str, Any]) -> None:
    assert [d.to_json() for d in store.demonstrations()] == expected["demonstrations"]
    trials = [[t.trial, t.seed, _outcome(t.outcome)] for t in store.trials()]
    assert trials == [[n, s, _outcome(o)] for n, s, o in expected["trials"]]
    assert _counts(store.counts()) == _counts(expected["counts"])
    assert (store.options, store.seed) == (expected["options"], expected["seed"])


def test_a_version_1_obstacle_session_opens_as_it_was_written(tmp_path: Path) -> None:
    path, expected = _copy(tmp_path, "session-v1-obstacle")
    with SessionStore(path) as store:
        _same_store(store, expected)


def test_a_version_1_obstacle_session_resumes_the_same_policy(tmp_path: Path) -> None:
    path, expected = _copy(tmp_path, "session-v1-obstacle")
    console = open_console(path)
    try:
        policy = console.learner.policy_
        res = policy.classify(np.array(expected["grid"]))
        labels = [sorted(a.name for a in policy.labels_[i]) for i in res.label.tolist()]
        assert labels == expected["labels"]
        assert (~res.autonomous).astype(int).tolist() == expected["ask"]
        assert console.state()["counts"]["demonstrations"] == len(expected["demonstrations"])
        state = console.reset()  # teaching goes on in the old file
        while state["phase"] != "asking" and state["phase"] != "done":
            state = console.step()
    finally:
        console.close()
        console.store.close()
    with SessionStore(path) as store:
        assert store.trials()[2].outcome == "interrupted"  # left running: marked on resuming
        assert len(store.trials()) == 4
        assert [d.to_json() for d in store.demonstrations()][:12] == expected["demonstrations"]


def test_a_version_2_minigrid_session_resumes_the_same_policy(tmp_path: Path) -> None:
    pytest.importorskip("minigrid")
    path, expected = _copy(tmp_path, "session-v2-minigrid")
    console = open_console(path)
    try:
        _same_store(
            console.store,
            {
                **expected,
                "trials": [*expected["trials"][:1], [1, expected["trials"][1][1], "interrupted"]],
                "counts": {**expected["counts"], "running": 0, "interrupted": 1},
            },
        )
        policy = console.learner.policy_
        X = np.array([d["state"] for d in expected["demonstrations"]])
        res = policy.classify(X)
        names = [sorted(console.task.name_of(a) for a in policy.labels_[i]) for i in res.label]
        assert names == expected["labels"]
        assert (~res.autonomous).astype(int).tolist() == expected["ask"]
    finally:
        console.close()
        console.store.close()
