"""What every option finder shares: the passes that relabel option points and refit, and the
classifier fit each pass scores (paper, section V, Algorithm 1, lines 7-9).
"""

from __future__ import annotations

from collections.abc import Callable, Hashable, Sequence
from dataclasses import dataclass
from numbers import Integral, Real
from typing import Any, ClassVar

import numpy as np
from numpy.typing import NDArray
from sklearn.base import BaseEstimator

from choicelfd._params import Number, ParamNamesOnce
from choicelfd.accel.cache import FitCache
from choicelfd.classifiers.adapter import (
    classify_training_labels,
    policy_classifier,
)
from choicelfd.classifiers.gmm import GMMClassifier
from choicelfd.classifiers.held_out import held_out_labels
from choicelfd.confidence import compatibility_matrix
from choicelfd.options.classes import label_name
from choicelfd.thresholds import PaperThresholds, ThresholdRule

__all__ = ["EvidenceFinder", "FitData", "LabelFit", "OptionFinder", "fit_labels", "relabel"]

Groups = list[tuple[NDArray[np.intp], frozenset[int]]]
Codes = NDArray[np.intp]
Points = NDArray[np.float64]


@dataclass(frozen=True, eq=False)
class LabelFit:
    """A classifier fitted on training labels and scored on its own training points.

    Attributes
    ----------
    classifier : estimator
    confidence, boundary : ndarray
        Each training point's confidence and decision boundary.
    misclassified : ndarray of bool
        The predicted label contradicts the point's own (the compatibility rule).
    thresholds : ndarray
        One confidence threshold per decision boundary.
    """

    classifier: Any
    confidence: NDArray[np.float64]
    boundary: NDArray[np.intp]
    misclassified: NDArray[np.bool_]
    thresholds: NDArray[np.float64]

    @property
    def low_confidence(self) -> NDArray[np.bool_]:
        """Algorithm 1's set M: points at or below their boundary's threshold."""
        return self.confidence <= self.thresholds[self.boundary]


OnePass = Callable[[NDArray[np.bool_], "LabelFit"], Groups]


@dataclass(frozen=True)
class FitData:
    """What one fit gives an option finder's passes: the demonstrations, each one's action code,
    the linking radius, the fit cache, the seed of any randomised test and each one's trial."""

    X: Points
    codes: Codes
    radius: float
    cache: FitCache | None
    seed: int | None
    trials: NDArray[Any] | None
    corrects: Codes | None = None


def relabel(
    codes: Codes, groups: Groups, actions: Sequence[Hashable]
) -> tuple[Codes, list[frozenset[Hashable]]]:
    """Label indices with option classes (Algorithm 1, line 8), unused labels dropped.

    Returns each point's index into the labels, and the labels: the actions (sets of one)
    that keep points, then the option classes.
    """
    n_actions = len(actions)
    train = codes.copy()
    option_sets: list[frozenset[int]] = []
    for idx, acts in groups:
        if acts not in option_sets:
            option_sets.append(acts)
        train[idx] = n_actions + option_sets.index(acts)
    all_labels = [frozenset([a]) for a in actions] + [
        frozenset(actions[c] for c in sorted(s)) for s in option_sets
    ]
    used = np.unique(train)
    remap = np.full(len(all_labels), -1, dtype=np.intp)
    remap[used] = np.arange(used.size)
    return remap[train], [all_labels[i] for i in used]


class OptionFinder(ParamNamesOnce, BaseEstimator):
    """Finds option classes at every fit; subclasses say which points form them.

    Each pass relabels the option points and refits the classifier; up to ``passes`` passes,
    stopping early at a fixed point. The linking radius is ``scale`` times the data's mean
    nearest-neighbour distance.
    """

    _parameter_constraints: ClassVar[dict[str, list[Any]]] = {
        "scale": [Number(Real, 0, None, closed="neither")],
        "passes": [Number(Integral, 1, None, closed="left")],
        "min_size": [Number(Integral, 0, None, closed="left")],
    }

    scale: float
    passes: int
    min_size: int

    def find(
        self,
        X: NDArray[np.float64],
        codes: NDArray[np.intp],
        actions: Sequence[Hashable],
        base: LabelFit,
        refit: Callable[[NDArray[np.intp], list[frozenset[Hashable]]], LabelFit],
        *,
        spacing: float,
        cache: FitCache | None = None,
        seed: int | None = 0,
        trials: NDArray[Any] | None = None,
        corrects: NDArray[np.intp] | None = None,
    ) -> tuple[LabelFit, NDArray[np.intp], list[frozenset[Hashable]]]:
        """Run the passes from the option-free fit ``base``.

        Parameters
        ----------
        X : ndarray of shape (n_samples, n_features)
        codes : ndarray of int
            Each point's action, as an index into ``actions``.
        actions : sequence
        base : LabelFit
            The classifier fitted on the actions alone.
        refit : callable
            ``refit(train, labels)`` fits the classifier on label indices ``train``.
        spacing : float
            The data's mean nearest-neighbour distance.
        cache : FitCache, optional
            Carries what one retrain can reuse from the previous one.
        seed : int or None, default=0
            Seed of any randomised test the finder runs (the policy passes its own).
        trials : ndarray of shape (n_samples,), optional
            Each point's trial (the policy's ``groups``), for tests that compare trials.
        corrects : ndarray of int, shape (n_samples,), optional
            For each point the code of the action it corrected (the robot's own, which the
            teacher rejected there), -1 where it corrected nothing.

        Returns
        -------
        fit, train, labels
            The final fit, each point's label index and the labels.
        """
        one_pass = self._one_pass(
            FitData(X, codes, self.scale * spacing, cache, seed, trials, corrects)
        )
        n_actions = len(actions)
        fit, train = base, codes
        labels: list[frozenset[Hashable]] = [frozenset([a]) for a in actions]
        previous: list[tuple[tuple[int, ...], frozenset[int]]] | None = None
        for _ in range(self.passes):
            groups = one_pass(train >= n_actions, fit)
            key = sorted((tuple(g.tolist()), a) for g, a in groups)
            if key == previous or (not groups and previous is None):
                break
            previous = key
            train, labels = relabel(codes, groups, actions)
            fit = refit(train, labels)
        return fit, train, labels

    def refutes(self) -> bool:
        """Whether a correction refutes, at its place, the action it rejected: a policy with
        this finder never offers that action there (the paper's Algorithm 1 does not)."""
        return False

    def neighbours(self) -> int:
        """How many nearest demonstrations of each demonstration the finder reads (itself
        included): the policy keeps a nearest-neighbour table of that size in the fit cache
        (:func:`~choicelfd.accel.table.nearest_neighbours`)."""
        return 1

    def prepare(
        self, X: Points, codes: Codes, *, seed: int | None = 0, cache: FitCache | None = None
    ) -> None:
        """Start, before the policy fits its option-free classifier, work that :meth:`find`
        will read and that depends on the demonstrations alone (``find`` gets the same ``X``,
        ``codes``, ``seed`` and ``cache``). The default starts nothing; whatever is started
        gives ``find`` the same result it would compute itself."""

    def _one_pass(self, fit_data: FitData) -> OnePass:
        """``one_pass(earlier, fit)``: the option groups of one pass, given the points of earlier
        passes' option classes and the current fit."""
        raise NotImplementedError


