from __future__ import annotations

import numpy as np
import pytest
from sklearn.exceptions import NotFittedError
from sklearn.utils.estimator_checks import parametrize_with_checks

from choicelfd import ConfidencePolicy, GMMClassifier


@parametrize_with_checks([GMMClassifier(random_state=0)])
def test_sklearn_estimator_checks(estimator, check):
    check(estimator)


def test_one_point_per_label_is_a_valid_fit():
    X = np.array([[0.0, 0.0], [10.0, 0.0]])
    clf = GMMClassifier(random_state=0).fit(X, ["F", "L"])
    labels, conf, bnd = clf.classify([[0.5, 0.0], [9.0, 1.0]])
    assert labels.tolist() == ["F", "L"]
    assert np.all(conf > 0.99)
    assert bnd.tolist() == [0, 1]
    # The single point's covariance is the shrunk prior: a tenth of the data's spread (times
    # kappa / (1 + kappa)), not a degenerate zero matrix.
    cov = clf.mixtures_[0].covariances[0]
    expected = 0.01 * X.var(axis=0)[0] * 3 / 4
    np.testing.assert_allclose(np.diag(cov), expected, rtol=1e-4)


def test_single_demonstration_overall():
    clf = GMMClassifier().fit([[1.0, 2.0]], ["F"])
    labels, conf, _ = clf.classify([[100.0, -50.0]])
    assert labels.tolist() == ["F"] and conf[0] == pytest.approx(1.0)


def test_small_labels_shrink_towards_prior():
    rng = np.random.default_rng(0)
    X = np.vstack([rng.normal(0, 1, (200, 2)), [[5.0, 5.0], [5.0, 5.2]]])
    y = ["F"] * 200 + ["L"] * 2
    clf = GMMClassifier(random_state=0).fit(X, y)
    small = clf.mixtures_[1].covariances[0]
    # Two nearly equal points: the sample covariance is tiny along x; shrinkage keeps it proper.
    assert np.linalg.eigvalsh(small).min() > 0.005 * X.var(axis=0).min()


def test_components_chosen_by_bic():
    rng = np.random.default_rng(1)
    X = np.vstack([rng.normal(0, 0.3, (60, 2)), rng.normal(6, 0.3, (60, 2))])
    clf = GMMClassifier(random_state=0).fit(X, ["F"] * 120)
    assert clf.mixtures_[0].n_components == 2
    one = GMMClassifier(max_components=1, random_state=0).fit(X, ["F"] * 120)
    assert one.mixtures_[0].n_components == 1
    # Never more components than the points allow (3 points per 2-D component).
    few = GMMClassifier(random_state=0).fit(X[:5], ["F"] * 5)
    assert few.mixtures_[0].n_components == 1


def test_boundary_is_a_component_of_the_predicted_label(rng):
    X = np.vstack([rng.normal(0, 1, (80, 2)), rng.normal(5, 1, (80, 2))])
    y = np.array(["F"] * 80 + ["L"] * 80)
    clf = GMMClassifier(random_state=0).fit(X, y)
    labels, conf, bnd = clf.classify(X)
    assert np.all(clf.classes_[clf.component_class_[bnd]] == labels)
    assert np.all((conf >= 0.5) & (conf <= 1.0))
    np.testing.assert_allclose(clf.predict_proba(X).sum(axis=1), 1.0)
    comp = GMMClassifier(confidence="component", random_state=0).fit(X, y)
    assert np.all(comp.classify(X)[1] <= conf + 1e-12)


def test_batch_classification_in_blocks_matches_rows(rng):
    X = rng.normal(0, 1, (50, 2))
    y = np.where(X[:, 0] > 0, "L", "R")
    clf = GMMClassifier(random_state=0).fit(X, y)
    big = rng.normal(0, 2, (70_000, 2))
    labels, conf, bnd = clf.classify(big)
    l2, c2, b2 = clf.classify(big[-5:])
    assert labels[-5:].tolist() == l2.tolist()
    np.testing.assert_allclose(conf[-5:], c2)
    assert bnd[-5:].tolist() == b2.tolist()


