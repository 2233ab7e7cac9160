"""The automatic classifier: a forest on discrete states, elsewhere mixtures unless a forest is
more accurate."""

from __future__ import annotations

import numpy as np
import pytest
from sklearn.ensemble import RandomForestClassifier

from choicelfd import ConfidencePolicy, PaperThresholds
from choicelfd.accel.cache import FitCache
from choicelfd.classifiers.adapter import ProbabilisticClassifier
from choicelfd.classifiers.select import FIRST_CHOICE, choose_classifier


def _grid_rule(rng: np.random.Generator, n: int) -> tuple[np.ndarray, np.ndarray]:
    """A sharp rule on discrete features (a heading and a column), as a grid teacher gives."""
    X = np.column_stack([rng.integers(0, 8, n), rng.integers(0, 4, n)]).astype(float)
    y = np.where(X[:, 1] == 2, 2, np.where(X[:, 0] < 3, 0, 1)).astype(np.intp)
    return X, y


def _jittered_rule(rng: np.random.Generator, n: int) -> tuple[np.ndarray, np.ndarray]:
    """The same sharp rule read through a little noise: continuous states that never recur."""
    X, y = _grid_rule(rng, n)
    return X + rng.normal(0.0, 0.01, X.shape), y


def _blobs(rng: np.random.Generator, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Two overlapping Gaussian classes: the mixtures' own ground."""
    y = rng.integers(0, 2, n).astype(np.intp)
    X = rng.normal(size=(n, 2)) + 1.5 * y[:, None]
    return X, y


def test_a_sharp_rule_gets_the_forest() -> None:
    X, y = _jittered_rule(np.random.default_rng(0), 256)
    name, clf = choose_classifier(X, y, seed=0)
    assert name == "forest" and isinstance(clf, RandomForestClassifier)


def test_gaussian_classes_keep_the_mixtures() -> None:
    X, y = _blobs(np.random.default_rng(1), 256)
    assert choose_classifier(X, y, seed=0) == ("gmm", None)


def test_few_continuous_demonstrations_keep_the_mixtures() -> None:
    X, y = _blobs(np.random.default_rng(0), FIRST_CHOICE - 1)
    assert choose_classifier(X, y, seed=0) == ("gmm", None)
    # a sharp rule too: below the first comparison nothing is compared
    X, y = _jittered_rule(np.random.default_rng(0), FIRST_CHOICE - 1)
    assert choose_classifier(X, y, seed=0) == ("gmm", None)


@pytest.mark.parametrize("n", [16, FIRST_CHOICE - 1, 200])
def test_discrete_states_get_the_forest_from_the_start(n: int) -> None:
    # Grid cells and headings recur exactly: the mixtures' covariances would collapse there.
    X, y = _grid_rule(np.random.default_rng(3), n)
    y[:2] = [0, 1]  # two actions from the start
    name, clf = choose_classifier(X, y, seed=0)
    assert name == "forest" and isinstance(clf, RandomForestClassifier)
    policy = ConfidencePolicy(options=None, random_state=0).fit(X, y)
    assert policy.classifier_choice_ == "forest"


def test_discrete_states_are_judged_on_the_first_power_of_two() -> None:
    # 16 grid states, then 4 continuous ones: the choice stays with the first 16 until 32.
    X, y = _grid_rule(np.random.default_rng(4), 16)
    y[:2] = [0, 1]
    extra = np.random.default_rng(5).uniform(0, 8, size=(4, 2))
    X2, y2 = np.vstack([X, extra]), np.r_[y, [0, 1, 0, 1]]
    assert choose_classifier(X2, y2, seed=0)[0] == "forest"
    # one action only: nothing to classify between, the mixtures
    assert choose_classifier(X, np.zeros(16, dtype=np.intp), seed=0) == ("gmm", None)


def test_the_choice_is_made_on_the_first_power_of_two_and_remembered() -> None:
    X, y = _jittered_rule(np.random.default_rng(0), 300)
    cache = FitCache()
    first = choose_classifier(X, y, seed=0, cache=cache)[0]
    # More demonstrations below the next power of two: the same choice, from the cache.
    hits = cache.hits
    X2 = np.vstack([X, X[:5] + 0.25])
    assert choose_classifier(X2, np.r_[y, y[:5]], seed=0, cache=cache)[0] == first
    assert cache.hits == hits + 1
    assert choose_classifier(X[:256], y[:256], seed=0)[0] == first


def test_the_policy_says_which_classifier_it_used() -> None:
    X, y = _grid_rule(np.random.default_rng(0), 256)
    auto = ConfidencePolicy(options=None, random_state=0).fit(X, y)
    assert auto.classifier_choice_ == "forest"
    assert isinstance(auto.classifier_, ProbabilisticClassifier)
    assert ConfidencePolicy(classifier=None).fit(X, y).classifier_choice_ == "gmm"
    forest = ConfidencePolicy(classifier=RandomForestClassifier(10, random_state=0)).fit(X, y)
    assert forest.classifier_choice_ == "given"


def test_an_out_of_bag_forest_scores_its_training_points_honestly() -> None:
    # Labels at random in a band: a fully grown forest remembers every training point, so its
    # in-bag thresholds say nothing; out of bag it errs there and the thresholds show it.
    rng = np.random.default_rng(2)
    X = rng.uniform(0, 10, size=(300, 2))
    y = np.where(X[:, 0] < 5, "F", rng.choice(["L", "R"], size=300))
    plain = RandomForestClassifier(30, random_state=0)
    oob = RandomForestClassifier(30, oob_score=True, random_state=0)
    # The paper's threshold rule reads a forest fitted with oob_score=True out of bag (the
    # library's default rule scores every classifier out of sample: tests/test_thresholds.py).
    rule = PaperThresholds()
    a = ConfidencePolicy(options=None, classifier=plain, thresholds=rule, random_state=0)
    b = ConfidencePolicy(options=None, classifier=oob, thresholds=rule, random_state=0)
    a.fit(X, y)
    b.fit(X, y)
    assert not a.misclassified_.any() and a.is_complete_
    assert b.misclassified_[X[:, 0] > 5].mean() > 0.2
    assert b.thresholds_.max() > 0.3
    np.testing.assert_array_equal(a.predict(X), b.predict(X))  # acting is the same forest


@pytest.mark.parametrize("seed", [0, 1])
def test_the_choice_is_the_same_with_and_without_the_cache(seed: int) -> None:
    X, y = _jittered_rule(np.random.default_rng(seed), 130)
    with_cache = choose_classifier(X, y, seed=3, cache=FitCache())
    without = choose_classifier(X, y, seed=3)
    assert with_cache[0] == without[0]
    assert repr(with_cache[1]) == repr(without[1])
