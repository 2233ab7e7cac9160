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
from collections.abc import Callable, Hashable, Mapping, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from functools import partial
from numbers import Real
from typing import Any, ClassVar

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial import cKDTree
from sklearn.base import BaseEstimator, ClassifierMixin
from sklearn.exceptions import NotFittedError
from sklearn.utils._param_validation import HasMethods, StrOptions
from sklearn.utils.validation import _check_feature_names, check_is_fitted

from choicelfd._params import (
    Default,
    Number,
    ParamNamesOnce,
    action_array,
    check_action_names,
    check_actions,
    check_commitment,
    check_float_matrix,
    check_squares,
    check_state,
    correct_codes,
    order_actions,
    part,
    seed_of,
)
from choicelfd._scaling import feature_scale
from choicelfd.accel.cache import FitCache
from choicelfd.accel.neighbours import ALGORITHMS, NearestIndex, NearestQuery
from choicelfd.accel.table import nearest_neighbours
from choicelfd.choice import (
    ChoiceRule,
    ClassifierPosterior,
    NearestDemonstrations,
    Neighbourhood,
    NeighbourShares,
    NovelStateRule,
    PolicyView,
)
from choicelfd.choice_regions import same_place_radius
from choicelfd.classifiers.adapter import (
    boundary_labels,
    classify_labels,
    classify_one,
    label_posterior,
)
from choicelfd.classifiers.select import choose_classifier
from choicelfd.commitment import CommitmentRule, Episode, NoReverse
from choicelfd.decision import Classification, Decision
from choicelfd.novelty import NoveltyTest
from choicelfd.options import (
    InseparableOptions,
    LabelFit,
    OptionClass,
    OptionFinder,
    action_shares,
    fit_labels,
    label_name,
)
from choicelfd.thresholds import RiskThresholds, ThresholdRule

__all__ = ["Classification", "ConfidencePolicy", "Decision"]

# From this many states on, classify() runs the novelty test's nearest-demonstration search in a
# second thread beside the classifier (both release the GIL; docs, Performance).
_OVERLAP_ROWS = 1 << 17
# classify() goes by blocks of this many states: its scaled copy of the states and the
# classifier's and the search's working arrays stay a block's (2^18 states: 2 MiB a feature).
_CLASSIFY_ROWS = 1 << 18

logger = logging.getLogger(__name__)


# The default parts: each policy gets fresh ones (see Default).
_OPTIONS: Any = Default(InseparableOptions)
_CHOICE: Any = Default(NeighbourShares)
_NOVEL: Any = Default(NearestDemonstrations)
_COMMITMENT: Any = Default(NoReverse)
_THRESHOLDS: Any = Default(RiskThresholds)


@dataclass(frozen=True, eq=False)
class _Demonstrations:
    """One fit's demonstrations as its steps read them: the scaled states, the actions (in the
    order of ``classes_``), each demonstration's action and its code, and the fit's seed."""

    X: NDArray[np.float64]
    y: list[Hashable]
    actions: list[Hashable]
    code_of: dict[Hashable, int]
    codes: NDArray[np.intp]
    seed: int | None


