"""Fitted policies, learners and their records survive pickle, deepcopy and joblib unchanged."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from choicelfd import CBALearner, ConfidencePolicy, paper_policy
from choicelfd.datasets import make_random_band


def _decisions(policy: ConfidencePolicy, states: np.ndarray) -> list[tuple[Any, ...]]:
    rng = np.random.default_rng(0)
    out = []
    for s in states:
        for c in (None, "L", "R"):
            d = policy.decide(s, commitment=c, rng=rng)
            out.append((d.action, d.label, d.reason, d.choices, d.confidence))
    return out


@pytest.mark.parametrize("make", [ConfidencePolicy, paper_policy], ids=["default", "paper"])
def test_fitted_policy_round_trips_with_identical_decisions(round_trip: Any, make: Any) -> None:
    X, y, _ = make_random_band(60, 90, random_state=0)
    policy = make(random_state=0).fit(X, y)
    assert policy.option_classes_
    again = round_trip(policy)
    states = np.random.default_rng(1).uniform(-2, 12, (60, 2))
    assert _decisions(again, states) == _decisions(policy, states)
    assert [repr(o) for o in again.option_classes_] == [repr(o) for o in policy.option_classes_]
    assert not again.option_classes_[0].indices.flags.writeable
    # The restored policy keeps its own stream of choices: both draw the same next action.
    inside = X[policy.option_classes_[0].indices[0]]
    assert again.decide(inside).action == policy.decide(inside).action


def test_learner_and_records_round_trip(round_trip: Any) -> None:
    X, y, _ = make_random_band(40, 60, random_state=2)

    class Teacher:
        def demonstrate(self, state: Any) -> str:
            return str(y[int(np.argmin(((X - state) ** 2).sum(axis=1)))])

        def correct(self, state: Any, action: Any) -> None:
            return None

    learner = CBALearner(ConfidencePolicy(random_state=0), random_state=0)
    learner.add_demonstrations(X[:50], [str(a) for a in y[:50]])
    learner.teacher = Teacher()
    for s in X[50:70]:
        learner.step(s)
    learner.teacher = None
    again = round_trip(learner)
    assert [r.action for r in again.records_] == [r.action for r in learner.records_]
    assert again.commitment_ == learner.commitment_
    states = X[70:]
    assert [again.decide(s) for s in states] == [learner.decide(s) for s in states]


def test_a_one_feature_policy_takes_a_scalar_observation() -> None:
    policy = ConfidencePolicy(random_state=0).fit([[0.0], [0.1], [1.0], [1.1]], list("FFLL"))
    assert policy.decide(0.05) == policy.decide([0.05])
    with pytest.raises(ValueError, match="2 coordinates"):
        ConfidencePolicy().fit([[0.0, 0.0], [1.0, 1.0]], ["F", "L"]).decide(0.5)
