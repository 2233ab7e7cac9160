"""The user's action names reach option classes, labels, warnings and errors; integers stay ints."""

from __future__ import annotations

import logging

import gymnasium as gym
import numpy as np
import pytest

from choicelfd import CBALearner, ConfidencePolicy, load_policy, save_policy
from choicelfd.tasks import Task, run_cba

NAMES = {0: "LEFT", 1: "DOWN", 2: "RIGHT", 3: "UP"}


def _band(n: int = 400, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """0 on the left; 1 or 2 at random on the right (a choice the policy learns)."""
    rng = np.random.default_rng(seed)
    X = rng.uniform(0, 10, size=(n, 2))
    return X, np.where(X[:, 0] < 4, 0, rng.choice([1, 2], size=n))


def test_option_classes_and_labels_take_the_action_names():
    X, y = _band()
    policy = ConfidencePolicy(random_state=0).fit(X, y, action_names=NAMES)
    names = [o.name for o in policy.option_classes_]
    assert "O-DOWN|RIGHT" in names and not any("{" in n for n in names)
    assert {"LEFT", "DOWN", "RIGHT", "O-DOWN|RIGHT"} <= set(policy.label_names_)
    assert policy.decide([1.0, 5.0]).label == "LEFT"
    assert policy.classes_.tolist() == [0, 1, 2]  # the actions themselves stay integers
    plain = ConfidencePolicy(random_state=0).fit(X, y)
    assert "O-{1,2}" in [o.name for o in plain.option_classes_]
    # the names change nothing else
    assert [o.indices.tolist() for o in plain.option_classes_] == [
        o.indices.tolist() for o in policy.option_classes_
    ]
    for state in ([1.0, 5.0], [8.0, 5.0]):
        named = policy.decide(state, rng=np.random.default_rng(0))
        unnamed = plain.decide(state, rng=np.random.default_rng(0))
        assert (named.action, named.choices) == (unnamed.action, unnamed.choices)


def test_a_learner_fits_with_its_names_and_a_policy_file_keeps_them(tmp_path):
    X, y = _band(200)
    learner = CBALearner(ConfidencePolicy(random_state=0), action_names=NAMES, random_state=0)
    learner.add_demonstrations(X, y)
    policy = learner.policy_
    assert "O-DOWN|RIGHT" in policy.label_names_
    loaded = load_policy(save_policy(policy, tmp_path / "p.json"))
    assert loaded.label_names_ == policy.label_names_
    assert loaded.action_names_ == {0: "LEFT", 1: "DOWN", 2: "RIGHT"}


def test_run_cba_gives_the_learner_the_tasks_names():
    class Right:
        def __init__(self, env, rng):
            pass

        def reset(self):
            pass

        def demonstrate(self, state):
            return 2

        def correct(self, state, action):
            return None if action == 2 else 2

    task = Task(
        name="lake",
        make_env=lambda: gym.make("FrozenLake-v1", is_slippery=False),
        make_teacher=Right,
        actions=(0, 1, 2, 3),
        action_names=("LEFT", "DOWN", "RIGHT", "UP"),
        max_steps=5,
    )
    run = run_cba(task, episodes=1)
    assert run.learner.action_names == NAMES
    assert run.policy.label_names_ == ["RIGHT"]


def test_the_mixtures_warning_names_the_users_actions(caplog):
    rng = np.random.default_rng(0)
    X = np.c_[rng.integers(0, 2, 200), rng.normal(size=200)]  # a discrete feature
    y = np.where(X[:, 0] > 0, 2, 1)
    caplog.set_level(logging.DEBUG, logger="choicelfd.classifiers.gmm")
    said = []
    for names in (NAMES, None):  # every mixture a fit grows (its folds' too) says the same
        caplog.clear()
        ConfidencePolicy(classifier=None, random_state=0).fit(X, y, action_names=names)
        said.append([r.getMessage() for r in caplog.records if "no spread" in r.getMessage()])
    assert said[0] and all(m.startswith("GMMClassifier: labels DOWN, RIGHT have") for m in said[0])
    assert said[1] and all(m.startswith("GMMClassifier: labels 1, 2 have no") for m in said[1])


def test_an_unknown_action_is_refused_with_integers_as_integers():
    learner = CBALearner(actions=(0, 1, 2, 3), action_names=NAMES)
    with pytest.raises(ValueError) as err:
        learner.demonstrate([0.0, 1.0], 7)
    assert str(err.value) == (
        "action 7 is not one of the allowed actions [0 (LEFT), 1 (DOWN), 2 (RIGHT), 3 (UP)]"
    )
    with pytest.raises(ValueError, match=r"allowed actions \[0, 1, 2, 3\]$"):
        CBALearner(actions=(0, 1, 2, 3)).demonstrate([0.0, 1.0], 7)


def test_action_names_must_be_a_mapping_to_strings():
    with pytest.raises(TypeError, match="action_names must map each action to its name"):
        ConfidencePolicy().fit([[0.0], [1.0]], [0, 1], action_names=["LEFT", "RIGHT"])
    with pytest.raises(TypeError, match="action_names must map each action to its name"):
        CBALearner(action_names={0: 1})
