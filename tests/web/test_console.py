"""The console's turns: asking, answering, correcting, refusing, resuming the same policy."""

from __future__ import annotations

import copy
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from web_helpers import other, plan

from choicelfd.web import OutOfTurn, SessionStore, TeachingConsole
from choicelfd.web.console import BadInput


def teach(console: TeachingConsole, n_steps: int, correct_every: int = 0) -> dict[str, Any]:
    """Run ``n_steps`` turns: answer requests like a person would, correct now and then."""
    st = console.state()
    n_auto = 0
    for _ in range(n_steps):
        if st["phase"] in ("idle", "done"):
            st = console.reset()
        st = console.step()
        if st["phase"] == "asking":
            st = console.demonstrate(plan(st), st["request"]["id"])
        elif st["last_step"]["source"] == "autonomous":
            n_auto += 1
            if correct_every and n_auto % correct_every == 0:
                last = st["last_step"]
                st = console.correct(other(last["action"]), last["id"])
    return st


def test_the_robot_asks_first_then_learns_to_act(session_path: Path) -> None:
    console = TeachingConsole(SessionStore(session_path, seed=0))
    assert console.state()["phase"] == "idle"
    st = console.reset()
    st = console.step()
    assert st["phase"] == "asking" and st["request"]["reason"] == "no_data"
    request = st["request"]
    st = console.demonstrate("F", request["id"])
    assert st["phase"] in ("ready", "done")
    assert st["last_step"]["source"] == "ce" and st["counts"]["ce"] == 1
    stored = console.store.demonstrations()
    assert [d.state for d in stored] == [tuple(request["state"])]  # the decision-time state
    st = teach(console, 60)
    assert st["counts"]["autonomous"] > 0  # it acts on its own once it has seen enough


def test_a_correction_is_learned_and_replaces_the_step(session_path: Path) -> None:
    console = TeachingConsole(SessionStore(session_path, seed=1))
    st = teach(console, 30)
    while not (st["phase"] == "ready" and st["last_step"]["source"] == "autonomous"):
        st = teach(console, 1)
    last = st["last_step"]
    decided_at = console.store.steps()[-1]
    before = copy.deepcopy(st["trajectory"][:-1])
    n_demos = st["counts"]["demonstrations"]
    fix = other(last["action"])
    st = console.correct(fix, last["id"])
    assert st["counts"]["cd"] == 1 and st["counts"]["demonstrations"] == n_demos + 1
    assert st["last_step"] == {**st["last_step"], "id": last["id"], "source": "cd", "action": fix}
    assert st["trajectory"][:-1] == before  # the robot went back and took the correction
    demo = console.store.demonstrations()[-1]
    assert (demo.source, demo.action.name, demo.state) == ("cd", fix, decided_at.state)
    with pytest.raises(OutOfTurn, match="only an autonomous step"):
        console.correct(last["action"], last["id"])  # a step is corrected once


def test_messages_out_of_turn_or_bad_change_nothing(session_path: Path) -> None:
    console = TeachingConsole(SessionStore(session_path, seed=0))
    with pytest.raises(OutOfTurn, match="no trial is running"):
        console.step()
    console.reset()
    with pytest.raises(OutOfTurn, match="not asking"):
        console.demonstrate("F", "0-0")
    with pytest.raises(OutOfTurn, match="no step of this trial"):
        console.correct("F", 1)
    st = console.step()
    assert st["phase"] == "asking"
    snapshot = console.state()
    for call, match in [
        (lambda: console.step(), "waiting for a demonstration"),
        (lambda: console.correct("L", 1), "asking for a demonstration"),
        (lambda: console.demonstrate("F", "7-7"), "not the robot's open request"),
        (lambda: console.demonstrate("Jump", st["request"]["id"]), "one of 'F', 'L', 'R'"),
        (lambda: console.demonstrate(None, st["request"]["id"]), "one of 'F', 'L', 'R'"),
        (lambda: console.set_options("yes"), "true or false"),
    ]:
        with pytest.raises((OutOfTurn, BadInput), match=match):
            call()
        assert console.state() == snapshot
    assert console.store.counts()["steps"] == 0


