"""Confidence thresholds: the paper's in-sample rule and the library's calibrated one."""

from __future__ import annotations

import numpy as np
import pytest
from sklearn.base import clone
from sklearn.ensemble import RandomForestClassifier

from choicelfd import ConfidencePolicy, PaperThresholds, RiskThresholds, paper_policy
from choicelfd.classifiers.adapter import ProbabilisticClassifier
from choicelfd.classifiers.held_out import held_out_labels, trial_folds
from choicelfd.thresholds import risk_threshold


def _field(rng: np.random.Generator, n: int = 400) -> tuple[np.ndarray, np.ndarray]:
    """Forward to the west, a band of random Left/Right, Right to the east."""
    X = rng.uniform(0, 10, size=(n, 2))
    band = rng.choice(["L", "R"], size=n)
    y = np.where(X[:, 0] < 3.5, "F", np.where(X[:, 0] > 6.5, "R", band))
    return X, y


def test_risk_threshold_is_the_lowest_confidence_whose_errors_above_stay_within_risk():
    # 40 right at 0.95, 5 wrong at 0.6: acting above 0.6 keeps the errors at (0 + 1) / 41
    conf = np.r_[np.full(40, 0.95), np.full(5, 0.6)]
    wrong = np.r_[np.zeros(40, bool), np.ones(5, bool)]
    assert risk_threshold(conf, wrong, 0.05) == pytest.approx(0.6)
    assert risk_threshold(conf, wrong, 0.2) == 0.0  # (5 + 1) / 46 <= 0.2: act everywhere
    # ten right points cannot show a 5% risk: (0 + 1) / 11 > 0.05
    assert risk_threshold(np.full(10, 0.9), np.zeros(10, bool), 0.05) == 1.0
    assert risk_threshold([], [], 0.05) == 1.0


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_a_larger_risk_never_raises_a_threshold(seed):
    rng = np.random.default_rng(seed)
    conf = rng.uniform(0.3, 1.0, size=300)
    wrong = rng.random(300) < 0.4 * (1 - conf)
    bnd = rng.integers(0, 4, size=300)
    previous = None
    for risk in (0.01, 0.02, 0.05, 0.1, 0.2):
        thr = RiskThresholds(risk=risk).thresholds(conf, bnd, wrong, 5)
        if previous is not None:
            assert np.all(thr <= previous + 1e-12)
        previous = thr


def test_the_paper_method_keeps_the_papers_in_sample_rule():
    assert isinstance(paper_policy().thresholds, PaperThresholds)
    assert isinstance(ConfidencePolicy().thresholds, RiskThresholds)
    policy = ConfidencePolicy().set_params(thresholds__risk=0.02)
    assert policy.get_params()["thresholds__risk"] == 0.02
    assert clone(policy).thresholds.risk == 0.02
    with pytest.raises(ValueError, match="risk"):
        ConfidencePolicy(thresholds=RiskThresholds(risk=1.5)).fit([[0.0], [1.0]], ["a", "b"])


def test_a_forest_scored_on_its_own_points_is_sure_everywhere_but_not_out_of_bag():
    rng = np.random.default_rng(0)
    X, y = _field(rng)
    forest = RandomForestClassifier(n_estimators=50, random_state=0)
    in_sample = ConfidencePolicy(
        options=None, classifier=forest, thresholds=PaperThresholds(), random_state=0
    ).fit(X, y)
    honest = ConfidencePolicy(options=None, classifier=forest, random_state=0).fit(X, y)
    band = (X[:, 0] > 3.5) & (X[:, 0] < 6.5)
    # on its own points the forest is nearly always right, even where the labels are random
    assert in_sample.misclassified_[band].mean() < 0.1
    assert honest.misclassified_[band].mean() > 0.3  # out of bag the band is a coin toss
    assert honest.misclassified_[~band].mean() < 0.1
    assert not honest.is_complete_


def test_out_of_bag_scores_are_the_trees_that_did_not_draw_the_point():
    rng = np.random.default_rng(1)
    X, y = _field(rng, 200)
    codes = np.unique(y, return_inverse=True)[1]
    clf = ProbabilisticClassifier(RandomForestClassifier(n_estimators=30, random_state=0))
    clf.fit(X, codes)
    pred, conf, bnd = held_out_labels(None, clf, X, codes, groups=None, folds=5, seed=0, cache=None)
    est = clf.estimator_
    i = 7
    votes = [
        t.predict_proba(X[i : i + 1])[0]
        for t, drawn in zip(est.estimators_, est.estimators_samples_, strict=True)
        if i not in drawn
    ]
    expected = np.mean(votes, axis=0)
    assert pred[i] == np.argmax(expected)
    assert conf[i] == pytest.approx(expected.max())
    assert bnd[i] == pred[i]  # a forest's decision boundary is its predicted class


def test_folds_keep_whole_trials_and_stay_put_as_trials_arrive():
    groups = np.array([3, 3, 1, 1, 7, 7, 7, 2, 9, 4, 4])
    fold = trial_folds(groups.size, groups, 3)
    for g in np.unique(groups):
        assert np.unique(fold[groups == g]).size == 1  # a trial is never split
    more = trial_folds(groups.size + 2, np.r_[groups, 5, 5], 3)
    assert np.array_equal(more[: groups.size], fold)  # a new trial moves no old one
    assert trial_folds(5, None, 3).tolist() == [0, 1, 2, 0, 1]  # no trials: points dealt round


def test_plain_ce_on_a_conflict_band_is_never_complete():
    for seed in range(4):
        X, y = _field(np.random.default_rng(seed))
        policy = ConfidencePolicy(options=None, random_state=seed).fit(X, y)
        assert not policy.is_complete_
        with_options = ConfidencePolicy(random_state=seed).fit(X, y)
        assert any(o.actions == {"L", "R"} for o in with_options.option_classes_)


def test_thresholds_are_set_from_points_of_trials_the_classifier_did_not_fit():
    rng = np.random.default_rng(3)
    X, y = _field(rng, 300)
    groups = np.arange(300) // 30  # ten trials
    policy = ConfidencePolicy(options=None, classifier=None, random_state=0)
    policy.fit(X, y, groups=groups)
    assert policy.train_confidence_.shape == (300,)
    assert policy.train_boundary_.shape == (300,)
    band = (X[:, 0] > 3.5) & (X[:, 0] < 6.5)
    assert policy.misclassified_[band].mean() > 0.25
