"""Straightforward twins of the acceleration wing (:mod:`choicelfd.accel`), for the tests.

Each twin computes what a part of the wing computes, the plain way: every distance and a full
sort for the nearest neighbours, scikit-learn's ``GaussianMixture`` for the mixtures' EM, the
estimators' own ``predict_proba`` for the compiled forest, ``einsum`` and ``logsumexp`` for the
component table. The wing's tests compare the two.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray
from scipy.special import logsumexp
from sklearn.base import clone
from sklearn.mixture import GaussianMixture

from choicelfd import ConfidencePolicy, GMMClassifier, ProbabilisticClassifier
from choicelfd.classifiers.gmm import EMFitter, LabelMixture, fitted_mixture


def all_distances(X: NDArray[np.float64], x: NDArray[np.float64]) -> NDArray[np.float64]:
    """The distance from one state ``x`` to every point of ``X``."""
    return np.sqrt(((X - x) ** 2).sum(axis=1))


def kneighbors(
    X: NDArray[np.float64], x: NDArray[np.float64], k: int
) -> tuple[NDArray[np.float64], NDArray[np.intp]]:
    """The ``k`` nearest points of ``X`` to ``x`` by a full sort: distances and indices."""
    dist = all_distances(X, x)
    order = np.argsort(dist, kind="stable")[:k]
    return dist[order], order


def ties_at_k(X: NDArray[np.float64], x: NDArray[np.float64], k: int) -> bool:
    """Whether the ``k``-th nearest point to ``x`` ties with the next one (which of them is
    returned is then the KD-tree's choice)."""
    dist = np.sort(all_distances(X, x))
    return k < dist.size and bool(np.isclose(dist[k - 1], dist[k], rtol=1e-12, atol=0))


def nearest_distances(
    X: NDArray[np.float64], Q: NDArray[np.float64], bound: float | None = None
) -> NDArray[np.float64]:
    """Each row of ``Q``'s distance to its nearest point of ``X``; beyond ``bound``, inf."""
    out = (
        np.array([all_distances(X, q).min() for q in Q]) if X.shape[0] else np.full(len(Q), np.inf)
    )
    if bound is not None:
        out[out > bound] = np.inf
    return out


# -- the mixtures: GaussianMixture for the EM, einsum and logsumexp for the component table --


class GaussianMixtureFitter(EMFitter):
    """The candidates as scikit-learn's ``GaussianMixture`` fits them (the EM's twin)."""

    def cold(self, X: NDArray[np.float64], k: int) -> LabelMixture | None:
        gm = GaussianMixture(
            n_components=k,
            covariance_type="full",
            reg_covar=self.reg_covar,
            n_init=self.n_init,
            max_iter=self.max_iter,
            tol=self.tol,
            random_state=self.seed,
        )
        return fitted_mixture(gm, X)

    def warm(self, X: NDArray[np.float64], init: LabelMixture) -> LabelMixture | None:
        gm = GaussianMixture(
            n_components=init.n_components,
            covariance_type="full",
            reg_covar=self.reg_covar,
            max_iter=self.max_iter,
            tol=self.tol,
            random_state=self.seed,
            weights_init=init.weights,
            means_init=init.means,
            precisions_init=np.linalg.inv(init.covariances),
        )
        return fitted_mixture(gm, X)


def classify_block(
    clf: GMMClassifier, X: NDArray[np.float64]
) -> tuple[NDArray[np.float64], NDArray[np.intp], NDArray[np.float64], NDArray[np.intp]]:
    """Posterior, class, confidence and boundary of rows by einsum and logsumexp (the component
    table's twin)."""
    log_dens = clf._log_component_density(X)
    n_classes = len(clf.classes_)
    log_class = np.full((X.shape[0], n_classes), -np.inf)
    for c in range(n_classes):
        log_class[:, c] = logsumexp(log_dens[:, clf.component_class_ == c], axis=1)
    log_total = logsumexp(log_class, axis=1, keepdims=True)
    posterior = np.exp(log_class - log_total)
    pred = np.argmax(log_class, axis=1)
    masked = np.where(clf.component_class_[None, :] == pred[:, None], log_dens, -np.inf)
    boundary = np.argmax(masked, axis=1)
    if clf.confidence == "posterior":
        confidence = posterior[np.arange(X.shape[0]), pred]
    else:
        confidence = np.exp(masked[np.arange(X.shape[0]), boundary] - log_total[:, 0])
    return posterior, pred, confidence, boundary


class StraightforwardGMMClassifier(GMMClassifier):
    """:class:`~choicelfd.GMMClassifier` built the straightforward way: ``GaussianMixture`` for
    every candidate, no fit cache, classification by einsum and logsumexp."""

    _FITTER = GaussianMixtureFitter

    def fit(self, X, y, *, fit_cache=None, label_names=None, check_input=True):  # type: ignore[no-untyped-def]
        return super().fit(X, y, label_names=label_names, check_input=check_input)

    def _classify_rows(self, X, posterior=True):  # type: ignore[no-untyped-def]
        return classify_block(self, X)

    def classify_one(self, x: NDArray[np.float64]) -> tuple[int, float, int]:
        _, pred, conf, bnd = classify_block(self, x[None, :])
        return int(pred[0]), float(conf[0]), int(bnd[0])


def straightforward(policy: ConfidencePolicy) -> ConfidencePolicy:
    """An unfitted copy of ``policy`` built the straightforward way: its mixtures
    (:class:`StraightforwardGMMClassifier`, with the same parameters) and the KD-tree for the
    neighbours. Fit it without a fit cache."""
    params = policy.get_params(deep=False)
    given = params["classifier"]
    if given is None or type(given) is GMMClassifier:
        mixtures = {} if given is None else given.get_params()
        params["classifier"] = StraightforwardGMMClassifier(**mixtures)
    params["neighbour_algorithm"] = "kd_tree"
    return type(policy)(
        **{k: clone(v) if hasattr(v, "get_params") else v for k, v in params.items()}
    )


def assert_same_policy(fast: ConfidencePolicy, ref: ConfidencePolicy) -> None:
    """The same labels, option classes, training labels and misclassified points; thresholds
    to 1e-9 and the mixtures' parameters to 1e-7."""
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


class UncompiledClassifier(ProbabilisticClassifier):
    """:class:`~choicelfd.ProbabilisticClassifier` asking scikit-learn's own ``predict_proba``
    (the compiled forest's twin)."""

    def _fast_forest(self) -> None:
        return None