class ConfidencePolicy(ParamNamesOnce, ClassifierMixin, BaseEstimator):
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
    thresholds : ThresholdRule, default=RiskThresholds()
        How the confidence thresholds are set at every fit (:mod:`choicelfd.thresholds`):
        :class:`~choicelfd.thresholds.RiskThresholds` keeps the share of wrong autonomous
        actions within its ``risk``, from confidences scored out of sample;
        :class:`~choicelfd.thresholds.PaperThresholds` is the paper's in-sample rule.
    classifier : "auto", estimator or None, default="auto"
        The policy classifier, cloned at every fit. ``None`` uses :class:`~choicelfd.GMMClassifier`
        (the paper's); any scikit-learn classifier with ``predict_proba`` may stand in (its
        decision boundary is the predicted class). ``"auto"`` uses a random forest on
        discrete states (grid cells, headings, one-hot codes, where the mixtures' covariances
        collapse), elsewhere the mixtures unless cross-validation on the demonstrations shows a
        random forest more accurate (:mod:`choicelfd.classifiers.select`;
        ``classifier_choice_`` says which).
    scale : {"std"} or None, default="std"
        ``"std"`` divides every feature by its spread over the demonstrations (its standard
        deviation rounded to a power of two, :func:`~choicelfd._scaling.feature_scale`) before
        any distance or fit, so no unit dominates; distances and thresholds are then in those
        units. ``None`` uses the raw features (the paper's method).
    distance_multiplier : float or None, default=1.0
        A state farther than this many novelty radii from every demonstration is *novel* and
        asks for help (ALGORITHM.md, section 3). ``None`` switches the distance test off.
    novelty_quantile : float in (0, 1] or None, default=0.95
        The novelty radius: this quantile of each demonstration's distance to the nearest
        demonstration of another trial (``groups`` in :meth:`fit`), a radius that means the
        same in any number of dimensions (:class:`~choicelfd.novelty.NoveltyTest`). ``None``
        takes the mean nearest-neighbour distance instead (the paper's).
    neighbour_algorithm : {"auto", "brute", "kd_tree", "pca_tree", "cubes"}, default="auto"
        How the nearest demonstrations of a state are searched for (the novelty test, the
        neighbour rules): ``"auto"`` by a fixed rule on the number of demonstrations and
        features, as scikit-learn's ``KNeighborsClassifier(algorithm=)``
        (:class:`~choicelfd.accel.neighbours.NearestIndex`). Every route gives the same
        decisions; only the time differs. ``"cubes"`` needs at most three features and the
        novelty test.
    random_state : int, RandomState or None, default=None
        Seeds the classifier's initialisations and the choice among an option's actions.

    Attributes
    ----------
    classes_ : ndarray of shape (n_actions,)
        The demonstrated actions, sorted when comparable (an integer array for integer actions).
    labels_, label_names_ : list of frozenset, list of str
        The acting classifier's labels: actions (sets of one) and option classes.
    option_classes_ : list of OptionClass
    classifier_choice_ : {"gmm", "forest", "given"}
        Which classifier the fit used.
    classifier_, base_classifier_ : estimator
        The classifier that acts (labels with option classes), and the one on actions alone.
    thresholds_, boundary_label_ : ndarray of shape (n_boundaries,)
        Each decision boundary's confidence threshold, and its index into ``labels_``.
    train_labels_, misclassified_ : ndarray of shape (n_samples,)
        Each training point's index into ``labels_``, and whether the acting classifier
        misclassifies it (compatibility rule).
    is_complete_ : bool
        Every threshold is 0: no training point is misclassified (paper, section IV-C).
    novelty_, spacing_, neighbourhood_ : NoveltyTest or None, float, Neighbourhood
        The distance test, the mean nearest-neighbour distance, the neighbour rules' view.
    groups_ : ndarray of shape (n_samples,) or None
        The trials given to :meth:`fit`.
    corrects_ : ndarray of int, shape (n_samples,), or None
        ``fit(corrects=)`` as indices into ``classes_`` (-1: the demonstration corrected
        nothing, or an action never demonstrated).
    scale_ : ndarray of shape (n_features,) or None
        The features' scales (``scale="std"``): states are divided by them.
    n_features_in_, feature_names_in_ : int, ndarray of str
        (Column names when fitted on a DataFrame with string columns.)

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
        "thresholds": [ThresholdRule],
        "classifier": [
            StrOptions({"auto"}),
            HasMethods(["fit", "predict_proba"]),
            HasMethods(["fit", "classify"]),
            None,
        ],
        "scale": [StrOptions({"std"}), None],
        "distance_multiplier": [Number(Real, 0, None, closed="neither"), None],
        "novelty_quantile": [Number(Real, 0, 1, closed="right"), None],
        "neighbour_algorithm": [StrOptions(set(ALGORITHMS))],
        "random_state": ["random_state"],
    }

    def __init__(
        self,
        options: OptionFinder | None = _OPTIONS,
        choice: ChoiceRule = _CHOICE,
        novel: NovelStateRule = _NOVEL,
        commitment: CommitmentRule | None = _COMMITMENT,
        thresholds: ThresholdRule = _THRESHOLDS,
        classifier: Any = "auto",
        scale: str | None = "std",
        distance_multiplier: float | None = 1.0,
        novelty_quantile: float | None = 0.95,
        neighbour_algorithm: str = "auto",
        random_state: int | np.random.Generator | None = None,
    ) -> None:
        self.options = part(options)
        self.choice = part(choice)
        self.novel = part(novel)
        self.commitment = part(commitment)
        self.thresholds = part(thresholds)
        self.classifier = classifier
        self.scale = scale
        self.distance_multiplier = distance_multiplier
        self.novelty_quantile = novelty_quantile
        self.neighbour_algorithm = neighbour_algorithm
        self.random_state = random_state

    # -- validation ----------------------------------------------------------------------------

    def _validate_params(self) -> None:
        """Check the policy's parameters and every part's (a clear error naming the value)."""
        super()._validate_params()
        for each in (self.options, self.choice, self.novel, self.commitment, self.thresholds):
            if each is not None:
                each._validate_params()

    # -- fitting -------------------------------------------------------------------------------

    def fit(
        self,
        X: ArrayLike,
        y: ArrayLike | Sequence[Hashable],
        *,
        groups: ArrayLike | None = None,
        corrects: Sequence[Hashable | None] | None = None,
        fit_cache: FitCache | None = None,
        action_names: Mapping[Hashable, str] | None = None,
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
        groups : array-like of shape (n_samples,), optional
            The trial each demonstration was given in (a :class:`~choicelfd.CBALearner`
            passes them), for the novelty radius of ``novelty_quantile``.
        corrects : sequence of hashable or None, length n_samples, optional
            For a corrective demonstration, the action it corrected: the robot's own, which
            the teacher rejected at that state; ``None`` for a demonstration the robot asked
            for (a :class:`~choicelfd.CBALearner` passes them). The option finder may read a
            rejection as evidence against an option class holding both actions
            (:class:`~choicelfd.options.InseparableOptions`, ``corrections``).
        fit_cache : FitCache, optional
            What an earlier fit on most of the same demonstrations left to reuse (a learner
            passes one to every retrain); the result is the same with or without it.
        action_names : mapping of action to str, optional
            How to write actions in ``label_names_``, option class names and messages (a
            :class:`~choicelfd.CBALearner` passes its task's): ``{1: "DOWN", 2: "RIGHT"}``
            names an option class ``O-DOWN|RIGHT``. Default: an enum member's ``name``, else
            ``str``. Kept as ``action_names_``.

        Returns
        -------
        self : ConfidencePolicy
        """
        self._validate_params()
        data = self._demonstrations(X, y, groups, corrects, action_names)
        cache = FitCache() if fit_cache is None else fit_cache
        if self.options is not None and len(data.actions) > 1:
            # what the option finder reads of the demonstrations alone, begun before the rest
            self.options.prepare(data.X, data.codes, seed=data.seed, cache=cache)
        tree = self._fit_neighbours(data, cache)
        self._fit_novelty(data, tree)
        fit, train, labels = self._fit_labels(data, cache)
        self._keep_labels(data, fit, train, labels)
        self._prepare_decisions(data)
        logger.debug(
            "fitted %d points: %s, complete=%s", len(data.y), self.label_names_, self.is_complete_
        )
        return self

    def _demonstrations(
        self,
        X: ArrayLike,
        y: ArrayLike | Sequence[Hashable],
        groups: ArrayLike | None,
        corrects: Sequence[Hashable | None] | None,
        action_names: Mapping[Hashable, str] | None,
    ) -> _Demonstrations:
        """Fit step 1: check the demonstrations, scale the states, code the actions."""
        self.action_names_ = check_action_names(action_names)
        _check_feature_names(self, X, reset=True)
        X = check_float_matrix(X, "X")
        check_squares(X, "X")
        self.scale_ = None if self.scale is None else feature_scale(X)
        X = self._scaled(X)
        y_list: list[Any] = y.tolist() if isinstance(y, np.ndarray) else list(y)  # type: ignore[arg-type]
        if len(y_list) != X.shape[0]:
            raise ValueError(
                f"y has {len(y_list)} actions but X has {X.shape[0]} states; they must match"
            )
        check_actions(y_list, "y")
        actions = order_actions(y_list)
        code_of = {a: i for i, a in enumerate(actions)}
        codes = np.fromiter((code_of[a] for a in y_list), dtype=np.intp, count=len(y_list))
        self.groups_ = None if groups is None else np.asarray(groups)
        if self.groups_ is not None and self.groups_.shape != (X.shape[0],):
            raise ValueError(
                f"groups must give one trial per state ({X.shape[0]}); got shape "
                f"{self.groups_.shape}"
            )
        self.corrects_ = None if corrects is None else correct_codes(corrects, code_of, len(y_list))
        self.n_features_in_ = X.shape[1]
        self.classes_ = action_array(actions)
        return _Demonstrations(X, y_list, list(actions), code_of, codes, seed_of(self.random_state))

    def _fit_neighbours(self, data: _Demonstrations, cache: FitCache) -> cKDTree:
        """Fit step 2: one nearest-neighbour table of the demonstrations, updated from the last
        retrain's (one more demonstration: one scan), for the spacing, the novelty test and the
        option finder's neighbourhoods; a KD-tree over them."""
        wanted = 1 if self.options is None else int(self.options.neighbours())
        table = nearest_neighbours(
            data.X, wanted, cache.neighbours, algorithm=self.neighbour_algorithm
        )
        cache.neighbours = table
        self.spacing_ = float(table.mean_distance)
        self._table = table
        return table.tree if table.tree is not None else cKDTree(data.X)

    def _fit_novelty(self, data: _Demonstrations, tree: cKDTree) -> None:
        """Fit step 3: the novelty test and the neighbourhood the neighbour rules read, over one
        nearest-neighbour index."""
        self.novelty_ = None
        if self.distance_multiplier is not None:
            self.novelty_ = NoveltyTest(
                data.X,
                self.distance_multiplier,
                tree,
                neighbours=self._table,
                quantile=self.novelty_quantile,
                groups=self.groups_,
                algorithm=self.neighbour_algorithm,
            )
            index = self.novelty_.index
        else:
            index = NearestIndex(self.neighbour_algorithm).fit(data.X, tree=tree)
        del self._table
        self.neighbourhood_ = Neighbourhood(
            index, data.codes, list(data.actions), self.spacing_, dict(data.code_of)
        )

    def _fit_labels(
        self, data: _Demonstrations, cache: FitCache
    ) -> tuple[LabelFit, NDArray[np.intp], list[frozenset[Hashable]]]:
        """Fit step 4: the classifier on the actions, then the option finder's passes (each
        relabels the option points and refits): the final fit, each point's label, the labels."""
        X, actions, codes = data.X, data.actions, data.codes
        classifier = self.classifier
        self.classifier_choice_ = "given" if classifier is not None else "gmm"
        if isinstance(classifier, str):  # "auto"
            self.classifier_choice_, classifier = choose_classifier(
                X, codes, seed=data.seed, cache=cache
            )
        refit = partial(
            fit_labels,
            classifier,
            X,
            seed=data.seed,
            cache=cache,
            name=partial(label_name, order=actions, names=self.action_names_),
            rule=self.thresholds,
            codes=codes,
            actions=actions,
            groups=self.groups_,
        )
        labels: list[frozenset[Hashable]] = [frozenset([a]) for a in actions]
        base = refit(codes, labels)
        self.base_classifier_ = base.classifier
        if self.options is None or len(actions) < 2:
            return base, codes, labels
        return self.options.find(
            X,
            codes,
            actions,
            base,
            refit,
            spacing=self.spacing_,
            cache=cache,
            seed=data.seed,
            trials=self.groups_,
            corrects=self.corrects_,
        )

    def _keep_labels(
        self,
        data: _Demonstrations,
        fit: LabelFit,
        train: NDArray[np.intp],
        labels: list[frozenset[Hashable]],
    ) -> None:
        """Fit step 5: the labels, the acting classifier, its thresholds and the option
        classes, as the fitted attributes."""
        actions = data.actions
        # Every action keeps a label of its own, even one whose points all went into option
        # classes: a state outside the data's support may fall back to it (ClassifierAction).
        labels = labels + [frozenset([a]) for a in actions if frozenset([a]) not in labels]
        self._singleton = {next(iter(s)): k for k, s in enumerate(labels) if len(s) == 1}
        self.labels_ = labels
        self.label_names_ = [label_name(s, actions, self.action_names_) for s in labels]
        self.classifier_ = fit.classifier
        self.thresholds_ = fit.thresholds
        self.train_labels_ = train
        self.misclassified_ = fit.misclassified
        self.train_confidence_ = fit.confidence
        self.train_boundary_ = fit.boundary
        self.boundary_label_ = boundary_labels(fit.classifier)
        self.is_complete_ = bool(np.all(self.thresholds_ == 0))
        option_labels = [k for k, s in enumerate(labels) if len(s) > 1]
        self.option_classes_ = [
            OptionClass.from_points(np.flatnonzero(train == k), data.y, actions, self.action_names_)
            for k in option_labels
        ]
        self._option_of_label = dict(zip(option_labels, self.option_classes_, strict=True))
        # The action predict() gives for each label: an option class's most demonstrated action.
        self._label_action = [self._representative(k) for k in range(len(labels))]
        self._label_action_code = np.array(
            [data.code_of[a] for a in self._label_action], dtype=np.intp
        )
        self._action_code = dict(data.code_of)
        self._actions = list(actions)
        self.n_samples_ = data.X.shape[0]
        self.choice_rng_ = np.random.default_rng(data.seed)

    def _prepare_decisions(self, data: _Demonstrations) -> None:
        """Fit step 6: what decide() reads: the corrections' refutations, how many nearest
        demonstrations its query fetches, and the view its rules get."""
        self._prepare_refutations(data.X, data.actions)
        self._query_k = max(1, int(self.choice.neighbours()), int(self.novel.neighbours()))
        self._view = PolicyView(
            self.neighbourhood_,
            ClassifierPosterior(self.base_classifier_, data.actions),
            list(data.actions),
            self.action_names_,
        )

    def _prepare_refutations(self, X: NDArray[np.float64], actions: Sequence[Hashable]) -> None:
        """The corrections' states and rejected actions, for decide() to honour, and the radius
        of their place (``place_radius_``; ``None`` where no correction refutes anything)."""
        self.place_radius_ = None
        self._refute_tree, self._refuted_actions = None, []
        if self.options is None or not self.options.refutes():
            return
        if self.corrects_ is None or not (self.corrects_ >= 0).any():
            return
        self.place_radius_ = same_place_radius(X, self.groups_, self.spacing_)
        rows = np.flatnonzero(self.corrects_ >= 0)
        self._refute_tree = cKDTree(X[rows])
        self._refuted_actions = [actions[int(c)] for c in self.corrects_[rows]]

    def _refuted_at(self, x: NDArray[np.float64]) -> frozenset[Hashable]:
        """The actions a correction within the place radius of ``x`` rejected."""
        tree = self._refute_tree
        if tree is None:
            return frozenset()
        hits = tree.query_ball_point(x, self.place_radius_ * (1 + 1e-9) + 1e-12)  # type: ignore[operator]
        return frozenset(self._refuted_actions[i] for i in hits)

    def _scaled(self, X: NDArray[np.float64]) -> NDArray[np.float64]:
        return X if self.scale_ is None else X / self.scale_

    def _representative(self, k: int) -> Hashable:
        if k in self._option_of_label:
            w = self._option_of_label[k].weights
            return max(w, key=w.__getitem__)
        return next(iter(self.labels_[k]))

    # -- acting --------------------------------------------------------------------------------

    def classify(self, X: ArrayLike) -> Classification:
        """Classify many states ``X`` (n_samples, n_features): a :class:`Classification`.

        Beyond 262,144 states it goes block by block, so its memory beyond the outputs is a
        block's whatever the number of states and features; from 131,072 states on, the novelty
        test's search for the nearest demonstrations runs in a second thread beside the
        classifier. The result is the same.
        """
        check_is_fitted(self)
        _check_feature_names(self, X, reset=False)
        X = check_float_matrix(X, "X", self.n_features_in_)
        return Classification.by_blocks(self._classify_block, X, _CLASSIFY_ROWS)

    def _classify_block(self, X: NDArray[np.float64]) -> Classification:
        """:meth:`classify` of one block of checked, unscaled states."""
        X = self._scaled(X)
        search = None
        if self.novelty_ is not None and X.shape[0] >= _OVERLAP_ROWS:
            # A large batch (a policy map) searches the nearest demonstrations in a second
            # thread while this one runs the classifier; the answer is the same.
            pool = ThreadPoolExecutor(max_workers=1)
            search = pool.submit(self.novelty_.distance, X, exact=False)
            pool.shutdown(wait=False)
        pred, conf, bnd = classify_labels(self.classifier_, X)
        thr = self.thresholds_[bnd]
        if self.novelty_ is None:
            dist = np.full(X.shape[0], np.inf)
            novel = np.zeros(X.shape[0], dtype=bool)
        else:
            dist = self.novelty_.distance(X, exact=False) if search is None else search.result()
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
        X = self._scaled(check_float_matrix(X, "X", self.n_features_in_))
        clf = self.classifier_
        rows = np.asarray(clf.classes_, dtype=np.intp)  # label index of each posterior column
        spread = action_shares(self.labels_, self._option_of_label, self.classes_.tolist())
        proba: NDArray[np.float64] = label_posterior(clf, X) @ spread[rows]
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
        x = self._decision_state(state, commitment)
        k, confidence, boundary = classify_one(self.classifier_, x)
        threshold = float(self.thresholds_[boundary])
        query: NearestQuery | None = None
        distance, novel = float("inf"), False
        if self.novelty_ is not None:
            # one query for the novelty test and the neighbour weights; a state in an option
            # class whose rule reads neighbours asks for them at once
            eager = k in self._option_of_label and self.choice.neighbours() > 0
            query = self.novelty_.query(x, self._query_k, eager=eager)
            distance = query.distance
            novel = distance > self.novelty_.threshold
        if novel and k in self._option_of_label and not self.novel.keeps_options():
            k = self._base_label(x[None, :])[0]
        picker = self.choice_rng_ if rng is None else rng
        label, action, choices = self._act(k, x, query, novel, commitment, picker)
        confident = confidence > threshold
        return Decision(
            action=action,
            confidence=confidence,
            boundary=boundary,
            threshold=threshold,
            autonomous=confident and not novel,
            choices=choices,
            reason="novel" if novel else ("confident" if confident else "low_confidence"),
            label=label,
            distance=distance,
        )

    def _decision_state(self, state: ArrayLike, commitment: Hashable | None) -> NDArray[np.float64]:
        """decide()'s state, checked and scaled, once the policy and the commitment are."""
        if not hasattr(self, "classifier_"):
            raise NotFittedError(
                "This ConfidencePolicy is not fitted yet: call fit(X, y) with at least one "
                "demonstration before decide()"
            )
        x = check_state(state, self.n_features_in_)
        if self.scale_ is not None:
            x = x / self.scale_
        if commitment is not None:
            check_commitment(
                commitment,
                self._actions,
                self._action_code,
                None if self.commitment is None else self.commitment.actions,
            )
        return x

    def _act(
        self,
        k: int,
        x: NDArray[np.float64],
        query: NearestQuery | None,
        novel: bool,
        committed: Hashable | None,
        rng: np.random.Generator,
    ) -> tuple[str, Hashable, frozenset[Hashable]]:
        """The label, the action taken and the actions left open at ``x``, classified as label
        ``k``: an option class's choice rule draws, a novel state's rule offers its own choice,
        and the commitment and the corrections' refutations narrow them."""
        nearest = self.novel.choices(self._view, x, query) if novel else None
        offered = self.labels_[k] if nearest is None else nearest.actions
        refuted = self._refuted_at(x) if len(offered) > 1 else frozenset()
        if refuted & offered:
            return self._act_refuted(k, x, nearest, offered - refuted, committed, rng)
        if nearest is not None:
            action, choices = self._honoured(nearest.choose, nearest.actions, committed, rng)
            return nearest.name, action, choices
        option = self._option_of_label.get(k)
        if option is None:
            return self.label_names_[k], next(iter(offered)), offered

        def draw(rng: np.random.Generator, among: set[Hashable] | None) -> Hashable:
            return self.choice.draw(self._view, option, x, query, rng, among)

        action, choices = self._honoured(draw, offered, committed, rng)
        return self.label_names_[k], action, choices

    def _honoured(
        self,
        draw: Callable[[np.random.Generator, Any], Hashable],
        choices: frozenset[Hashable],
        committed: Hashable | None,
        rng: np.random.Generator,
    ) -> tuple[Hashable, frozenset[Hashable]]:
        """The action ``draw(rng, among)`` takes among ``choices`` as the commitment rule
        honours the committed action, and the actions it leaves open."""
        if self.commitment is not None:
            keep, among = self.commitment.honour(committed, choices)
            if keep is not None:
                return keep, frozenset([keep])
            if among is not None:
                # a rule that leaves none of the choices leaves the draw all of them
                return draw(rng, among), (choices & frozenset(among)) or choices
        return draw(rng, None), choices

    def _act_refuted(
        self,
        k: int,
        x: NDArray[np.float64],
        nearest: OptionClass | None,
        allowed: frozenset[Hashable],
        committed: Hashable | None,
        rng: np.random.Generator,
    ) -> tuple[str, Hashable, frozenset[Hashable]]:
        """As :meth:`_act` where a correction at this place refutes some of the offered
        actions: the choice is among the others, by the class-wide (or the novel state's)
        weights; with none left, the option-free classifier's action."""
        label = self.label_names_[k]
        if not allowed:
            k = self._base_label(x[None, :])[0]
            label, allowed = self.label_names_[k], self.labels_[k]
        source = nearest if nearest is not None else self._option_of_label.get(k)
        if source is None or len(allowed) == 1:
            return label, next(iter(allowed)), allowed
        among = allowed
        if self.commitment is not None:
            keep, kept = self.commitment.honour(committed, allowed)
            if keep is not None:
                among = frozenset([keep])
            elif kept is not None:
                among = (allowed & frozenset(kept)) or allowed
        return label, source.choose(rng, among), among

    def next_commitment(self, commitment: Hashable | None, action: Hashable) -> Hashable | None:
        """The trial's commitment after taking ``action`` (``None`` without a commitment rule)."""
        return None if self.commitment is None else self.commitment.next(commitment, action)

    def episode(self, rng: np.random.Generator | None = None) -> Episode:
        """A new :class:`~choicelfd.commitment.Episode` of this policy (no commitment yet)."""
        return Episode(self, rng)

    def _base_label(self, X: NDArray[np.float64]) -> NDArray[np.intp]:
        """Index into ``labels_`` of the action the option-free classifier gives each row."""
        codes, _, _ = classify_labels(self.base_classifier_, X)
        return np.array([self._singleton[self.classes_[c]] for c in codes], dtype=np.intp)

    @property
    def choices_(self) -> list[dict[str, Any]]:
        """Where the robot chooses: one entry per option class, as the user's data show it.

        Each entry is a dict with the option class's ``name`` (``"O-LR"``), its ``actions``
        (in the order of ``classes_``) and their ``weights`` (how often each was demonstrated
        there), ``points`` (its number of demonstrations), ``states`` (those demonstrations'
        states, an array in the units the policy was fitted on) and their bounding box,
        ``low`` and ``high`` (per feature, in those units; features in the order of
        ``feature_names_in_`` when it has them). An empty list: the policy chooses nowhere.

        Examples
        --------
        >>> from choicelfd import ConfidencePolicy
        >>> from choicelfd.datasets import make_random_band
        >>> X, y, _ = make_random_band(150, 300, random_state=0)
        >>> [(c["name"], c["points"]) for c in ConfidencePolicy(random_state=0).fit(X, y).choices_]
        [('O-LR', 291)]
        """
        check_is_fitted(self)
        X = self.neighbourhood_.states
        if self.scale_ is not None:
            X = X * self.scale_  # powers of two: the states as fitted, exactly
        order = {a: i for i, a in enumerate(self._actions)}
        out = []
        for option in self.option_classes_:
            states = X[option.indices]
            out.append(
                {
                    "name": option.name,
                    "actions": sorted(option.actions, key=order.__getitem__),
                    "weights": dict(option.weights),
                    "points": int(option.indices.size),
                    "states": states,
                    "low": states.min(axis=0).tolist(),
                    "high": states.max(axis=0).tolist(),
                }
            )
        return out