def test_unfitted_raises_not_fitted():
    with pytest.raises(NotFittedError):
        GMMClassifier().classify([[0.0, 0.0]])


@pytest.mark.parametrize(
    "params",
    [{"max_components": 0}, {"confidence": "max"}, {"prior_scale": -1.0}],
)
def test_bad_parameters_are_named(params):
    with pytest.raises(ValueError, match=next(iter(params))):
        GMMClassifier(**params).fit([[0.0, 0.0], [1.0, 1.0]], ["F", "L"])


def test_a_feature_without_spread_in_a_label_is_flagged_and_logged(caplog) -> None:
    import logging

    import choicelfd.classifiers.gmm as gmm

    rng = np.random.default_rng(0)
    onehot = np.eye(3)[rng.integers(0, 3, 300)]
    X = np.c_[onehot, rng.normal(size=300)]
    y = np.where(X[:, 0] == 1, "a", "b")
    gmm._WARNED_DEGENERATE = False
    with caplog.at_level(logging.WARNING, logger="choicelfd.classifiers.gmm"):
        clf = GMMClassifier(random_state=0).fit(X, y)
    assert clf.degenerate_
    assert any("no spread along some feature" in r.getMessage() for r in caplog.records)
    clean = GMMClassifier(random_state=0).fit(rng.normal(size=(100, 2)), ["a", "b"] * 50)
    assert not clean.degenerate_


def test_a_collapsed_component_survives_a_large_scale() -> None:
    # Label 2 of this library has a 4-component mixture with components collapsed to the
    # regularisation; at 1e9 times the scale an absolute reg_covar=1e-6 is below float64's
    # resolution of the covariances, the candidate's Cholesky failed and the label fell back
    # to one component.
    from choicelfd.teachers import record_library

    lib = record_library(12, 3)
    X, y = lib.states, lib.actions
    want = [m.n_components for m in GMMClassifier(random_state=1).fit(X, y).mixtures_]
    big = GMMClassifier(random_state=1).fit(X * 1e9, y)
    assert [m.n_components for m in big.mixtures_] == want == [4, 4, 4]
    var = (X * 1e9).var(axis=0).mean()
    assert big.reg_covar_ == pytest.approx(1e-12 * var)
    # at the data's own scale (variance ~1e5) reg_covar stays 1e-6 in its units
    assert GMMClassifier().fit(X, y).reg_covar_ == 1e-6


def _embedded(rng: np.random.Generator, n: int, d: int) -> tuple[np.ndarray, np.ndarray]:
    """Two actions separated in the plane, a band of random choice, in ``d`` features."""
    P = rng.uniform(0, 10, size=(n, 2))
    y = np.where(P[:, 0] < 4, "F", rng.choice(["L", "R"], size=n)).astype(object)
    rotation, _ = np.linalg.qr(rng.normal(size=(d, d)))
    X = np.hstack([P, rng.normal(scale=0.3, size=(n, d - 2))]) @ rotation.T
    return X, y


def test_streamed_classification_equals_the_posterior_path(rng):
    X, y = _embedded(rng, 300, 4)
    policy = ConfidencePolicy(classifier=None, scale=None, random_state=0).fit(X, y)
    states = rng.normal(size=(70_000, 4)) * 4 + 5  # more than two blocks of rows
    res = policy.classify(states)
    clf = policy.classifier_
    _, pred, conf, bnd = clf.classify_codes(states)
    np.testing.assert_array_equal(res.label, clf.classes_[pred])
    np.testing.assert_array_equal(res.confidence, conf)
    np.testing.assert_array_equal(res.boundary, bnd)
    labels, confidence, boundary = clf.classify(states)
    np.testing.assert_array_equal(labels, clf.classes_[pred])
    np.testing.assert_array_equal(confidence, conf)
    np.testing.assert_array_equal(boundary, bnd)
    np.testing.assert_array_equal(clf.predict(states), clf.classes_[pred])
