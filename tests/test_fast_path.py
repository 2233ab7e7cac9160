"""The fast paths (vectorised EM, fit cache, component table, lean decide) change nothing but time.

Every test runs the straightforward build (``reference_path()``: scikit-learn's GaussianMixture,
no cache, the einsum/logsumexp classifier, the batch code on one row) beside the fast one and
checks they give the same policy and the same decisions. Tolerance: fitted parameters agree to a
relative 1e-7 (measured worst over these tests: ~1e-9), confidences to 1e-9; labels, boundaries,
option classes, thresholds' support and chosen actions are identical.
"""

from __future__ import annotations

import functools
import pickle
import warnings

import numpy as np
import pytest
from sklearn.exceptions import ConvergenceWarning
from sklearn.mixture import GaussianMixture

from choicelfd import (
    Algorithm1Options,
    CBALearner,
    ClassShares,
    ConfidencePolicy,
    GMMClassifier,
)
from choicelfd.classifiers._cache import FitCache
from choicelfd.classifiers._em import fit_full_mixture
from choicelfd.classifiers._fast import fast_enabled, reference_path
from choicelfd.datasets import make_random_band, make_separable

#: The mixtures on raw features with the mean spacing (what the cache counts were measured on).
RAW = {"classifier": None, "scale": None, "novelty_quantile": None}


def _random_labels(rng: np.random.Generator, n: int = 180) -> tuple[np.ndarray, np.ndarray]:
    """Overlapping blobs with three actions, some of them mixed at random."""
    X = rng.normal(size=(n, 2)) * [300.0, 150.0] + [800.0, 0.0]
    y = np.where(X[:, 0] > 900, "F", np.where(X[:, 1] > 0, "L", "R")).astype(object)
    mixed = rng.random(n) < 0.2
    y[mixed] = rng.choice(["L", "R"], mixed.sum())
    return X, y


DATASETS = {
    "band": lambda rng: make_random_band(100, 150, random_state=rng)[:2],
    "separable": lambda rng: make_separable(120, random_state=rng),
    "mixed": _random_labels,
}


#: Policies by name: the library's default and variants that take other paths.
POLICIES = {
    "default": lambda: ConfidencePolicy(classifier=None),
    "component, both, 2 passes": lambda: ConfidencePolicy(
        options=Algorithm1Options(members="both", passes=2),
        classifier=GMMClassifier(confidence="component"),
    ),
    "no options": lambda: ConfidencePolicy(options=None, classifier=None),
    "no distance test": lambda: ConfidencePolicy(distance_multiplier=None, classifier=None),
    "class shares": lambda: ConfidencePolicy(choice=ClassShares(), classifier=None),
}


def _fit_both(X, y, variant):
    fast = POLICIES[variant]().set_params(random_state=3).fit(X, y)
    with reference_path():
        assert not fast_enabled()
        ref = POLICIES[variant]().set_params(random_state=3).fit(X, y)
    return fast, ref


@functools.cache
def _fitted(name: str, variant: str = "default") -> tuple:
    """Data set ``name`` and its fast and reference policies, fitted once per test session."""
    X, y = DATASETS[name](np.random.default_rng(20081))
    return (X, y, *_fit_both(X, y, variant))


def _assert_same_policy(fast: ConfidencePolicy, ref: ConfidencePolicy) -> None:
    assert fast.labels_ == ref.labels_
    assert fast.label_names_ == ref.label_names_
    assert [o.name for o in fast.option_classes_] == [o.name for o in ref.option_classes_]
    for a, b in zip(fast.option_classes_, ref.option_classes_, strict=True):
        np.testing.assert_array_equal(a.indices, b.indices)
    np.testing.assert_array_equal(fast.train_labels_, ref.train_labels_)
    np.testing.assert_array_equal(fast.misclassified_, ref.misclassified_)
    np.testing.assert_allclose(fast.thresholds_, ref.thresholds_, rtol=1e-9, atol=1e-12)
    for ma, mb in zip(fast.classifier_.mixtures_, ref.classifier_.mixtures_, strict=True):
        assert ma.n_components == mb.n_components
        for pa, pb in [
            (ma.means, mb.means),
            (ma.covariances, mb.covariances),
            (ma.weights, mb.weights),
        ]:
            np.testing.assert_allclose(pa, pb, rtol=1e-7, atol=1e-12 * np.abs(pb).max())


def assert_same_covariances(fit, gm):
    """Each component's covariance to a relative 1e-7, entries whose exact value is 0 (a
    one-point component's off-diagonal) to rounding of that component's scale."""
    for mine, theirs in zip(fit.covariances, gm.covariances_, strict=True):
        np.testing.assert_allclose(mine, theirs, rtol=1e-7, atol=1e-12 * np.abs(theirs).max())


