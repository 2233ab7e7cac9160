"""The policies the baselines learn: one classifier family for every method.

The comparison is of gating and labelling, not of the model: behavioural cloning, DAgger,
HG-DAgger and ThriftyDAgger fit the same classifier (the project's
:class:`~choicelfd.GMMClassifier` by default, any scikit-learn classifier otherwise) that
Confident Execution's :class:`~choicelfd.ConfidencePolicy` fits, and act with its most probable
action.
"""

from __future__ import annotations

import inspect
from collections.abc import Hashable, Sequence
from numbers import Real
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from sklearn.base import BaseEstimator, ClassifierMixin, clone
from sklearn.utils.validation import check_is_fitted

from choicelfd.classifiers import GMMClassifier
from choicelfd.policy import ConfidencePolicy

__all__ = [
    "ActionClassifier",
    "BaggedEnsemble",
    "CodeClassifier",
    "SingleThresholdPolicy",
    "make_classifier",
]


def make_classifier(classifier: Any, seed: int | None) -> Any:
    """A fresh, unfitted copy of ``classifier`` (``None``: ``GMMClassifier()``), seeded.

    A classifier whose ``random_state`` is ``None`` gets ``seed``, as
    :class:`~choicelfd.ConfidencePolicy` seeds the classifier it is given.
    """
    if classifier is None:
        return GMMClassifier(4, random_state=seed)
    if not hasattr(classifier, "fit") or not hasattr(classifier, "predict_proba"):
        raise TypeError(
            "classifier must be a scikit-learn classifier with fit and predict_proba; got "
            f"{type(classifier).__name__}"
        )
    clf = clone(classifier)
    params = clf.get_params(deep=False)
    if "random_state" in params and params["random_state"] is None and seed is not None:
        clf.set_params(random_state=seed)
    return clf


class ActionClassifier:
    """A classifier fitted on demonstrated actions, acting with the most probable one.

    The actions are encoded as their index in ``actions`` (so enum members, strings or tuples
    all work with any classifier); ``predict`` returns the action values.

    Parameters
    ----------
    actions : sequence of hashable
        Every action of the task, in its order.
    classifier : estimator or None
        See :func:`make_classifier`.
    seed : int or None
    """

    def __init__(
        self, actions: Sequence[Hashable], classifier: Any = None, seed: int | None = None
    ):
        self.actions = list(actions)
        self.classifier = classifier
        self.seed = seed
        self._index = {a: i for i, a in enumerate(self.actions)}

    def fit(self, X: ArrayLike, y: Sequence[Hashable]) -> ActionClassifier:
        """Fit on states ``X`` and demonstrated actions ``y``."""
        X = np.asarray(X, dtype=np.float64)
        codes = np.array([self._index[a] for a in y], dtype=np.intp)
        if X.ndim != 2 or X.shape[0] != codes.size or codes.size == 0:
            raise ValueError(f"need states (n, d) and n >= 1 actions; got {X.shape}, {codes.size}")
        self.n_features_in_ = X.shape[1]
        present = np.unique(codes)
        if present.size == 1:  # one action demonstrated: nothing to classify
            self.estimator_ = None
            self.constant_ = int(present[0])
            return self
        self.estimator_ = make_classifier(self.classifier, self.seed).fit(X, codes)
        self.constant_ = -1
        return self

    def predict_proba(self, X: ArrayLike) -> NDArray[np.float64]:
        """Probability of each action (in ``actions`` order; absent actions 0)."""
        X = np.atleast_2d(np.asarray(X, dtype=np.float64))
        out = np.zeros((X.shape[0], len(self.actions)))
        if self.estimator_ is None:
            out[:, self.constant_] = 1.0
            return out
        est = self.estimator_
        if isinstance(est, GMMClassifier) and X.shape[1] == self.n_features_in_:
            # the states come from the task's own feature function: skip scikit-learn's
            # validation, as ConfidencePolicy does (measured: docs/performance.md)
            proba = est.classify_codes(np.ascontiguousarray(X))[0]
        else:
            proba = np.asarray(est.predict_proba(X), dtype=np.float64)
        out[:, np.asarray(est.classes_, dtype=np.intp)] = proba
        return out

    def predict(self, X: ArrayLike) -> NDArray[Any]:
        """The most probable action of each state."""
        codes = self.predict_proba(X).argmax(axis=1)
        out = np.empty(codes.size, dtype=object)
        out[:] = [self.actions[c] for c in codes]
        return out


class CodeClassifier(ClassifierMixin, BaseEstimator):
    """:class:`ActionClassifier` as a scikit-learn estimator, on integer action codes.

    Conformal wrappers (MAPIE's ``CrossConformalClassifier``) clone the estimator they are
    given, refit it on folds and read ``classes_``; this is the baselines' classifier behind
    that API, so a conformal gate sets are built on the same model every other method fits.

    Parameters
    ----------
    classifier : estimator or None, default None
        See :func:`make_classifier`.
    seed : int or None, default None

    Attributes
    ----------
    classes_ : ndarray of int
        The codes seen in ``fit``, sorted.
    model_ : ActionClassifier
    """

    def __init__(self, classifier: Any = None, seed: int | None = None) -> None:
        self.classifier = classifier
        self.seed = seed

    def fit(self, X: ArrayLike, y: ArrayLike) -> CodeClassifier:
        """Fit on states ``X`` and integer codes ``y``."""
        X = np.asarray(X, dtype=np.float64)
        codes = np.asarray(y).astype(np.intp, casting="same_kind")
        self.classes_ = np.unique(codes)
        self.model_ = ActionClassifier(self.classes_.tolist(), self.classifier, seed=self.seed)
        self.model_.fit(X, codes.tolist())
        self.n_features_in_ = X.shape[1]
        return self

    def predict_proba(self, X: ArrayLike) -> NDArray[np.float64]:
        """Probability of each code in ``classes_``."""
        check_is_fitted(self)
        return self.model_.predict_proba(X)

    def predict(self, X: ArrayLike) -> NDArray[np.intp]:
        """The most probable code of each state."""
        return self.classes_[self.predict_proba(X).argmax(axis=1)]


