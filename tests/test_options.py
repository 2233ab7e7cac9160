"""Algorithm 1 (paper, section V), piece by piece and as a whole."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import stats

from choicelfd import paper_policy
from choicelfd.confidence import boundary_thresholds
from choicelfd.datasets import make_random_band, make_separable
from choicelfd.novelty import mean_nearest_neighbor_distance
from choicelfd.options import (
    OptionClass,
    conflict_mask,
    find_option_groups,
    grow_groups,
    option_name,
    radius_components,
)

# The paper's Algorithm 1 as written; the library's default option classes are another method.


def test_algorithm_1_step_by_step_on_a_hand_made_dataset():
    """A dataset whose option class can be worked out on paper.

    Points on a line, one unit apart within each group:
      x = 0..3    F F F F            confident
      x = 10..14  L R L R L          low confidence  -> the option class O-LR
      x = 20, 21  L R                low confidence, but only 2 points (Size(c) > 3 fails)
      x = 30..33  L L L L            low confidence, but one action (Size(A) > 1 fails)
    """
    xs = [0, 1, 2, 3, 10, 11, 12, 13, 14, 20, 21, 30, 31, 32, 33]
    X = np.column_stack([xs, np.zeros(len(xs))]).astype(float)
    codes = np.array([0] * 4 + [1, 2, 1, 2, 1] + [1, 2] + [1] * 4)  # 0=F, 1=L, 2=R
    # The classifier's view, as if read off the policy: boundary 0 is F's component, 1 and 2 L's
    # and R's. In the mixed groups some points are misclassified (x = 11, 12 and 20).
    conf = np.array([0.99] * 4 + [0.5, 0.5, 0.5, 0.5, 0.5] + [0.6, 0.5] + [0.55] * 4)
    bnd = np.array([0] * 4 + [1, 2, 1, 2, 1] + [1, 2] + [1] * 4)
    wrong = np.array([False] * 4 + [False, True, True, False, False] + [True, False] + [False] * 4)

    # Line 2: M, the points at or below their boundary's threshold.
    tau = boundary_thresholds(conf, bnd, wrong, 3)
    np.testing.assert_allclose(tau, [0.0, 0.55, 0.5])  # L: mean(0.5, 0.6); R: mean(0.5)
    M = conf <= tau[bnd]
    # x = 20 was misclassified but sits above the mean of its boundary's errors, so it is not
    # in M: the literal reading leaves part of a conflict outside the low-confidence set.
    assert np.flatnonzero(M).tolist() == [4, 5, 6, 7, 8, 10, 11, 12, 13, 14]

    # Line 3: every point's nearest other point is 1 away, so d = 1 and r = 1.5 d = 1.5.
    d = mean_nearest_neighbor_distance(X)
    assert d == pytest.approx(1.0)
    # Line 4: connected components of M within r.
    comps = radius_components(X, 1.5 * d, M)
    assert [c.tolist() for c in comps] == [[4, 5, 6, 7, 8], [10], [11, 12, 13, 14]]
    # Lines 5-8: only the first has more than 3 points and more than one action.
    groups = find_option_groups(X, codes, M, 1.5 * d)
    assert len(groups) == 1
    idx, acts = groups[0]
    assert idx.tolist() == [4, 5, 6, 7, 8] and acts == frozenset({1, 2})
    # The class chooses L 3/5 and R 2/5 of the time: as often as each was demonstrated.
    opt = OptionClass.from_points(idx, [("F", "L", "R")[c] for c in codes])
    assert opt.name == "O-LR" and opt.actions == frozenset("LR")
    assert dict(opt.weights) == pytest.approx({"L": 0.6, "R": 0.4})


def test_option_name_follows_action_order():
    assert option_name("LF", order="FLR") == "O-FL"
    assert option_name(["left", "right"]) == "O-left|right"


def test_conflict_mask_and_growth():
    X = np.array([[0.0, 0], [1, 0], [2, 0], [3, 0], [4, 0], [10, 0]])
    codes = np.array([0, 0, 1, 1, 1, 1])
    assert conflict_mask(X, codes, 1.1).tolist() == [False, True, True, False, False, False]
    grown = grow_groups(X, codes, [(np.array([1, 2]), frozenset({0, 1}))], radius=1.1)
    assert grown[0][0].tolist() == [0, 1, 2, 3, 4]  # walks the chain, never reaches x=10


def test_biased_choice_follows_demonstration_counts():
    """The choice is biased by the class's label counts (paper, section V): a chi-square test."""
    labels = ["L"] * 30 + ["R"] * 10
    opt = OptionClass.from_points(np.arange(40), labels)
    rng = np.random.default_rng(7)
    draws = [opt.choose(rng) for _ in range(4000)]
    observed = [draws.count("L"), draws.count("R")]
    assert stats.chisquare(observed, f_exp=[3000, 1000]).pvalue > 0.01
    # ... and a uniform choice would be rejected outright.
    assert stats.chisquare(observed, f_exp=[2000, 2000]).pvalue < 1e-6


def test_option_class_forms_where_labels_were_random_and_not_in_separable_data(rng):
    X, y, _ = make_random_band(150, 300, random_state=rng)
    policy = paper_policy(random_state=0).fit(X, y)
    assert [o.name for o in policy.option_classes_] == ["O-LR"]
    assert not policy.is_complete_

    Xs, ys = make_separable(random_state=rng)
    clean = paper_policy(random_state=0).fit(Xs, ys)
    assert clean.option_classes_ == []
    assert clean.label_names_ == ["F", "L", "R"]


def _stripes(rng, n):
    """Six stripes across x in [4, 10): L, R, L, R, L, R; separable, but only with 3 components."""
    X = np.column_stack([rng.uniform(4, 10, n), rng.uniform(-1, 1, n)])
    y = np.where(np.floor(X[:, 0] - 4).astype(int) % 2 == 0, "L", "R")
    return X, list(y)


def test_option_class_dissolves_when_new_data_separate_the_region():
    """Option classes are re-derived at every fit, so early spurious ones dissolve (section V).

    With 16 demonstrations over six stripes, each label has too few points for the three
    components the stripes need: L and R look interleaved and an option class forms. With 900
    more, the mixtures resolve the stripes and the option class is gone.
    """
    rng = np.random.default_rng(0)
    Xf = np.column_stack([rng.uniform(-4, 0, 20), rng.uniform(-1, 1, 20)])
    X0, y0 = _stripes(rng, 16)
    X, y = np.vstack([Xf, X0]), ["F"] * 20 + y0
    early = paper_policy(random_state=0).fit(X, y)
    assert [o.name for o in early.option_classes_] == ["O-LR"]
    X1, y1 = _stripes(rng, 900)
    later = paper_policy(random_state=0).fit(np.vstack([X, X1]), y + y1)
    assert later.option_classes_ == []
    assert [m.n_components for m in later.classifier_.mixtures_][1:] == [3, 3]
