"""The fit cache (choicelfd.accel.cache) changes nothing but time.

A retrain through the cache, as a learner makes one after every demonstration, gives the
policy a cold fit gives (and the straightforward twin gives, tests/twins.py); the cache is
bounded and pickles empty.
"""

from __future__ import annotations

import pickle

import numpy as np
import pytest

from choicelfd import CBALearner, ConfidencePolicy, GMMClassifier
from choicelfd.accel.cache import FitCache
from choicelfd.datasets import make_random_band, make_separable
from twins import assert_same_policy, straightforward

#: The mixtures on raw features with the mean spacing (what the cache counts were measured on).
RAW = {"classifier": None, "scale": None, "novelty_quantile": None}


def test_a_learner_through_the_cache_ends_with_the_twins_policy(rng):
    X, y, _ = make_random_band(40, 60, random_state=rng)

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
    ref = straightforward(ConfidencePolicy(random_state=5, **RAW))
    ref.fit(learner.X_, learner.y_, groups=learner.trials_, corrects=learner.corrects_)
    assert_same_policy(learner.policy_, ref)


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


def test_fit_cache_is_bounded_in_bytes():
    # Entries are counted by their arrays: a bound of three 32-feature candidates' bytes keeps
    # three of them, the most recently used, and the count follows what is dropped or replaced.
    from choicelfd.classifiers.gmm import LabelMixture

    def candidate(k: int = 4, d: int = 32) -> LabelMixture:
        return LabelMixture(np.ones(k), np.zeros((k, d)), np.zeros((k, d, d)), 0.0)

    one = FitCache(max_entries=1)
    one.put("a", candidate())
    size = one.nbytes
    assert size > candidate().covariances.nbytes
    cache = FitCache(max_bytes=3 * size)
    for key in "abcd":
        cache.put(key, candidate())
    assert len(cache) == 3 and cache.nbytes == 3 * size and cache.get("a") == (False, None)
    cache.put("d", candidate())  # replaced, not counted twice
    assert len(cache) == 3 and cache.nbytes == 3 * size
    big = FitCache(max_bytes=1)  # an entry larger than the bound is kept alone
    big.put("a", candidate())
    big.put("b", candidate())
    assert len(big) == 1 and big.get("b")[0]
    assert pickle.loads(pickle.dumps(cache)).max_bytes == 3 * size
    with pytest.raises(ValueError, match="max_bytes"):
        FitCache(max_bytes=0)


def _warm_policy(m: int = 40) -> ConfidencePolicy:
    return ConfidencePolicy(classifier=GMMClassifier(warm_start_from=m), random_state=3)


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
