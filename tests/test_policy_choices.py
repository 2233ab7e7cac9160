"""policy.choices_: each option class, its actions, its points and where it lies."""

from __future__ import annotations

import numpy as np
import pytest
from sklearn.exceptions import NotFittedError

from choicelfd import ConfidencePolicy
from choicelfd.datasets import make_random_band


@pytest.mark.parametrize("scale", ["std", None])
def test_choices_list_each_option_class_where_its_states_lie(scale):
    X, y, _ = make_random_band(150, 300, random_state=0)
    X = X * [1000.0, 0.001]  # units the policy's scaling must not leak into the answer
    policy = ConfidencePolicy(scale=scale, random_state=0).fit(X, y)
    choices = policy.choices_
    assert [c["name"] for c in choices] == [o.name for o in policy.option_classes_]
    assert len(choices) >= 1
    for c, option in zip(choices, policy.option_classes_, strict=True):
        assert set(c["actions"]) == set(option.actions) and len(c["actions"]) > 1
        assert c["points"] == len(option.indices)
        np.testing.assert_array_equal(c["states"], X[option.indices])
        assert c["low"] == X[option.indices].min(axis=0).tolist()
        assert c["high"] == X[option.indices].max(axis=0).tolist()
        assert sum(c["weights"].values()) == pytest.approx(1.0)
    band = choices[0]
    assert band["name"] == "O-LR" and band["actions"] == ["L", "R"]


def test_a_policy_without_option_classes_chooses_nowhere():
    X, y, _ = make_random_band(60, 90, random_state=0)
    assert ConfidencePolicy(options=None, random_state=0).fit(X, y).choices_ == []
    with pytest.raises(NotFittedError):
        _ = ConfidencePolicy().choices_
