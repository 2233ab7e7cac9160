"""Training points classified by classifiers that did not fit them.

A policy's thresholds are honest only if the confidences they are set from are ones the policy
would have in a state it has not seen (:class:`~choicelfd.thresholds.RiskThresholds`). Two ways,
each giving every training point a label, a confidence and a decision boundary of the classifier
fitted on all the points:

- a bagged forest (``bootstrap=True``, the default of ``RandomForestClassifier``) is scored out
  of bag: each point by the trees whose bootstrap sample left it out;
- any other classifier is cross-fitted: the points are split into folds of whole trials (single
  demonstrations when there is one trial or none), and each fold is classified by a clone
  fitted on the others. The folds are fixed by each trial's order of first appearance, so a
  retrain after one more demonstration keeps them (and the mixtures of the labels it did not
  touch come from the fit cache).
"""

from __future__ import annotations

import warnings
from typing import Any

import numpy as np
from numpy.typing import NDArray

from choicelfd.accel.cache import FitCache
from choicelfd.classifiers.adapter import (
    ProbabilisticClassifier,
    classify_labels,
    policy_classifier,
)
from choicelfd.classifiers.gmm import GMMClassifier

__all__ = ["held_out_labels", "trial_folds"]


def trial_folds(n: int, groups: NDArray[Any] | None, folds: int) -> NDArray[np.intp]:
    """Each of ``n`` points' fold: its trial's order of first appearance modulo the folds.

    With fewer than two trials the points themselves are dealt round the folds, in order.
    """
    if groups is not None:
        _, first, inverse = np.unique(groups, return_index=True, return_inverse=True)
        if first.size >= 2:
            rank = np.empty(first.size, dtype=np.intp)
            rank[np.argsort(first, kind="stable")] = np.arange(first.size)
            return rank[inverse.reshape(-1)] % min(folds, first.size)
    return np.arange(n, dtype=np.intp) % max(1, min(folds, n))


def _bagged(est: Any) -> bool:
    return (
        hasattr(est, "estimators_samples_")
        and hasattr(est, "estimators_")
        and bool(getattr(est, "bootstrap", False))
        and getattr(est, "max_samples", None) is None
    )


def _out_of_bag(est: Any, X: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
    """Each point's class probabilities by the trees that did not draw it, and whether any."""
    n = X.shape[0]
    proba = np.zeros((n, len(est.classes_)))
    votes = np.zeros(n, dtype=np.intp)
    for tree, drawn in zip(est.estimators_, est.estimators_samples_, strict=True):
        unseen = np.ones(n, dtype=bool)
        unseen[drawn] = False
        if unseen.any():
            p = tree.predict_proba(X[unseen])
            cols = (
                np.searchsorted(est.classes_, tree.classes_)
                if p.shape[1] < proba.shape[1]
                else None
            )
            if cols is None:
                proba[unseen] += p
            else:
                proba[np.ix_(np.flatnonzero(unseen), cols)] += p
            votes[unseen] += 1
    seen = votes > 0
    proba[seen] /= votes[seen, None]
    return proba, seen


def _boundaries_of(
    fitted: Any, X: NDArray[np.float64], labels: NDArray[np.intp]
) -> NDArray[np.intp]:
    """The full classifier's decision boundary for each point given its held-out label."""
    if isinstance(fitted, GMMClassifier):
        # the component of that label with the largest weighted density at the point
        log_dens = fitted._log_component_density(X)
        cls = np.searchsorted(fitted.classes_, labels)
        own = fitted.component_class_[None, :] == cls[:, None]
        return np.argmax(np.where(own, log_dens, -np.inf), axis=1).astype(np.intp)
    return np.searchsorted(np.asarray(fitted.classes_), labels).astype(np.intp)


def held_out_labels(
    given: Any,
    fitted: Any,
    X: NDArray[np.float64],
    train: NDArray[np.intp],
    *,
    groups: NDArray[Any] | None,
    folds: int,
    seed: int | None,
    cache: FitCache | None,
    label_names: list[str] | None = None,
) -> tuple[NDArray[np.intp], NDArray[np.float64], NDArray[np.intp]]:
    """(label, confidence, boundary) of each training point, scored out of sample.

    Parameters
    ----------
    given : estimator or None
        The policy's classifier parameter (``None``: the mixtures), cloned for each fold.
    fitted : policy classifier
        The classifier fitted on all of ``X, train``: boundaries are its.
    X, train : ndarray
        The training points and their label indices.
    groups : ndarray or None
        Each point's trial.
    folds : int
        Folds of the cross-fit.
    seed : int or None
        The policy's seed (each fold's clone gets it, as the full fit does).
    cache : FitCache, optional
        Mixtures of earlier fits, for the folds' mixtures.
    label_names : list of str, optional
        Each label's name, for the mixtures' messages.

    Returns
    -------
    labels, confidence, boundary : ndarray of shape (n_samples,)
        Labels and boundaries are the full classifier's (indices into ``labels_`` and its
        decision boundaries).
    """
    n = X.shape[0]
    labels = np.empty(n, dtype=np.intp)
    confidence = np.empty(n)
    est = getattr(fitted, "estimator_", None)
    if isinstance(fitted, ProbabilisticClassifier) and est is not None and _bagged(est):
        proba, seen = _out_of_bag(est, X)
        full = np.zeros((n, len(fitted.classes_)))
        full[:, est.classes_] = proba
        pred = np.argmax(full, axis=1)
        labels[:] = np.asarray(fitted.classes_)[pred]
        confidence[:] = full[np.arange(n), pred]
        if not seen.all():  # drawn by every tree: in-bag (rare beyond a few points)
            lab, conf, _ = classify_labels(fitted, X[~seen])
            labels[~seen], confidence[~seen] = lab, conf
        return labels, confidence, _boundaries_of(fitted, X, labels)
    fold = trial_folds(n, groups, folds)
    k = int(fold.max()) + 1 if n else 0
    if k < 2:
        lab, conf, bnd = classify_labels(fitted, X)
        return lab, conf, bnd
    for f in range(k):
        test = fold == f
        clf = policy_classifier(given, seed)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            if isinstance(clf, GMMClassifier):
                clf.fit(
                    X[~test],
                    train[~test],
                    fit_cache=cache,
                    label_names=label_names,
                    check_input=False,
                )
            else:
                clf.fit(X[~test], train[~test])
        lab, conf, _ = classify_labels(clf, X[test])
        labels[test], confidence[test] = lab, conf
    return labels, confidence, _boundaries_of(fitted, X, labels)