class BaggedEnsemble:
    """Classifiers fitted on bootstrap resamples; acts with the mean of their probabilities.

    ThriftyDAgger's policy is an ensemble of networks trained on resamples of the data "with
    replacement", acting with their mean and measuring novelty as the variance of their outputs
    (``Ensemble.act`` and ``Ensemble.variance`` in the authors' ``core.py``). Here the outputs
    are the members' action probabilities.
    """

    def __init__(
        self,
        actions: Sequence[Hashable],
        classifier: Any = None,
        n_members: int = 5,
        seed: int = 0,
    ):
        if isinstance(n_members, bool) or not isinstance(n_members, int) or n_members < 2:
            raise ValueError(f"n_members must be an int >= 2; got {n_members!r}")
        self.actions = list(actions)
        self.classifier = classifier
        self.n_members = n_members
        self.seed = seed

    def fit(self, X: ArrayLike, y: Sequence[Hashable]) -> BaggedEnsemble:
        """Fit each member on a bootstrap resample of ``(X, y)``."""
        X = np.asarray(X, dtype=np.float64)
        y = list(y)
        rng = np.random.default_rng(np.random.SeedSequence([self.seed, len(y)]))
        self.members_ = []
        for m in range(self.n_members):
            idx = rng.integers(0, len(y), size=len(y))
            member = ActionClassifier(self.actions, self.classifier, seed=self.seed + m)
            self.members_.append(member.fit(X[idx], [y[i] for i in idx]))
        return self

    def member_proba(self, X: ArrayLike) -> NDArray[np.float64]:
        """Each member's probabilities, shape (n_members, n_samples, n_actions)."""
        return np.stack([m.predict_proba(X) for m in self.members_])

    def predict_proba(self, X: ArrayLike) -> NDArray[np.float64]:
        """The members' mean probability of each action."""
        return self.member_proba(X).mean(axis=0)

    def predict(self, X: ArrayLike) -> NDArray[Any]:
        """The action of highest mean probability."""
        codes = self.predict_proba(X).argmax(axis=1)
        out = np.empty(codes.size, dtype=object)
        out[:] = [self.actions[c] for c in codes]
        return out

    def disagreement(self, X: ArrayLike) -> NDArray[np.float64]:
        """Novelty: the variance across members of each action's probability, averaged."""
        return self.member_proba(X).var(axis=0).mean(axis=1)


def _single_threshold_signature() -> inspect.Signature:
    base = inspect.signature(ConfidencePolicy.__init__)
    params = [p.replace(kind=inspect.Parameter.KEYWORD_ONLY) for p in base.parameters.values()]
    self_param, rest = params[0], params[1:]
    self_param = self_param.replace(kind=inspect.Parameter.POSITIONAL_OR_KEYWORD)
    threshold = inspect.Parameter(
        "threshold", inspect.Parameter.KEYWORD_ONLY, default=0.9, annotation=float
    )
    return base.replace(parameters=[self_param, threshold, *rest])


class SingleThresholdPolicy(ConfidencePolicy):
    """Confident Execution with one fixed confidence threshold for every decision boundary.

    The earlier Confidence-Based Autonomy (Chernova & Veloso, AAMAS 2007, "Confidence-based
    policy learning from demonstration using Gaussian mixture models"; and the single-threshold
    baseline of their HRI 2008 "Multi-thresholded approach to demonstration selection") let the
    robot act alone when its confidence exceeded one fixed value; the paper's policy sets one
    threshold per decision boundary from the data. Everything else (option classes, the
    distance test, commitments) is :class:`~choicelfd.ConfidencePolicy`'s, whose parameters this
    class takes too (by keyword).

    Parameters
    ----------
    threshold : float in [0, 1), default 0.9
        The confidence above which the robot acts alone, at every boundary.
    **params
        Any :class:`~choicelfd.ConfidencePolicy` parameter.
    """

    def __init__(self, *, threshold: float = 0.9, **params: Any) -> None:
        super().__init__(**params)
        self.threshold = threshold

    def fit(
        self, X: ArrayLike, y: ArrayLike | Sequence[Hashable], **fit_params: Any
    ) -> SingleThresholdPolicy:
        """Fit as :class:`~choicelfd.ConfidencePolicy` does, then set every threshold to one."""
        t = self.threshold
        if isinstance(t, bool) or not isinstance(t, Real) or not 0.0 <= float(t) < 1.0:
            raise ValueError(f"threshold must be a number in [0, 1); got {t!r}")
        super().fit(X, y, **fit_params)
        self.thresholds_ = np.full_like(self.thresholds_, float(t))
        self.is_complete_ = bool(self.is_complete_ and float(t) == 0.0)
        return self


# scikit-learn reads an estimator's parameters from its __init__ signature (get_params, clone):
# show it ConfidencePolicy's, plus the threshold, so a clone keeps every setting.
SingleThresholdPolicy.__init__.__signature__ = _single_threshold_signature()  # type: ignore[attr-defined]
