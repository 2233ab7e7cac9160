"""The robot's policy: a confidence-based classifier that may learn option classes.

:class:`ConfidencePolicy` is what the robot consults at every step. It is fitted on the
demonstrations so far (``fit``) and answers ``decide(state)`` with the action, how confident it
is, whether that is confident enough to act alone, and which actions it may choose among. It is
composed of parts, each passed in: the option finder (:mod:`choicelfd.options`), the choice rule
inside an option and the rule for novel states (:mod:`choicelfd.choice`), the commitment rule
(:mod:`choicelfd.commitment`), the classifier and the novelty test.

Paper, sections IV-A (classifier, thresholds) and V (option classes); ALGORITHM.md, sections 1-4.
"""

from __future__ import annotations

import logging
from collections.abc import Hashable, Sequence
from numbers import Real
from typing import Any, ClassVar

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial import cKDTree
from sklearn.base import BaseEstimator, ClassifierMixin
from sklearn.exceptions import NotFittedError
from sklearn.utils._param_validation import HasMethods
from sklearn.utils.validation import _check_feature_names, check_is_fitted

from choicelfd._params import (
    Default,
    Number,
    action_kind,
    check_actions,
    check_float_matrix,
    check_state,
    order_actions,
    part,
    seed_of,
)
from choicelfd.choice import (
    ChoiceRule,
    NearestDemonstrations,
    Neighbourhood,
    NeighbourShares,
    NovelStateRule,
)
from choicelfd.classifiers._cache import FitCache
from choicelfd.classifiers._fast import fast_enabled
from choicelfd.classifiers.adapter import classify_labels, policy_classifier
from choicelfd.classifiers.gmm import GMMClassifier
from choicelfd.commitment import CommitmentRule, Episode, NoReverse
from choicelfd.confidence import NoveltyTest, boundary_thresholds, compatibility_matrix
from choicelfd.decision import Classification, Decision
from choicelfd.options import InseparableOptions, LabelFit, OptionClass, OptionFinder, option_name

__all__ = ["Classification", "ConfidencePolicy", "Decision"]

logger = logging.getLogger(__name__)

# decide() finds the nearest demonstration by a scan up to this many points and asks the
# KD-tree beyond (the scan wins while one cKDTree.query is mostly call overhead; docs/results.md).
_BRUTE_FORCE_NEAREST = 8192

# The default parts: each policy gets fresh ones (see Default).
_OPTIONS: Any = Default(InseparableOptions)
_CHOICE: Any = Default(NeighbourShares)
_NOVEL: Any = Default(NearestDemonstrations)
_COMMITMENT: Any = Default(NoReverse)