def fit_labels(
    classifier: Any,
    X: NDArray[np.float64],
    train: NDArray[np.intp],
    labels: list[frozenset[Hashable]],
    *,
    seed: int | None,
    cache: FitCache,
    name: Callable[[frozenset[Hashable]], str] | None = None,
    rule: ThresholdRule | None = None,
    codes: NDArray[np.intp] | None = None,
    actions: Sequence[Hashable] | None = None,
    groups: NDArray[Any] | None = None,
) -> LabelFit:
    """Fit a policy classifier on label indices ``train`` and score it on its training points.

    ``classifier`` is the policy's ``classifier`` parameter (``None``: the Gaussian mixtures).
    ``name`` writes a label as the user's actions, for the mixtures' messages. ``rule`` sets the
    thresholds (default :class:`~choicelfd.thresholds.PaperThresholds`, the paper's
    per-boundary ones under the compatibility rule); a rule that reads held-out scores gets each
    point classified by classifiers that did not fit it
    (:func:`~choicelfd.classifiers.held_out.held_out_labels`, folds of ``groups``). ``codes``
    and ``actions`` are each point's demonstrated action and the actions (needed by a rule that
    judges a point by its demonstrated action; by default the points' own labels).
    """
    rule = PaperThresholds() if rule is None else rule
    clf = policy_classifier(classifier, seed)
    namer = name if name is not None else (lambda s: label_name(s, list(s)))
    names = [namer(s) for s in labels]
    if isinstance(clf, GMMClassifier):
        # labels whose points did not change are reused
        clf.fit(X, train, fit_cache=cache, label_names=names, check_input=False)
    else:
        clf.fit(X, train)
    if rule.held_out:
        folds = int(getattr(rule, "folds", 5))
        pred, conf, bnd = held_out_labels(
            classifier,
            clf,
            X,
            train,
            groups=groups,
            folds=folds,
            seed=seed,
            cache=cache,
            label_names=names,
        )
    else:
        pred, conf, bnd = classify_training_labels(clf, X)
    compatible = compatibility_matrix(labels)
    if codes is None or actions is None:
        # judged by the points' own labels: a label holds those compatible with it
        codes, contains = train, compatible
    else:
        code_of = {a: i for i, a in enumerate(actions)}
        contains = np.zeros((len(labels), len(actions)), dtype=bool)
        for k, members in enumerate(labels):
            contains[k, [code_of[a] for a in members]] = True
    wrong = rule.errors(compatible, contains, train, codes, pred)
    thresholds = rule.thresholds(conf, bnd, wrong, int(clf.n_boundaries_))
    return LabelFit(clf, conf, bnd, wrong, thresholds)


class EvidenceFinder(OptionFinder):
    """An option finder that tests each point's ``k`` nearest demonstrations at level ``alpha``
    and may read the teacher's corrections (``corrections``: as evidence against a pair of
    actions; ``refute``: a correction refutes the action it rejected at its place)."""

    _parameter_constraints: ClassVar[dict[str, list[Any]]] = {
        **OptionFinder._parameter_constraints,
        "k": [Number(Integral, 3, None, closed="left")],
        "alpha": [Number(Real, 0, 1, closed="neither")],
        "corrections": ["boolean"],
        "refute": ["boolean"],
    }

    k: int
    alpha: float
    corrections: bool
    refute: bool

    def refutes(self) -> bool:
        return bool(self.refute)