def test_a_restarted_console_resumes_the_same_policy(session_path: Path) -> None:
    store = SessionStore(session_path, seed=2)
    console = TeachingConsole(store)
    st = teach(console, 120, correct_every=9)
    assert st["counts"]["cd"] > 0
    before = console.policy_map()
    counts = st["counts"]
    store.close()  # (a kill -9 is tested against a real server in test_durability)

    again = TeachingConsole(SessionStore(session_path, seed=2))
    after = again.policy_map()
    assert again.state()["counts"] == counts
    assert after["labels"] == before["labels"]
    np.testing.assert_array_equal(after["label"], before["label"])
    np.testing.assert_array_equal(after["ask"], before["ask"])
    assert again.state()["phase"] == "idle"
    assert [t.outcome for t in again.store.trials()][-1] in (
        "interrupted",
        "passed",
        "collided",
        "truncated",
    )


def _partition(labels: list[int]) -> list[int]:
    """Trial numbers renamed in order of first appearance (only which demonstrations share a
    trial matters to the policy)."""
    first: dict[int, int] = {}
    return [first.setdefault(t, len(first)) for t in labels]


def test_the_learner_knows_each_demonstrations_trial_and_correction(session_path: Path) -> None:
    """Trials and corrections reach the policy live and on resuming alike: the between-trial
    novelty radius and the option classes' same-place and corrections tests read them."""
    store = SessionStore(session_path, seed=2)
    console = TeachingConsole(store)
    st = teach(console, 60, correct_every=9)
    while st["phase"] != "ready" or not st["counts"]["demonstrations"]:
        st = teach(console, 1)
    console.set_options(False)  # a refit during a trial: its next demonstrations stay in it
    teach(console, 60, correct_every=9)
    learner = console.learner
    stored = store.demonstrations()
    steps = {s.id: s for s in store.steps()}
    want_trials = [steps[d.step].trial for d in stored]
    assert len(set(want_trials)) > 1  # the robot asked in more than one trial
    assert _partition(learner.trials_) == _partition(want_trials)
    cds = [i for i, d in enumerate(stored) if d.source == "cd"]
    assert cds and all(learner.corrects_[i] == steps[stored[i].step].policy_action for i in cds)
    assert all(c is None for i, c in enumerate(learner.corrects_) if i not in cds)
    assert learner.n_cd_ == len(cds)
    store.close()

    again = TeachingConsole(SessionStore(session_path, seed=2))
    assert _partition(again.learner.trials_) == _partition(learner.trials_)
    assert again.learner.corrects_ == learner.corrects_
    assert again.learner.n_cd_ == learner.n_cd_ and again.learner.n_ce_ == learner.n_ce_
    # the next trial's demonstrations are a new trial's, after every stored one
    teach(again, 40)
    n = len(learner.trials_)
    assert set(again.learner.trials_[n:]).isdisjoint(again.learner.trials_[:n])
    resumed = again.store.policy()
    X = np.array([[800.0, 0.0], [300.0, 50.0], [1500.0, -200.0]])
    assert [d.action for d in map(resumed.decide, X)] == [
        d.action for d in map(again.learner.policy_.decide, X)
    ]


def test_switching_option_classes_is_stored_and_refits(session_path: Path) -> None:
    console = TeachingConsole(SessionStore(session_path, seed=0))
    teach(console, 40)
    st = console.set_options(False)
    assert st["options"] is False and console.learner.policy_.options is None
    assert st["counts"]["demonstrations"] == console.learner.n_demonstrations
    console.store.close()
    again = TeachingConsole(SessionStore(session_path))
    assert again.state()["options"] is False
