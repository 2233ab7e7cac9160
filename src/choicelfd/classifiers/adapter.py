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

__all__ = ["ProbabilisticClassifier"]


class ProbabilisticClassifier(ClassifierMixin, BaseEstimator):
    """Wrap a scikit-learn classifier with ``predict_proba`` as a policy classifier.

    Parameters
    ----------
    estimator : classifier
        Any scikit-learn classifier with ``predict_proba`` (for instance
        ``SVC(probability=True)`` or ``KNeighborsClassifier``). It is cloned at every fit.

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
            self.estimator_ = clone(self.estimator).fit(X, codes)
        return self

    def predict_proba(self, X: ArrayLike) -> NDArray[np.float64]:
        """Class probabilities in the order of ``classes_``."""
        check_is_fitted(self)
        Xv: NDArray[np.float64] = validate_data(self, X, reset=False, dtype=np.float64)
        if self.estimator_ is None:
            return np.ones((Xv.shape[0], 1))
        proba = np.zeros((Xv.shape[0], len(self.classes_)))
        proba[:, self.estimator_.classes_] = self.estimator_.predict_proba(Xv)
        return proba

    def classify(self, X: ArrayLike) -> tuple[NDArray, NDArray[np.float64], NDArray[np.intp]]:
        """Label, confidence (its probability) and boundary (the class index) of each state."""
        proba = self.predict_proba(X)
        pred = np.argmax(proba, axis=1)
        return self.classes_[pred], proba[np.arange(len(pred)), pred], pred

    def predict(self, X: ArrayLike) -> NDArray:
        """The most probable class of each state."""
        return self.classify(X)[0]
