"""The baselines' classifier and the single-threshold Confident Execution policy."""

from __future__ import annotations

import numpy as np
import pytest
from sklearn.base import clone
from sklearn.linear_model import LogisticRegression

from choicelfd.baselines.models import ActionClassifier, BaggedEnsemble, SingleThresholdPolicy
from choicelfd.envs import Action


def _data(rng: np.random.Generator) -> tuple[np.ndarray, list[Action]]:
    X = rng.uniform(0, 10, size=(120, 2))
    y = [Action.F if x < 5 else Action.L for x in X[:, 0]]
    return X, y


@pytest.mark.parametrize("classifier", [None, LogisticRegression()])
def test_action_classifier_predicts_actions(rng: np.random.Generator, classifier: object) -> None:
    X, y = _data(rng)
    clf = ActionClassifier(list(Action), classifier, seed=0).fit(X, y)
    pred = clf.predict(np.array([[1.0, 5.0], [9.0, 5.0]]))
    assert list(pred) == [Action.F, Action.L]
    proba = clf.predict_proba(X[:3])
    assert proba.shape == (3, 3) and np.allclose(proba.sum(axis=1), 1) and proba[:, 2].max() == 0


def test_action_classifier_with_one_action_is_constant() -> None:
    clf = ActionClassifier(list(Action)).fit(np.zeros((3, 2)), [Action.R] * 3)
    assert list(clf.predict(np.ones((2, 2)))) == [Action.R, Action.R]


def test_ensemble_disagrees_more_off_the_data(rng: np.random.Generator) -> None:
    X, y = _data(rng)
    ens = BaggedEnsemble(list(Action), LogisticRegression(), n_members=5, seed=0).fit(X, y)
    d = ens.disagreement(np.array([[1.0, 5.0], [5.0, 5.0]]))
    assert d[1] > d[0] >= 0


def test_single_threshold_policy_sets_one_threshold_and_clones(rng: np.random.Generator) -> None:
    X, y = _data(rng)
    p = SingleThresholdPolicy(threshold=0.7, options=None, random_state=0)
    assert p.get_params()["threshold"] == 0.7 and p.get_params()["options"] is None
    q = clone(p)
    assert (q.threshold, q.options, q.random_state) == (0.7, None, 0)
    q.fit(X, y)
    assert np.all(q.thresholds_ == 0.7)
    assert q.decide([1.0, 5.0]).threshold == 0.7


def test_single_threshold_policy_refuses_a_bad_threshold(rng: np.random.Generator) -> None:
    X, y = _data(rng)
    with pytest.raises(ValueError, match="threshold"):
        SingleThresholdPolicy(threshold=1.5).fit(X, y)
