"""The policy built with the acceleration wing gives the policy its straightforward twins give.

The twin (tests/twins.py, :func:`twins.straightforward`) fits every candidate mixture with
scikit-learn's ``GaussianMixture``, classifies by einsum and logsumexp, keeps no fit cache and
searches neighbours with the KD-tree. Both must give the same policy (labels, option classes,
training labels, misclassified points; thresholds to 1e-9, mixture parameters to 1e-7) and the
same decisions (confidences and distances to 1e-9), from the same stream of draws.
"""

from __future__ import annotations

import functools

import numpy as np
import pytest

from choicelfd import Algorithm1Options, ClassShares, ConfidencePolicy, GMMClassifier
from choicelfd.datasets import make_random_band, make_separable
from twins import assert_same_policy, straightforward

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
    ref = straightforward(POLICIES[variant]().set_params(random_state=3)).fit(X, y)
    return fast, ref


@functools.cache
def _fitted(name: str, variant: str = "default") -> tuple:
    """Data set ``name`` and its policy and twin, fitted once per test session."""
    X, y = DATASETS[name](np.random.default_rng(20081))
    return (X, y, *_fit_both(X, y, variant))


@pytest.mark.parametrize(
    ("name", "variant"),
    [
        ("band", "default"),
        ("band", "component, both, 2 passes"),
        ("separable", "no options"),
        ("mixed", "no distance test"),
    ],
)
def test_the_wing_and_its_twins_give_the_same_policy(rng, name, variant):
    X, _, fast, ref = _fitted(name, variant)
    assert_same_policy(fast, ref)

    states = np.column_stack(
        [
            rng.uniform(X[:, 0].min() - 1, X[:, 0].max() + 1, 3000),
            rng.uniform(X[:, 1].min() - 1, X[:, 1].max() + 1, 3000),
        ]
    )
    a = fast.classify(states)
    b = ref.classify(states)
    proba_ref = ref.classifier_.predict_proba(states)
    np.testing.assert_array_equal(a.label, b.label)
    np.testing.assert_array_equal(a.boundary, b.boundary)
    np.testing.assert_allclose(a.confidence, b.confidence, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(a.distance, b.distance, rtol=1e-9, atol=1e-12)
    np.testing.assert_array_equal(a.autonomous, b.autonomous)
    np.testing.assert_allclose(fast.classifier_.predict_proba(states), proba_ref, atol=1e-9)
    assert fast.predict(states).tolist() == ref.predict(states).tolist()


@pytest.mark.parametrize("name", ["band", "mixed"])
def test_decisions_are_the_twins(rng, name):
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
        assert da.distance == pytest.approx(db.distance, rel=1e-9, abs=1e-12)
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


def _warm_policy(m: int = 40) -> ConfidencePolicy:
    return ConfidencePolicy(classifier=GMMClassifier(warm_start_from=m), random_state=3)


def test_warm_started_fits_are_their_twins(rng):
    # The warm start takes its own path through both builds (the vectorised EM from the
    # checkpoint's mixture, GaussianMixture with weights_init/means_init/precisions_init).
    X, y = make_random_band(150, 200, random_state=np.random.default_rng(20081))[:2]
    assert max(np.unique(y, return_counts=True)[1]) > 100  # a label warm-started twice
    fast = _warm_policy().fit(X, y)
    ref = straightforward(_warm_policy()).fit(X, y)
    assert_same_policy(fast, ref)
    cold = ConfidencePolicy(classifier=None, random_state=3).fit(X, y)
    moved = [
        not np.array_equal(a.means, b.means)
        for a, b in zip(fast.classifier_.mixtures_, cold.classifier_.mixtures_, strict=False)
        if a.n_components > 1 and a.n_components == b.n_components
    ]
    assert any(moved)  # another start than k-means: another optimum, if a near one


def test_a_large_batch_classifies_as_smaller_ones_do(rng):
    # From 2^17 states on, classify() searches the nearest demonstrations in a second thread
    # beside the classifier: the same arrays as two batches below that size.
    X, y, _ = make_random_band(random_state=3)
    policy = ConfidencePolicy(random_state=0).fit(X, y)
    states = rng.uniform(X.min(axis=0) - 1, X.max(axis=0) + 1, size=(140_000, 2))
    whole = policy.classify(states)
    halves = [policy.classify(states[:70_000]), policy.classify(states[70_000:])]
    for name in whole.__dataclass_fields__:
        np.testing.assert_array_equal(
            getattr(whole, name), np.concatenate([getattr(h, name) for h in halves])
        )
    assert np.isinf(whole.distance).any() and np.isfinite(whole.distance).any()
