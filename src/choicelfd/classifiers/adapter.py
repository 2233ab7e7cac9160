"""Any scikit-learn classifier as a policy classifier ``C : s -> (a, c, db)``.

The option-class algorithm is classifier independent (paper, section V). A classifier with
``predict_proba`` gives the label and its confidence; its decision boundary is the predicted class
itself, so each class keeps one confidence threshold.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from sklearn.base import BaseEstimator, ClassifierMixin, clone
from sklearn.utils.multiclass import check_classification_targets
from sklearn.utils.validation import check_is_fitted, validate_data

from choicelfd._params import ParamNamesOnce
from choicelfd.accel.forest import CompiledForest, compilable, threads
from choicelfd.classifiers.gmm import GMMClassifier

__all__ = [
    "ProbabilisticClassifier",
    "classify_labels",
    "classify_one",
    "classify_training_labels",
    "policy_classifier",
]


class ProbabilisticClassifier(ParamNamesOnce, ClassifierMixin, BaseEstimator):
    """Wrap a scikit-learn classifier with ``predict_proba`` as a policy classifier.

    Parameters
    ----------
    estimator : classifier
        Any scikit-learn classifier with ``predict_proba`` (for instance
        ``SVC(probability=True)`` or ``KNeighborsClassifier``). It is cloned at every fit. A
        classifier with an ``n_neighbors`` larger than the demonstrations so far uses them all
        (``n_neighbors`` is capped at the number of samples), so CBA can start from a few.
        A ``RandomForestClassifier``, ``ExtraTreesClassifier``, ``DecisionTreeClassifier``
        or ``ExtraTreeClassifier`` is also laid out in flat arrays after fitting, which give
        its probabilities exactly, without scikit-learn's per-call costs (tens of
        milliseconds for one state through a forest). Large batches through it go by blocks
        of rows in as many threads as the forest's ``n_jobs`` says (``None``: every CPU);
        the results do not depend on it.

    Attributes
    ----------
    estimator_ : classifier or None
        The fitted clone; ``None`` while only one class has been demonstrated, since many
        classifiers refuse a single class. With one class every state gets it with confidence 1.
    classes_ : ndarray of shape (n_classes,)
    n_boundaries_ : int
        One boundary per class.
    """

    def __init__(self, estimator: Any) -> None:
        self.estimator = estimator

    def fit(self, X: ArrayLike, y: ArrayLike) -> ProbabilisticClassifier:
        """Fit a clone of ``estimator`` on ``(X, y)``; returns ``self``."""
        if not hasattr(self.estimator, "predict_proba"):
            raise TypeError(
                f"estimator must have predict_proba, got {type(self.estimator).__name__}; "
                "for SVC pass SVC(probability=True)"
            )
        X, y = validate_data(self, X, y, dtype=np.float64)
        check_classification_targets(y)
        self.classes_, codes = np.unique(y, return_inverse=True)
        self.n_boundaries_ = len(self.classes_)
        if len(self.classes_) == 1:
            self.estimator_ = None
        else:
            est = clone(self.estimator)
            k = est.get_params().get("n_neighbors") if hasattr(est, "get_params") else None
            if isinstance(k, int) and k > len(codes):
                est.set_params(n_neighbors=len(codes))
            self.estimator_ = est.fit(X, codes)
        fitted = self.estimator_
        self._compiled = CompiledForest.build(fitted) if compilable(fitted) else None
        return self

    def _fast_forest(self) -> CompiledForest | None:
        """The compiled trees of a fitted tree or forest (``None`` for other estimators)."""
        compiled: CompiledForest | None = getattr(self, "_compiled", None)
        return compiled

    def predict_proba(self, X: ArrayLike) -> NDArray[np.float64]:
        """Class probabilities in the order of ``classes_``."""
        check_is_fitted(self)
        Xv: NDArray[np.float64] = validate_data(self, X, reset=False, dtype=np.float64)
        if self.estimator_ is None:
            return np.ones((Xv.shape[0], 1))
        proba = np.zeros((Xv.shape[0], len(self.classes_)))
        compiled = self._fast_forest()
        if compiled is not None:
            n_threads = self._threads()
            proba[:, self.estimator_.classes_] = compiled.predict_proba(Xv, n_threads=n_threads)
        else:
            proba[:, self.estimator_.classes_] = self.estimator_.predict_proba(Xv)
        return proba

    def _threads(self) -> int:
        """Threads for a batch through the compiled trees: the forest's ``n_jobs`` rule."""
        return threads(getattr(self.estimator_, "n_jobs", None))

    def classify(self, X: ArrayLike) -> tuple[NDArray, NDArray[np.float64], NDArray[np.intp]]:
        """Label, confidence (its probability) and boundary (the class index) of each state."""
        check_is_fitted(self)
        compiled = self._fast_forest()
        if compiled is not None and self.estimator_ is not None:
            # By blocks, without the batch's probabilities (the arg-max of the same numbers).
            Xv: NDArray[np.float64] = validate_data(self, X, reset=False, dtype=np.float64)
            best, conf = compiled.classify(Xv, n_threads=self._threads())
            codes = np.asarray(self.estimator_.classes_, dtype=np.intp)[best]
            return self.classes_[codes], conf, codes
        proba = self.predict_proba(X)
        pred = np.argmax(proba, axis=1)
        return self.classes_[pred], proba[np.arange(len(pred)), pred], pred

    def classify_one(self, x: NDArray[np.float64]) -> tuple[int, float, int]:
        """(class index, confidence, boundary) of one validated state of shape (n_features,).

        The same as :meth:`classify` on ``x[None]``, with the class's index in ``classes_`` in
        place of the class; no checks: ``x`` must be a finite float64 array of shape
        (``n_features_in_``,).
        """
        if self.estimator_ is None:
            return 0, 1.0, 0
        compiled = self._fast_forest()
        if compiled is None:
            proba = self.predict_proba(x[None, :])[0]
        else:
            proba = np.zeros(len(self.classes_))
            proba[self.estimator_.classes_] = compiled.predict_proba_one(x)
        pred = int(np.argmax(proba))
        return pred, float(proba[pred]), pred

    def predict(self, X: ArrayLike) -> NDArray:
        """The most probable class of each state."""
        return self.classify(X)[0]


