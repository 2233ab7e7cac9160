"""The compiled trees give scikit-learn's probabilities bit for bit, and change no decision."""

from __future__ import annotations

import pickle
from typing import Any

import numpy as np
import pytest
from numpy.testing import assert_array_equal
from sklearn.ensemble import ExtraTreesClassifier, RandomForestClassifier
from sklearn.linear_model import LogisticRegression
from sklearn.tree import DecisionTreeClassifier, ExtraTreeClassifier
from sklearn.utils.estimator_checks import parametrize_with_checks

from choicelfd import ConfidencePolicy, ProbabilisticClassifier
from choicelfd.accel.forest import CompiledForest, compilable, threads
from choicelfd.accel.tree_grid import TreeGrid
from choicelfd.datasets import make_random_band
from twins import UncompiledClassifier

ESTIMATORS = {
    "random forest": lambda: RandomForestClassifier(25, random_state=0),
    "extra trees": lambda: ExtraTreesClassifier(25, random_state=0),
    "decision tree": lambda: DecisionTreeClassifier(random_state=0),
    "extra tree": lambda: ExtraTreeClassifier(random_state=0),
    "shallow, weighted forest": lambda: RandomForestClassifier(
        10, max_depth=3, class_weight="balanced_subsample", random_state=1
    ),
}


def _rules(rng: np.random.Generator, n: int = 240, d: int = 3) -> tuple[np.ndarray, np.ndarray]:
    """Four actions from axis-aligned rules, a tenth of them relabelled at random."""
    X = rng.normal(size=(n, d))
    y = (X[:, 0] > 0.2).astype(int) + 2 * (X[:, 1] < -0.3)
    noisy = rng.random(n) < 0.1
    y[noisy] = rng.integers(0, 4, noisy.sum())
    return X, y


def _same_as_sklearn(est: Any, Q: np.ndarray) -> None:
    """Batch (the walk, and blocks by either route, in one or more threads) and one state."""
    ref = est.predict_proba(Q)
    for route in ("grid", "apply"):
        compiled = CompiledForest.build(est, route=route)
        assert_array_equal(compiled.predict_proba(Q), ref)
        assert_array_equal(compiled.predict_proba(Q, n_threads=2, block_rows=64), ref)
        best, conf = compiled.classify(Q, n_threads=3, block_rows=50)
        assert_array_equal(best, ref.argmax(axis=1))
        assert_array_equal(conf, ref.max(axis=1))
    assert_array_equal(compiled.predict_proba(Q[:3]), ref[:3])
    for q, r in zip(Q[:60], ref[:60], strict=True):
        assert_array_equal(compiled.predict_proba_one(q), r)


@pytest.mark.parametrize("name", ESTIMATORS)
def test_probabilities_equal_sklearn_on_random_states(name: str, rng) -> None:
    X, y = _rules(rng)
    est = ESTIMATORS[name]().fit(X, y)
    _same_as_sklearn(est, rng.normal(scale=1.5, size=(700, X.shape[1])))


def test_two_classes_and_many_trees(rng) -> None:
    """Two actions, impure leaves and many trees: a pairwise sum of the trees' fractions
    (numpy's ``sum`` along a contiguous axis) differs from scikit-learn in most states here."""
    X, y = _rules(rng)
    est = RandomForestClassifier(150, min_samples_leaf=7, random_state=0).fit(X, y % 2)
    _same_as_sklearn(est, rng.normal(scale=1.5, size=(300, X.shape[1])))


@pytest.mark.parametrize("name", ["random forest", "extra trees", "decision tree"])
def test_probabilities_equal_sklearn_at_the_split_thresholds(name: str, rng) -> None:
    """States on, and one float64 or float32 step either side of, every split's threshold.

    The trees compare ``float32(x) <= threshold``: a float64 value just above a threshold can
    round onto the left side. The states include such values, so comparing in float64 fails.
    """
    X, y = _rules(rng, n=120)
    est = ESTIMATORS[name]().fit(X, y)
    compiled = CompiledForest.build(est)
    inner = compiled.threshold < np.inf
    feature, threshold = compiled.feature[inner], compiled.threshold[inner]
    t32 = threshold.astype(np.float32)
    edges = [
        threshold,
        np.nextafter(threshold, np.inf),
        np.nextafter(threshold, -np.inf),
        t32.astype(np.float64),
        np.nextafter(t32, np.float32(np.inf)).astype(np.float64),
        np.nextafter(t32, np.float32(-np.inf)).astype(np.float64),
    ]
    Q = np.repeat(rng.normal(size=(1, X.shape[1])), len(edges) * threshold.size, axis=0)
    value = np.concatenate(edges)
    Q[np.arange(Q.shape[0]), np.tile(feature, len(edges))] = value
    flips = (value <= np.tile(threshold, len(edges))) != (
        value.astype(np.float32) <= np.tile(threshold, len(edges))
    )
    assert flips.any()  # some states go left only because of the float32 cast
    _same_as_sklearn(est, Q)


