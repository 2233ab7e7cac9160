"""Option classes that cover the conflict and nothing else (issue 7): the "inseparable" method."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from choicelfd import ConfidencePolicy, GMMClassifier
from choicelfd.classifiers.adaptive import AdaptiveGMMClassifier
from choicelfd.datasets import make_choice_band, make_random_band, make_separable
from choicelfd.separability import inseparable_mask, local_separability, restrict_throughout

GRID = np.random.default_rng(12345).uniform(0, 10, size=(3000, 2))
HEART = (GRID[:, 0] > 4.4) & (GRID[:, 0] < 5.6)
CLEAN = (GRID[:, 0] < 3.6) | (GRID[:, 0] > 6.4)


def _offers_both(policy: ConfidencePolicy, X: np.ndarray) -> np.ndarray:
    res = policy.classify(X)
    return np.array([len(policy.labels_[k]) > 1 for k in res.label])


def test_choice_band_covered_by_inseparable_method() -> None:
    """A random F/L band between clean F and L regions: both offered in its heart, one outside."""
    heart, clean, complete = [], [], []
    for seed in range(8):
        X, y, _ = make_choice_band(random_state=seed)
        policy = ConfidencePolicy(option_members="inseparable", random_state=seed).fit(X, y)
        both = _offers_both(policy, GRID)
        heart.append(both[HEART].mean())
        clean.append(1 - both[CLEAN].mean())
        complete.append(policy.is_complete_)
        assert {o.name for o in policy.option_classes_} <= {"O-FL"}
    assert np.mean(heart) >= 0.8
    assert min(clean) >= 0.95
    assert sum(complete) > len(complete) / 2


def test_literal_method_covers_little_of_the_band() -> None:
    """The reference: Algorithm 1's low-confidence set covers a small part of the same band."""
    X, y, _ = make_choice_band(random_state=0)
    literal = ConfidencePolicy(option_members="low_confidence", random_state=0).fit(X, y)
    new = ConfidencePolicy(option_members="inseparable", random_state=0).fit(X, y)
    assert _offers_both(literal, GRID)[HEART].mean() < 0.5 < _offers_both(new, GRID)[HEART].mean()
    assert literal.misclassified_.sum() > new.misclassified_.sum()


def test_random_band_points_are_inseparable_clean_points_are_not() -> None:
    X, y, band = make_random_band(random_state=3)
    codes = np.select([y == "F", y == "L"], [0, 1], 2)
    mask = inseparable_mask(X, codes)
    assert mask[band].mean() > 0.85
    assert mask[~band].mean() < 0.05


def test_separable_blobs_form_no_option_class() -> None:
    X, y = make_separable(300, random_state=0)
    policy = ConfidencePolicy(option_members="inseparable", random_state=0).fit(X, y)
    assert policy.option_classes_ == []


def test_clean_boundary_is_separable() -> None:
    """Two clean regions touching along a line: mixed neighbourhoods, but separable."""
    rng = np.random.default_rng(1)
    X = rng.uniform(0, 10, size=(400, 2))
    codes = (X[:, 0] > 5).astype(int)
    sep = local_separability(X, codes, k=12)
    edge = np.abs(X[:, 0] - 5) < 0.5
    assert sep.mixed[edge].mean() > 0.3
    assert sep.inseparable(0.05)[edge].mean() < 0.2


def test_throughout_drops_an_action_seen_only_at_the_edge() -> None:
    """F and L interleaved, a few R at one end: the option offers F and L, never R."""
    rng = np.random.default_rng(0)
    X = np.column_stack([rng.uniform(0, 10, 60), rng.uniform(0, 1, 60)])
    codes = rng.integers(0, 2, 60)
    X = np.vstack([X, [[10.2, 0.5], [10.3, 0.4], [10.4, 0.6]]])
    codes = np.r_[codes, [2, 2, 2]]
    near = local_separability(X, codes, k=12).near
    group = [(np.arange(63), frozenset({0, 1, 2}))]
    ((idx, acts),) = restrict_throughout(group, codes, near, throughout=0.5)
    assert acts == frozenset({0, 1})
    assert not np.isin(np.arange(60, 63), idx).any()


def test_literal_method_stays_selectable_and_unchanged() -> None:
    """The paper's Algorithm 1 is one switch away and is what the Table I reproduction runs."""
    from choicelfd.experiments.table1 import Table1Config

    X, y, _ = make_random_band(random_state=0)
    a = ConfidencePolicy(random_state=0, option_members="low_confidence").fit(X, y)
    b = Table1Config().policy("CE-Opt", 0).set_params(commit_actions=None).fit(X, y)
    assert [o.name for o in a.option_classes_] == [o.name for o in b.option_classes_]
    assert np.array_equal(a.train_labels_, b.train_labels_)


@pytest.mark.parametrize(
    ("name", "value"),
    [
        ("option_neighbours", 2),
        ("option_neighbours", 4.5),
        ("option_alpha", 0.0),
        ("option_alpha", 1.5),
        ("option_throughout", 2.0),
        ("option_members", "separable"),
    ],
)
def test_bad_option_parameters_are_refused(name: str, value: Any) -> None:
    X, y, _ = make_random_band(30, 30, random_state=0)
    with pytest.raises(ValueError, match=name):
        ConfidencePolicy(**{name: value}).fit(X, y)


def test_adaptive_gmm_never_misclassifies_more_and_respects_its_cap() -> None:
    X, y, _ = make_choice_band(300, random_state=2)
    base = GMMClassifier(random_state=0).fit(X, y)
    adapt = AdaptiveGMMClassifier(adapt_max_components=6, random_state=0).fit(X, y)
    assert (adapt.predict(X) != y).sum() <= (base.predict(X) != y).sum()
    assert max(m.n_components for m in adapt.mixtures_) <= 6
    _, _, boundary = adapt.classify(X[:5])
    assert boundary.max() < adapt.n_boundaries_