def assert_em_matches_gaussian_mixture(X, k, seed):
    """fit_full_mixture and GaussianMixture on ``X``: the same iterations, the same fit."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)
        gm = GaussianMixture(k, random_state=seed).fit(X)
    fit = fit_full_mixture(X, k, reg_covar=1e-6, n_init=1, max_iter=100, tol=1e-3, seed=seed)
    assert fit.n_iter == gm.n_iter_
    np.testing.assert_allclose(fit.weights, gm.weights_, rtol=1e-7)
    np.testing.assert_allclose(fit.means, gm.means_, rtol=1e-7)
    assert_same_covariances(fit, gm)
    assert fit.bic == pytest.approx(gm.bic(X), rel=1e-9)


def test_vectorised_em_matches_gaussian_mixture(rng):
    for _ in range(12):
        n, k = int(rng.integers(8, 300)), int(rng.integers(2, 5))
        X = rng.normal(size=(n, 2)) * rng.uniform(0.5, 200, 2) + rng.uniform(-900, 900, 2)
        assert_em_matches_gaussian_mixture(X, k, int(rng.integers(1 << 30)))


@pytest.mark.parametrize("d", [8, 32])
def test_vectorised_em_matches_gaussian_mixture_in_many_features(rng, d):
    for _ in range(4):
        n, k = int(rng.integers(4 * d, 600)), int(rng.integers(2, 5))
        centres = rng.normal(scale=rng.uniform(1, 50), size=(k, d)) + rng.uniform(-900, 900, d)
        X = centres[rng.integers(0, k, n)] + rng.normal(size=(n, d)) * rng.uniform(0.1, 5, d)
        assert_em_matches_gaussian_mixture(X, k, int(rng.integers(1 << 30)))


def test_vectorised_em_with_several_inits_matches(rng):
    X = rng.normal(size=(120, 2)) * [50.0, 20.0]
    gm = GaussianMixture(3, n_init=3, random_state=11).fit(X)
    fit = fit_full_mixture(X, 3, reg_covar=1e-6, n_init=3, max_iter=100, tol=1e-3, seed=11)
    np.testing.assert_allclose(fit.means, gm.means_, rtol=1e-7)
    assert fit.bic == pytest.approx(gm.bic(X), rel=1e-9)


def test_vectorised_em_refuses_what_gaussian_mixture_refuses():
    X = np.zeros((6, 2))  # collapsed points: no positive covariance without regularisation
    with pytest.raises(ValueError):
        GaussianMixture(2, reg_covar=0.0, random_state=0).fit(X)
    with pytest.raises(ValueError):
        fit_full_mixture(X, 2, reg_covar=0.0, n_init=1, max_iter=100, tol=1e-3, seed=0)


@pytest.mark.parametrize(
    ("name", "variant"),
    [
        ("band", "default"),
        ("band", "component, both, 2 passes"),
        ("separable", "no options"),
        ("mixed", "no distance test"),
    ],
)
def test_fast_and_straightforward_builds_give_the_same_policy(rng, name, variant):
    X, _, fast, ref = _fitted(name, variant)
    _assert_same_policy(fast, ref)

    states = np.column_stack(
        [
            rng.uniform(X[:, 0].min() - 1, X[:, 0].max() + 1, 3000),
            rng.uniform(X[:, 1].min() - 1, X[:, 1].max() + 1, 3000),
        ]
    )
    a = fast.classify(states)
    with reference_path():
        b = ref.classify(states)
        proba_ref = ref.classifier_.predict_proba(states)
    np.testing.assert_array_equal(a.label, b.label)
    np.testing.assert_array_equal(a.boundary, b.boundary)
    np.testing.assert_allclose(a.confidence, b.confidence, rtol=1e-9, atol=1e-12)
    np.testing.assert_array_equal(a.distance, b.distance)
    np.testing.assert_array_equal(a.autonomous, b.autonomous)
    np.testing.assert_allclose(fast.classifier_.predict_proba(states), proba_ref, atol=1e-9)
    assert fast.predict(states).tolist() == ref.predict(states).tolist()


@pytest.mark.parametrize("name", ["band", "mixed"])
def test_lean_decide_matches_the_batch_path(rng, name):
    X, _, fast, ref = _fitted(name)
    states = np.column_stack(
        [
            rng.uniform(X[:, 0].min(), X[:, 0].max(), 150),
            rng.uniform(X[:, 1].min(), X[:, 1].max(), 150),
        ]
    )
    rng_a, rng_b = np.random.default_rng(7), np.random.default_rng(7)
    previous = [None, "L", "R", "F"]
    for i, s in enumerate(states):
        prev = previous[i % 4]
        da = fast.decide(s, commitment=prev, rng=rng_a)
        with reference_path():
            db = ref.decide(s, commitment=prev, rng=rng_b)
        assert (da.action, da.boundary, da.label, da.reason, da.autonomous, da.choices) == (
            db.action,
            db.boundary,
            db.label,
            db.reason,
            db.autonomous,
            db.choices,
        )
        assert da.confidence == pytest.approx(db.confidence, rel=1e-9, abs=1e-12)
        assert da.distance == db.distance
        assert da.threshold == pytest.approx(db.threshold, rel=1e-9, abs=1e-12)
    # The option draws consumed the same random numbers.
    assert rng_a.random() == rng_b.random()


def test_option_choice_draws_like_option_class_choose(rng):
    X, _, policy, _ = _fitted("band", "class shares")
    assert policy.option_classes_, "the random band should give an option class"
    inside = X[policy.option_classes_[0].indices]
    option = policy.option_classes_[0]
    a, b = np.random.default_rng(1), np.random.default_rng(1)
    for s in inside:
        d = policy.decide(s, rng=a)
        if len(d.choices) > 1:
            assert d.action == option.choose(b)


def test_learner_with_cache_ends_with_the_reference_policy(rng):
    X, y = _random_labels(rng, 100)

    class Teacher:
        def __init__(self) -> None:
            self.lookup = {tuple(x): a for x, a in zip(X, y, strict=True)}

        def demonstrate(self, state):
            return self.lookup[tuple(state)]

        def correct(self, state, action):
            right = self.lookup[tuple(state)]
            return None if action == right else right

    learner = CBALearner(ConfidencePolicy(random_state=5, **RAW), Teacher(), random_state=0)
    for s in X:
        learner.step(s)
    assert learner.policy_version_ > 15
    cache = learner._fit_cache
    assert cache.hits > cache.misses  # most label fits were reused from earlier retrains
    with reference_path():
        ref = ConfidencePolicy(random_state=5, **RAW)
        ref.fit(learner.X_, learner.y_, groups=learner.trials_, corrects=learner.corrects_)
    _assert_same_policy(learner.policy_, ref)


def test_refitting_a_policy_reuses_its_cache_and_gives_the_same_result(rng):
    X, y, _ = make_random_band(random_state=rng)
    cache = FitCache()
    policy = ConfidencePolicy(random_state=2).fit(X, y, fit_cache=cache)
    first = policy.classifier_.mixtures_
    misses = cache.misses
    policy.fit(X, y, fit_cache=cache)
    assert cache.misses == misses  # nothing refitted
    for a, b in zip(first, policy.classifier_.mixtures_, strict=True):
        np.testing.assert_array_equal(a.means, b.means)


def test_gmm_classifier_alone_is_unchanged_by_the_cache(rng):
    X, y = make_separable(90, random_state=rng)
    plain = GMMClassifier(random_state=0).fit(X, y)
    cached, cache = GMMClassifier(random_state=0), FitCache()
    cached.fit(X, y, fit_cache=cache)
    cached.fit(X, y, fit_cache=cache)  # the second fit comes from the cache
    assert cache.hits > 0
    np.testing.assert_allclose(cached.predict_proba(X), plain.predict_proba(X))


def test_fit_cache_is_bounded_and_pickles_empty():
    cache = FitCache(max_entries=2)
    for i in range(3):
        cache.put(i, i)
    assert len(cache) == 2 and cache.get(0) == (False, None) and cache.get(2) == (True, 2)
    clone = pickle.loads(pickle.dumps(cache))
    assert len(clone) == 0 and clone.max_entries == 2
    with pytest.raises(ValueError, match="max_entries"):
        FitCache(0)


def test_batch_classification_over_several_blocks_matches(rng):
    _, _, fast, ref = _fitted("band")
    states = rng.uniform(-1, 11, size=(40_000, 2))  # more than one block of rows
    a = fast.classify(states)
    with reference_path():
        b = ref.classify(states)
    np.testing.assert_array_equal(a.label, b.label)
    np.testing.assert_allclose(a.confidence, b.confidence, rtol=1e-9, atol=1e-12)


def test_a_large_batch_classifies_as_one_thread_does(rng, monkeypatch):
    # From _OVERLAP_ROWS states on, classify() searches the nearest demonstrations in a second
    # thread beside the classifier: the same arrays.
    import choicelfd.policy as policy_module

    X, y, _ = make_random_band(random_state=3)
    policy = ConfidencePolicy(random_state=0).fit(X, y)
    states = rng.uniform(X.min(axis=0) - 1, X.max(axis=0) + 1, size=(5000, 2))
    monkeypatch.setattr(policy_module, "_OVERLAP_ROWS", 10**9)
    serial = policy.classify(states)
    monkeypatch.setattr(policy_module, "_OVERLAP_ROWS", 100)
    overlapped = policy.classify(states)
    for name in serial.__dataclass_fields__:
        np.testing.assert_array_equal(getattr(overlapped, name), getattr(serial, name))
    assert np.isinf(serial.distance).any() and np.isfinite(serial.distance).any()


def test_warm_started_em_matches_gaussian_mixture_from_the_same_start(rng):
    from choicelfd.classifiers._em import fit_mixture_from

    for _ in range(8):
        n, k = int(rng.integers(60, 400)), int(rng.integers(2, 5))
        X = rng.normal(size=(n, 3)) * rng.uniform(0.5, 200, 3) + rng.uniform(-900, 900, 3)
        start = fit_full_mixture(
            X[: n // 2], k, reg_covar=1e-6, n_init=1, max_iter=100, tol=1e-3, seed=1
        )
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", ConvergenceWarning)
            gm = GaussianMixture(
                k,
                weights_init=start.weights,
                means_init=start.means,
                precisions_init=np.linalg.inv(start.covariances),
                random_state=0,
            ).fit(X)
        fit = fit_mixture_from(
            X, start.weights, start.means, start.covariances, reg_covar=1e-6, max_iter=100, tol=1e-3
        )
        assert fit.n_iter == gm.n_iter_
        np.testing.assert_allclose(fit.weights, gm.weights_, rtol=1e-7)
        np.testing.assert_allclose(fit.means, gm.means_, rtol=1e-7)
        assert_same_covariances(fit, gm)
        assert fit.bic == pytest.approx(gm.bic(X), rel=1e-9)


def test_checkpoints_grow_by_a_quarter():
    from choicelfd.classifiers.gmm import _checkpoint

    assert _checkpoint(8, 8) is None and _checkpoint(3, 8) is None
    assert _checkpoint(9, 8) == 8 and _checkpoint(10, 8) == 8 and _checkpoint(11, 8) == 10
    assert [_checkpoint(n, 512) for n in (640, 641, 800, 801)] == [512, 640, 640, 800]
    assert _checkpoint(3, 2) == 2 and _checkpoint(4, 2) == 3  # at least one point more


def _warm_policy(m: int = 40) -> ConfidencePolicy:
    return ConfidencePolicy(classifier=GMMClassifier(warm_start_from=m), random_state=3)


def test_warm_started_fits_are_the_same_fast_and_straightforward(rng):
    # The warm start takes its own path through both builds (the vectorised EM from the
    # checkpoint's mixture, GaussianMixture with weights_init/means_init/precisions_init).
    X, y = make_random_band(150, 200, random_state=np.random.default_rng(20081))[:2]
    assert max(np.unique(y, return_counts=True)[1]) > 100  # a label warm-started twice
    fast = _warm_policy().fit(X, y)
    with reference_path():
        ref = _warm_policy().fit(X, y)
    _assert_same_policy(fast, ref)
    cold = ConfidencePolicy(classifier=None, random_state=3).fit(X, y)
    moved = [
        not np.array_equal(a.means, b.means)
        for a, b in zip(fast.classifier_.mixtures_, cold.classifier_.mixtures_, strict=False)
        if a.n_components > 1 and a.n_components == b.n_components
    ]
    assert any(moved)  # another start than k-means: another optimum, if a near one


def test_a_warm_started_fit_is_a_function_of_its_points(rng):
    # Retrained after every demonstration with a cache, or fitted once on all of them: the
    # same policy to the bit (the checkpoints are prefixes of each label's points).
    X, y = make_random_band(150, 200, random_state=np.random.default_rng(7))[:2]
    order = np.random.default_rng(1).permutation(len(X))
    X, y = X[order], y[order]
    cache = FitCache()
    for n in range(len(X) - 30, len(X) + 1):
        looped = _warm_policy().fit(X[:n], y[:n], fit_cache=cache)
    once = _warm_policy().fit(X, y)
    assert looped.label_names_ == once.label_names_
    np.testing.assert_array_equal(looped.train_labels_, once.train_labels_)
    np.testing.assert_array_equal(looped.thresholds_, once.thresholds_)
    for a, b in zip(looped.classifier_.mixtures_, once.classifier_.mixtures_, strict=True):
        np.testing.assert_array_equal(a.means, b.means)
        np.testing.assert_array_equal(a.covariances, b.covariances)


def test_warm_start_from_is_checked():
    from sklearn.utils._param_validation import InvalidParameterError

    X, y = make_separable(40, random_state=0)
    with pytest.raises(InvalidParameterError, match="warm_start_from"):
        GMMClassifier(warm_start_from=1).fit(X, y)