def test_a_class_missing_from_some_bootstraps(rng) -> None:
    """Every tree keeps a column per class of the forest, zero where its bootstrap lacked one."""
    X = rng.normal(size=(40, 2))
    y = (X[:, 0] > 0).astype(int)
    y[0] = 2  # one sample of a third class
    est = RandomForestClassifier(30, random_state=0).fit(X, y)
    no_rare = [e.tree_.value[:, 0, 2].max() == 0 for e in est.estimators_]
    assert any(no_rare) and not all(no_rare)
    compiled = CompiledForest.build(est)
    assert compiled.value.shape[1] == 3
    _same_as_sklearn(est, np.vstack([X, rng.normal(size=(200, 2))]))


@pytest.mark.parametrize("name", ["random forest", "decision tree"])
def test_a_fit_on_one_class(name: str, rng) -> None:
    X = rng.normal(size=(20, 2))
    est = ESTIMATORS[name]().fit(X, np.zeros(20, dtype=int))
    compiled = CompiledForest.build(est)
    assert compiled.depth == 0
    Q = rng.normal(size=(30, 2))
    assert_array_equal(compiled.predict_proba(Q), np.ones((30, 1)))
    _same_as_sklearn(est, Q)


@pytest.mark.filterwarnings("ignore:overflow encountered in cast:RuntimeWarning")  # sklearn's
def test_states_beyond_float32_are_refused_as_sklearn_refuses_them(rng) -> None:
    X, y = _rules(rng, n=60)
    est = RandomForestClassifier(5, random_state=0).fit(X, y)
    compiled = CompiledForest.build(est)
    big = np.array([[1e39, 0.0, 0.0]])
    with pytest.raises(ValueError, match="too large"):
        est.predict_proba(big)
    with pytest.raises(ValueError, match="float32"):
        compiled.predict_proba(big)
    with pytest.raises(ValueError, match="float32"):
        compiled.predict_proba_one(np.array([0.0, np.nan, 0.0]))


@pytest.mark.parametrize("route", ["auto", "grid", "apply"])
def test_any_block_size_and_thread_count_give_the_same_numbers(route: str, rng) -> None:
    """Each row's sum over the trees is the same whatever the blocks and the threads."""
    X, y = _rules(rng, n=300, d=2)
    est = RandomForestClassifier(40, random_state=0).fit(X, y)
    compiled = CompiledForest.build(est, route=route)
    Q = rng.normal(scale=1.5, size=(3001, 2))
    ref = est.predict_proba(Q)
    ref_best, ref_conf = ref.argmax(axis=1), ref.max(axis=1)
    for block_rows, n_threads in [(1, 1), (7, 2), (13, 1), (500, 3), (4096, 2), (10**6, 4)]:
        proba = compiled.predict_proba(Q, n_threads=n_threads, block_rows=block_rows)
        assert_array_equal(proba, ref)
        best, conf = compiled.classify(Q, n_threads=n_threads, block_rows=block_rows)
        assert_array_equal(best, ref_best)
        assert_array_equal(conf, ref_conf)


def test_the_cell_tables_by_a_fixed_budget(rng) -> None:
    """ "auto" uses the cell tables on few features and each tree's apply beyond the budget."""
    X, y = _rules(rng, n=240, d=2)
    few = RandomForestClassifier(10, random_state=0).fit(X, y)
    assert CompiledForest.build(few).grid is not None
    assert CompiledForest.build(few, route="apply").grid is None
    trees = tuple(e.tree_ for e in few.estimators_)
    assert TreeGrid.build(trees, 2, max_entries=10) is None
    X = rng.normal(size=(400, 12))
    many = RandomForestClassifier(10, random_state=0).fit(X, rng.integers(0, 4, 400))
    assert CompiledForest.build(many).grid is None  # a cell per bin of 12 features: too many
    with pytest.raises(ValueError, match="route"):
        CompiledForest.build(few, route="fast")


@pytest.mark.filterwarnings("ignore:overflow encountered in cast:RuntimeWarning")
def test_a_block_beyond_float32_is_refused_in_any_thread(rng) -> None:
    X, y = _rules(rng, n=60)
    compiled = CompiledForest.build(RandomForestClassifier(5, random_state=0).fit(X, y))
    Q = rng.normal(size=(1000, 3))
    Q[777, 1] = 1e39
    for n_threads in (1, 2):
        with pytest.raises(ValueError, match="float32"):
            compiled.classify(Q, n_threads=n_threads, block_rows=100)
        with pytest.raises(ValueError, match="float32"):
            compiled.predict_proba(Q, n_threads=n_threads, block_rows=100)
    with pytest.raises(ValueError, match="n_threads"):
        compiled.classify(Q, n_threads=0)


def test_the_thread_count_is_the_forests_n_jobs_rule() -> None:
    cpus = threads(None)
    assert cpus >= 1 and threads(-1) == cpus
    assert threads(3) == 3
    assert threads(-2) == max(1, cpus - 1)
    with pytest.raises(ValueError, match="n_jobs"):
        threads(0)