class ConfidencePolicy(ClassifierMixin, BaseEstimator):
    """Confidence-based policy that learns equivalent action choices as option classes.

    Parameters
    ----------
    options : OptionFinder or None, default=InseparableOptions()
        How option classes are found at every fit: :class:`~choicelfd.options.Algorithm1Options`
        (the paper's Algorithm 1) or :class:`~choicelfd.options.InseparableOptions` (the
        library's method). ``None`` gives the plain Confident Execution policy (CE).
    choice : ChoiceRule, default=NeighbourShares()
        How the action is chosen among an option class's actions (:mod:`choicelfd.choice`).
    novel : NovelStateRule, default=NearestDemonstrations()
        What the robot does in a novel state, far from every demonstration.
    commitment : CommitmentRule or None, default=NoReverse()
        How an option class honours the action the trial is committed to, and which actions bind
        (:mod:`choicelfd.commitment`). ``None`` draws anew at every step.
    classifier : estimator or None, default=None
        The policy classifier, cloned at every fit. ``None`` uses :class:`~choicelfd.GMMClassifier`;
        any scikit-learn classifier with ``predict_proba`` may stand in (its decision boundary is
        the predicted class).
    distance_multiplier : float or None, default=1.0
        A state farther than this many mean nearest-neighbour distances from every
        demonstration is *novel* and asks for help (ALGORITHM.md, section 3). ``None`` switches
        the distance test off.
    random_state : int, Generator or None, default=None
        Seeds the classifier's initialisations and the choice among an option's actions.

    Attributes
    ----------
    classes_ : ndarray of shape (n_actions,)
        The demonstrated actions, sorted when they are comparable: an integer array for
        integer actions (``predict`` then returns integers), else of object.
    labels_ : list of frozenset
        The labels of the acting classifier: actions (sets of one) and option classes.
    label_names_ : list of str
    option_classes_ : list of OptionClass
    novelty_ : NoveltyTest or None
    n_features_in_ : int
    feature_names_in_ : ndarray of str, shape (n_features_in_,)
        The column names, when fitted on a DataFrame whose columns are all strings.
    classifier_ : estimator
        The classifier that acts, fitted on the labels with option classes.
    base_classifier_ : estimator
        The classifier fitted on the demonstrated labels alone.
    thresholds_ : ndarray of shape (n_boundaries,)
        Confidence threshold of each decision boundary of ``classifier_``.
    boundary_label_ : ndarray of shape (n_boundaries,)
        Index into ``labels_`` of each boundary.
    train_labels_ : ndarray of shape (n_samples,)
        Index into ``labels_`` of each training point in the acting fit.
    misclassified_ : ndarray of bool, shape (n_samples,)
        Training points the acting classifier misclassifies (compatibility rule).
    is_complete_ : bool
        Every threshold is 0: no training point is misclassified (paper, section IV-C).
    spacing_ : float
        The mean nearest-neighbour distance of the demonstrations.
    neighbourhood_ : Neighbourhood
        The demonstrations as the neighbour rules see them.

    Examples
    --------
    >>> import numpy as np
    >>> from choicelfd import ConfidencePolicy
    >>> rng = np.random.default_rng(0)
    >>> X = rng.uniform(0, 10, size=(400, 2))
    >>> y = np.where(X[:, 0] < 4, "F", rng.choice(["L", "R"], size=400))  # L or R at random
    >>> policy = ConfidencePolicy(random_state=0).fit(X, y)
    >>> [o.name for o in policy.option_classes_]
    ['O-LR']
    >>> policy.decide([1.0, 5.0]).action
    'F'
    >>> policy.set_params(options__k=8).get_params()["options__k"]
    8
    """

    _parameter_constraints: ClassVar[dict[str, list[Any]]] = {
        "options": [OptionFinder, None],
        "choice": [ChoiceRule],
        "novel": [NovelStateRule],
        "commitment": [CommitmentRule, None],
        "classifier": [HasMethods(["fit", "predict_proba"]), HasMethods(["fit", "classify"]), None],
        "distance_multiplier": [Number(Real, 0, None, closed="neither"), None],
        "random_state": ["random_state"],
    }

    def __init__(
        self,
        options: OptionFinder | None = _OPTIONS,
        choice: ChoiceRule = _CHOICE,
        novel: NovelStateRule = _NOVEL,
        commitment: CommitmentRule | None = _COMMITMENT,
        classifier: Any = None,
        distance_multiplier: float | None = 1.0,
        random_state: int | np.random.Generator | None = None,
    ) -> None:
        self.options = part(options)
        self.choice = part(choice)
        self.novel = part(novel)
        self.commitment = part(commitment)
        self.classifier = classifier
        self.distance_multiplier = distance_multiplier
        self.random_state = random_state

    # -- validation ----------------------------------------------------------------------------

    def _validate_params(self) -> None:
        """Check the policy's parameters and every part's (a clear error naming the value)."""
        super()._validate_params()
        for each in (self.options, self.choice, self.novel, self.commitment):
            if each is not None:
                each._validate_params()

    # -- fitting -------------------------------------------------------------------------------

    def _fit_labels(
        self,
        X: NDArray[np.float64],
        train: NDArray[np.intp],
        labels: list[frozenset[Hashable]],
        seed: int | None,
        cache: FitCache,
    ) -> LabelFit:
        """Fit the classifier on label indices ``train`` and score it on its training points."""
        clf = policy_classifier(self.classifier, seed)
        if isinstance(clf, GMMClassifier):
            clf.fit(X, train, fit_cache=cache)  # labels whose points did not change are reused
        else:
            clf.fit(X, train)
        pred, conf, bnd = classify_labels(clf, X)
        wrong = ~compatibility_matrix(labels)[train, pred]
        thresholds = boundary_thresholds(conf, bnd, wrong, int(clf.n_boundaries_))
        return LabelFit(clf, conf, bnd, wrong, thresholds)

    def fit(
        self,
        X: ArrayLike,
        y: ArrayLike | Sequence[Hashable],
        *,
        fit_cache: FitCache | None = None,
    ) -> ConfidencePolicy:
        """Learn the policy from demonstrations.

        Parameters
        ----------
        X : array-like of shape (n_samples, n_features)
            The states at which the teacher demonstrated.
        y : sequence of hashable, length n_samples
            The demonstrated actions (any hashable: strings, enum members, integers). NaN and
            ``None`` are refused, and so are actions that would merge though they differ in
            type (``True``, ``1`` and ``1.0`` are equal to Python).
        fit_cache : FitCache, optional
            What an earlier fit on most of the same demonstrations left to reuse (a learner
            passes one to every retrain); the result is the same with or without it.

        Returns
        -------
        self : ConfidencePolicy
        """
        self._validate_params()
        _check_feature_names(self, X, reset=True)
        X = check_float_matrix(X, "X")
        y_list: list[Any] = y.tolist() if isinstance(y, np.ndarray) else list(y)  # type: ignore[arg-type]
        if len(y_list) != X.shape[0]:
            raise ValueError(
                f"y has {len(y_list)} actions but X has {X.shape[0]} states; they must match"
            )
        check_actions(y_list, "y")
        actions = order_actions(y_list)
        code_of = {a: i for i, a in enumerate(actions)}
        y_codes = np.fromiter((code_of[a] for a in y_list), dtype=np.intp, count=len(y_list))
        seed = seed_of(self.random_state)
        cache = FitCache() if fit_cache is None else fit_cache

        self.n_features_in_ = X.shape[1]
        self.classes_ = _action_array(actions)
        dm = self.distance_multiplier
        self.novelty_ = None if dm is None else NoveltyTest(X, dm)
        spacing = NoveltyTest(X, 1.0) if self.novelty_ is None else self.novelty_
        self.spacing_ = float(spacing.mean_distance)
        known = getattr(self.novelty_, "_tree", None)
        tree: cKDTree = known if known is not None else cKDTree(X)
        self.neighbourhood_ = Neighbourhood(
            tree, y_codes, list(actions), self.spacing_, dict(code_of)
        )

        labels: list[frozenset[Hashable]] = [frozenset([a]) for a in actions]
        base = self._fit_labels(X, y_codes, labels, seed, cache)
        self.base_classifier_ = base.classifier
        fit, train = base, y_codes
        if self.options is not None and len(actions) > 1:
            fit, train, labels = self.options.find(
                X,
                y_codes,
                actions,
                base,
                lambda t, lab: self._fit_labels(X, t, lab, seed, cache),
                spacing=self.spacing_,
                cache=cache,
            )

        # Every action keeps a label of its own, even one whose points all went into option
        # classes: a state outside the data's support may fall back to it (ClassifierAction).
        labels = labels + [frozenset([a]) for a in actions if frozenset([a]) not in labels]
        self._singleton = {next(iter(s)): k for k, s in enumerate(labels) if len(s) == 1}
        self.labels_ = labels
        self.label_names_ = [
            str(getattr(next(iter(s)), "name", next(iter(s))))
            if len(s) == 1
            else option_name(s, actions)
            for s in labels
        ]
        self.classifier_ = clf = fit.classifier
        self.thresholds_ = fit.thresholds
        self.train_labels_ = train
        self.misclassified_ = fit.misclassified
        if isinstance(clf, GMMClassifier):
            self.boundary_label_ = clf.classes_[clf.component_class_].astype(np.intp)
        else:
            self.boundary_label_ = np.asarray(clf.classes_, dtype=np.intp)
        self.is_complete_ = bool(np.all(self.thresholds_ == 0))
        option_labels = [k for k, s in enumerate(labels) if len(s) > 1]
        self.option_classes_ = [
            OptionClass.from_points(np.flatnonzero(train == k), y_list, actions)
            for k in option_labels
        ]
        self._option_of_label = dict(zip(option_labels, self.option_classes_, strict=True))
        # The action predict() gives for each label: an option class's most demonstrated action.
        self._label_action = [self._representative(k) for k in range(len(labels))]
        self._label_action_code = np.array([code_of[a] for a in self._label_action], dtype=np.intp)
        self._action_code = dict(code_of)
        self._actions = list(actions)
        self.n_samples_ = X.shape[0]
        self.choice_rng_ = np.random.default_rng(seed)
        self._prepare_decide(X)
        logger.debug(
            "fitted %d points: labels %s, complete=%s",
            X.shape[0],
            self.label_names_,
            self.is_complete_,
        )
        return self

    def _prepare_decide(self, X: NDArray[np.float64]) -> None:
        """Precompute what the single-state path of decide() looks up (see decide)."""
        clf = self.classifier_
        self._label_of_code = (
            [int(k) for k in clf.classes_] if isinstance(clf, GMMClassifier) else None
        )
        few = self.novelty_ is not None and X.shape[0] <= _BRUTE_FORCE_NEAREST
        self._nearest_cols = np.array(X.T, dtype=np.float64, order="C") if few else None
        # OptionClass.choose's draw done with numpy on precomputed cumulative weights: the same
        # action from the same stream, without its per-call bookkeeping.
        self._option_cdf = {}
        for k, opt in self._option_of_label.items():
            p = np.fromiter(opt.weights.values(), dtype=np.float64, count=len(opt.weights))
            cdf = p.cumsum()
            cdf /= cdf[-1]
            self._option_cdf[k] = (list(opt.weights), cdf)

    def _squared_distances(self, x: NDArray[np.float64]) -> NDArray[np.float64]:
        """Squared distances from ``x`` to every training point, in the KD-tree's arithmetic."""
        cols: NDArray[np.float64] = self._nearest_cols  # type: ignore[assignment]
        d2 = cols[0] - x[0]
        d2 *= d2
        for j in range(1, len(cols)):
            diff = cols[j] - x[j]
            diff *= diff
            d2 += diff
        return d2

    def _representative(self, k: int) -> Hashable:
        if k in self._option_of_label:
            w = self._option_of_label[k].weights
            return max(w, key=w.__getitem__)
        return next(iter(self.labels_[k]))

    # -- acting --------------------------------------------------------------------------------

    def classify(self, X: ArrayLike) -> Classification:
        """Classify many states: label, confidence, boundary, threshold, novelty.

        Parameters
        ----------
        X : array-like of shape (n_samples, n_features)

        Returns
        -------
        Classification
        """
        check_is_fitted(self)
        _check_feature_names(self, X, reset=False)
        X = check_float_matrix(X, "X", self.n_features_in_)
        pred, conf, bnd = classify_labels(self.classifier_, X)
        thr = self.thresholds_[bnd]
        if self.novelty_ is None:
            dist = np.full(X.shape[0], np.inf)
            novel = np.zeros(X.shape[0], dtype=bool)
        else:
            dist = self.novelty_.distance(X, exact=False)
            novel = self.novelty_.is_novel(dist)
            if not self.novel.keeps_options() and self._option_of_label:
                swap = novel & np.isin(pred, list(self._option_of_label))
                if swap.any():
                    pred = pred.copy()
                    pred[swap] = self._base_label(X[swap])
        return Classification(pred, conf, bnd, thr, conf > thr, dist, novel)

    def predict(self, X: ArrayLike) -> NDArray:
        """Each state's most likely action (an option class's most demonstrated); see decide().

        The array has the dtype of ``classes_`` (integers for integer actions).
        """
        res = self.classify(X)
        return self.classes_[self._label_action_code[res.label]]

    def predict_proba(self, X: ArrayLike) -> NDArray[np.float64]:
        """Probability of each action in each state, columns in the order of ``classes_``.

        The acting classifier's posterior over its labels, with each option class's share
        split over its actions by the class's choice weights (``OptionClass.weights``); rows
        sum to 1. It ignores novelty and the commitment, so its arg-max need not be what
        :meth:`predict` or :meth:`decide` gives.

        Parameters
        ----------
        X : array-like of shape (n_samples, n_features)

        Returns
        -------
        proba : ndarray of shape (n_samples, n_actions)
        """
        check_is_fitted(self)
        _check_feature_names(self, X, reset=False)
        X = check_float_matrix(X, "X", self.n_features_in_)
        clf = self.classifier_
        if isinstance(clf, GMMClassifier):
            label_proba = clf.classify_codes(X)[0]
        elif hasattr(clf, "predict_proba"):
            label_proba = np.asarray(clf.predict_proba(X), dtype=np.float64)
        else:
            raise AttributeError(
                f"predict_proba needs a classifier with predict_proba; "
                f"{type(clf).__name__} has only classify"
            )
        spread = np.zeros((len(self.labels_), len(self.classes_)))
        code_of = {a: i for i, a in enumerate(self.classes_.tolist())}
        for k, members in enumerate(self.labels_):
            option = self._option_of_label.get(k)
            if option is None:
                spread[k, code_of[next(iter(members))]] = 1.0
            else:
                for a, w in option.weights.items():
                    spread[k, code_of[a]] = w
                spread[k] /= spread[k].sum()
        rows = np.asarray(clf.classes_, dtype=np.intp)  # label index of each posterior column
        proba: NDArray[np.float64] = label_proba @ spread[rows]
        return proba

    def decide(
        self,
        state: ArrayLike,
        *,
        commitment: Hashable | None = None,
        rng: np.random.Generator | None = None,
    ) -> Decision:
        """Decide what to do in one state.

        Parameters
        ----------
        state : array-like of shape (n_features,)
        commitment : hashable, optional
            The action this trial is committed to: the last one taken that binds (an
            :class:`~choicelfd.commitment.Episode` keeps it). In an option class it is honoured
            as the ``commitment`` rule says.
        rng : numpy.random.Generator, optional
            Source of the random choice among an option's actions; defaults to the policy's
            own generator, seeded by ``random_state`` at every fit.

        Returns
        -------
        Decision
        """
        if not hasattr(self, "classifier_"):
            raise NotFittedError(
                "This ConfidencePolicy is not fitted yet: call fit(X, y) with at least one "
                "demonstration before decide()"
            )
        x1 = check_state(state, self.n_features_in_)
        if commitment is not None:
            self._check_commitment(commitment)
        x = x1[None, :]
        d2: NDArray[np.float64] | None = None
        # The single-state path: the classifier's one-state classification, a scan for the
        # nearest point (reused for the neighbour weights) and the option draw done inline;
        # tests/test_fast_path.py checks that it decides as the batch code does.
        fast = fast_enabled() and self._label_of_code is not None
        if fast:
            code, c, b = self.classifier_.classify_one(x1)
            k = self._label_of_code[code]  # type: ignore[index]
        else:
            pred, conf, bnd = classify_labels(self.classifier_, x)
            k, c, b = int(pred[0]), float(conf[0]), int(bnd[0])
        threshold = float(self.thresholds_[b])
        if self.novelty_ is None:
            distance, novel = float("inf"), False
        else:
            if fast and self._nearest_cols is not None:
                d2 = self._squared_distances(x1)
                distance = float(np.sqrt(d2.min()))
            else:
                distance = float(self.novelty_.distance(x)[0])
            novel = distance > self.novelty_.threshold
        if novel and k in self._option_of_label and not self.novel.keeps_options():
            k = self._base_label(x)[0]
        label = self.label_names_[k]
        nearest = self.novel.choices(self, x1, d2) if novel else None
        if nearest is not None:
            choices, label = nearest.actions, nearest.name
            action = self._choose(k, nearest, choices, commitment, rng, x, d2, fast=False)
        else:
            choices = self.labels_[k]
            option = self._option_of_label.get(k)
            if option is None:
                action = next(iter(choices))
            else:
                option, class_wide = self.choice.option_at(self, option, x, d2)
                fast = fast and class_wide
                action = self._choose(k, option, choices, commitment, rng, x, d2, fast=fast)
        confident = c > threshold
        reason = "novel" if novel else ("confident" if confident else "low_confidence")
        return Decision(
            action=action,
            confidence=c,
            boundary=b,
            threshold=threshold,
            autonomous=confident and not novel,
            choices=choices,
            reason=reason,
            label=label,
            distance=distance,
        )

    def _check_commitment(self, commitment: Any) -> None:
        """Refuse a commitment that cannot be an action of this policy's trials.

        One of the policy's actions is accepted, and so is an action not demonstrated yet (a
        trial may be committed to it): one of the commitment rule's binding ``actions`` when
        it names them, else any of the same kind as the policy's actions.
        """
        try:
            code = self._action_code.get(commitment)
        except TypeError:
            code = None
        kind = action_kind(commitment)
        if code is not None and kind == action_kind(self._actions[code]):
            return
        binding = None if self.commitment is None else self.commitment.actions
        if binding is None:
            ok = code is None and kind in {action_kind(a) for a in self._actions}
            try:
                hash(commitment)
            except TypeError:
                ok = False
        else:
            ok = any(commitment == b and kind == action_kind(b) for b in binding)
        if not ok:
            raise ValueError(
                f"commitment={commitment!r} is not an action of this policy; expected None, "
                f"one of {self.classes_.tolist()} or another action of their kind"
                + ("" if binding is None else f" that binds (commitment.actions={binding!r})")
            )

    def next_commitment(self, commitment: Hashable | None, action: Hashable) -> Hashable | None:
        """The trial's commitment after taking ``action`` (``None`` without a commitment rule)."""
        return None if self.commitment is None else self.commitment.next(commitment, action)

    def episode(self, rng: np.random.Generator | None = None) -> Episode:
        """A new :class:`~choicelfd.commitment.Episode` of this policy (no commitment yet)."""
        return Episode(self, rng)

    def _choose(
        self,
        k: int,
        option: OptionClass,
        choices: frozenset[Hashable],
        committed: Hashable | None,
        rng: np.random.Generator | None,
        x: NDArray[np.float64],
        d2: NDArray[np.float64] | None,
        *,
        fast: bool,
    ) -> Hashable:
        """The action taken among ``option``'s, honouring the commitment."""
        rng = self.choice_rng_ if rng is None else rng
        if self.commitment is not None:
            keep, among = self.commitment.honour(committed, choices)
            if keep is not None:
                return keep
            if among is not None:
                return option.choose(rng, among)
        if fast:
            acts, cdf = self._option_cdf[k]
            return acts[int(cdf.searchsorted(rng.random(), side="right"))]
        return option.choose(rng)

    def _base_label(self, X: NDArray[np.float64]) -> NDArray[np.intp]:
        """Index into ``labels_`` of the action the option-free classifier gives each row."""
        codes, _, _ = classify_labels(self.base_classifier_, X)
        return np.array([self._singleton[self.classes_[c]] for c in codes], dtype=np.intp)


def _action_array(actions: list[Hashable]) -> NDArray:
    """The actions as an array: of int64 or float64 when all are plain numbers, else of object.

    Enum members (an ``IntEnum`` too) stay objects.
    """
    kinds = {type(a) for a in actions}
    if kinds <= {int, np.int64, np.int32, np.int16, np.int8, np.uint8, np.uint16, np.uint32}:
        try:
            return np.array(actions, dtype=np.int64)
        except OverflowError:
            pass
    elif kinds <= {float, np.float64, np.float32}:
        return np.array(actions, dtype=np.float64)
    out = np.empty(len(actions), dtype=object)
    out[:] = actions
    return out