def policy_classifier(given: Any, seed: int | None) -> Any:
    """A fresh, unfitted policy classifier from ``given`` (``None``: a ``GMMClassifier``).

    A policy classifier (with ``classify``) is cloned; any other classifier is wrapped in a
    :class:`ProbabilisticClassifier`. One given without a seed of its own gets ``seed``, so the
    same policy seed gives the same policy whatever classifier stands in.
    """
    if given is None:
        return GMMClassifier(random_state=seed)
    if hasattr(given, "classify") and hasattr(given, "fit"):
        clf = clone(given)
    else:
        clf = ProbabilisticClassifier(clone(given))
    inner = clf.estimator if isinstance(clf, ProbabilisticClassifier) else clf
    params = inner.get_params(deep=False) if hasattr(inner, "get_params") else {}
    if "random_state" in params and params["random_state"] is None and seed is not None:
        inner.set_params(random_state=seed)
    return clf


def classify_labels(
    clf: Any, X: NDArray[np.float64]
) -> tuple[NDArray[np.intp], NDArray[np.float64], NDArray[np.intp]]:
    """(label, confidence, boundary) of a classifier fitted on integer labels; ``X`` validated."""
    if isinstance(clf, GMMClassifier):  # streamed, without the posterior
        return clf.classify_labels(X)
    lab, conf, bnd = clf.classify(X)
    return np.asarray(lab, dtype=np.intp), np.asarray(conf, dtype=np.float64), bnd


def classify_one(clf: Any, x: NDArray[np.float64]) -> tuple[int, float, int]:
    """(label, confidence, boundary) of one validated state ``x`` (shape (n_features,)) by a
    classifier fitted on integer labels: its own ``classify_one`` where it has one (the
    mixtures, a wrapped classifier), else :func:`classify_labels` of one row."""
    if isinstance(clf, GMMClassifier | ProbabilisticClassifier):
        code, confidence, boundary = clf.classify_one(x)
        return int(clf.classes_[code]), confidence, boundary
    lab, conf, bnd = classify_labels(clf, x[None, :])
    return int(lab[0]), float(conf[0]), int(bnd[0])


def classify_training_labels(
    clf: Any, X: NDArray[np.float64]
) -> tuple[NDArray[np.intp], NDArray[np.float64], NDArray[np.intp]]:
    """:func:`classify_labels` of the points ``clf`` was fitted on, out of bag where it can be.

    A fully grown forest classifies its own training points right, and with confidence near 1,
    so scoring it on them says nothing about where it errs. A forest fitted with
    ``oob_score=True`` is scored instead by the trees that did not see each point (its
    ``oob_decision_function_``); a point every tree saw keeps its in-bag score.
    """
    est: Any = getattr(clf, "estimator_", None)
    oob = getattr(est, "oob_decision_function_", None)
    if not isinstance(clf, ProbabilisticClassifier) or oob is None or len(oob) != len(X):
        return classify_labels(clf, X)
    proba = clf.predict_proba(X)
    oob = np.asarray(oob, dtype=np.float64)
    seen = np.isfinite(oob).all(axis=1) & (oob.sum(axis=1) > 0)
    proba[np.ix_(seen, est.classes_)] = oob[seen]
    proba[np.ix_(seen, np.setdiff1d(np.arange(proba.shape[1]), est.classes_))] = 0.0
    pred = np.argmax(proba, axis=1)
    labels = np.asarray(clf.classes_[pred], dtype=np.intp)
    return labels, proba[np.arange(len(pred)), pred], pred


def label_posterior(clf: Any, X: NDArray[np.float64]) -> NDArray[np.float64]:
    """The posterior over a classifier's labels (columns ``clf.classes_``); ``X`` validated."""
    if isinstance(clf, GMMClassifier):
        return clf.classify_codes(X)[0]
    if hasattr(clf, "predict_proba"):
        return np.asarray(clf.predict_proba(X), dtype=np.float64)
    raise AttributeError(
        f"predict_proba needs a classifier with predict_proba; {type(clf).__name__} has only "
        "classify"
    )


def boundary_labels(clf: Any) -> NDArray[np.intp]:
    """The label index of each decision boundary of a fitted policy classifier."""
    if isinstance(clf, GMMClassifier):
        return np.asarray(clf.classes_[clf.component_class_], dtype=np.intp)
    return np.asarray(clf.classes_, dtype=np.intp)