def test_only_fitted_single_output_trees_and_forests_compile(rng) -> None:
    X, y = _rules(rng, n=60)

    class OwnForest(RandomForestClassifier):
        pass

    assert compilable(RandomForestClassifier(3).fit(X, y))
    assert not compilable(RandomForestClassifier(3))  # not fitted
    assert not compilable(OwnForest(3).fit(X, y))
    assert not compilable(DecisionTreeClassifier().fit(X, np.c_[y, y]))  # two outputs
    assert not compilable(LogisticRegression().fit(X, y))
    with pytest.raises(TypeError, match="LogisticRegression"):
        CompiledForest.build(LogisticRegression().fit(X, y))


@parametrize_with_checks([ProbabilisticClassifier(RandomForestClassifier(5, random_state=0))])
def test_sklearn_estimator_checks_of_a_wrapped_forest(estimator, check) -> None:
    """Subset and order invariance among them: small blocks walk, large ones go tree by tree."""
    check(estimator)


def test_the_adapter_classifies_by_the_compiled_trees_as_scikit_learn_does(rng) -> None:
    X, y = _rules(rng)
    clf = ProbabilisticClassifier(RandomForestClassifier(20, random_state=0)).fit(X, y * 10)
    twin = UncompiledClassifier(RandomForestClassifier(20, random_state=0)).fit(X, y * 10)
    Q = rng.normal(size=(300, 3))
    ref = twin.predict_proba(Q)
    ref_labels, ref_conf, ref_bnd = twin.classify(Q)
    fast = clf.predict_proba(Q)
    assert_array_equal(fast, ref)
    labels, conf, bnd = clf.classify(Q)
    assert_array_equal(labels, ref_labels)
    assert_array_equal(conf, ref_conf)
    assert_array_equal(bnd, ref_bnd)
    for i, q in enumerate(Q[:50]):
        assert clf.classify_one(q) == (int(bnd[i]), float(conf[i]), int(bnd[i]))

    def refuse(*args: Any, **kwargs: Any) -> None:
        raise AssertionError("scikit-learn's predict_proba called on the fast path")

    clf.estimator_.predict_proba = refuse
    clf.predict_proba(Q)  # the compiled trees alone
    clf.classify_one(Q[0])


@pytest.mark.parametrize("n_jobs", [None, 1, 2])
def test_the_adapter_classifies_a_large_batch_by_blocks_as_scikit_learn_does(
    n_jobs: int | None, rng
) -> None:
    """Many blocks of rows, in the threads the forest's ``n_jobs`` gives: the same labels."""
    X, y = _rules(rng, n=200, d=2)
    forest = RandomForestClassifier(15, random_state=0, n_jobs=n_jobs)
    clf = ProbabilisticClassifier(forest).fit(X, y + 3)
    twin = UncompiledClassifier(RandomForestClassifier(15, random_state=0)).fit(X, y + 3)
    Q = rng.normal(scale=2.0, size=(40_000, 2))
    for got, ref in zip(clf.classify(Q), twin.classify(Q), strict=True):
        assert_array_equal(got, ref)
    assert_array_equal(clf.predict_proba(Q), twin.predict_proba(Q))


def test_the_adapter_without_trees_or_with_one_class(rng) -> None:
    X, y = _rules(rng, n=80)
    clf = ProbabilisticClassifier(LogisticRegression()).fit(X, y)
    for q in X[:20]:
        _, conf, bnd = clf.classify(q[None])
        assert clf.classify_one(q) == (int(bnd[0]), float(conf[0]), int(bnd[0]))
    one = ProbabilisticClassifier(RandomForestClassifier(5)).fit(X, np.full(80, 7))
    assert one.classify_one(X[0]) == (0, 1.0, 0)
    assert_array_equal(one.predict_proba(X[:4]), np.ones((4, 1)))


def test_a_forest_policy_decides_as_with_sklearn() -> None:
    X, y, _ = make_random_band(60, 60, random_state=0)
    policy = ConfidencePolicy(
        classifier=RandomForestClassifier(50, random_state=0), random_state=0
    ).fit(X, y)
    twin = ConfidencePolicy(
        classifier=UncompiledClassifier(RandomForestClassifier(50, random_state=0)),
        random_state=0,
    ).fit(X, y)
    policy = pickle.loads(pickle.dumps(policy))
    assert policy.classifier_._compiled is not None
    states = np.random.default_rng(1).uniform(X.min(axis=0), X.max(axis=0), size=(40, 2))

    def decisions(p: ConfidencePolicy) -> list[Any]:
        return [p.decide(s, rng=np.random.default_rng(i)) for i, s in enumerate(states)]

    fast, classified = decisions(policy), policy.classify(states)
    ref, ref_classified = decisions(twin), twin.classify(states)
    assert fast == ref
    assert_array_equal(classified.confidence, ref_classified.confidence)
    assert_array_equal(classified.label, ref_classified.label)
