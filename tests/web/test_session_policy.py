"""A teaching session's trained policy in Python: SessionStore.policy()."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from web_helpers import plan

from choicelfd import load_policy, save_policy
from choicelfd.envs import Action
from choicelfd.web import SessionStore, TeachingConsole


def _decisions(policy, states) -> list:
    rng = np.random.default_rng(0)
    return [
        (d.action, d.label, d.reason, d.choices, d.confidence)
        for s in states
        for c in (None, Action.L)
        for d in [policy.decide(s, commitment=c, rng=rng)]
    ]


def test_the_sessions_policy_is_the_consoles(session_path: Path, tmp_path: Path) -> None:
    store = SessionStore(session_path, seed=4)
    assert store.policy() is None  # no demonstration yet
    console = TeachingConsole(store)
    st = console.reset()
    for _ in range(80):
        if st["phase"] in ("idle", "done"):
            st = console.reset()
        st = console.step()
        if st["phase"] == "asking":
            st = console.demonstrate(plan(st), st["request"]["id"])
    live = console.learner.policy_
    policy = store.policy()
    assert policy is not live and policy.n_samples_ == live.n_samples_ > 5
    assert policy.label_names_ == live.label_names_
    np.testing.assert_array_equal(policy.thresholds_, live.thresholds_)
    states = np.random.default_rng(0).uniform([-1500.0, -600.0], [1000.0, 600.0], (60, 2))
    assert _decisions(policy, states) == _decisions(live, states)
    # run alone, with its commitment, and shared as a file
    episode = policy.episode(np.random.default_rng(0))
    assert episode.decide(states[0]).action in set(Action)
    again = load_policy(save_policy(policy, tmp_path / "session-policy.json"))
    assert _decisions(again, states) == _decisions(policy, states)
    store.close()
