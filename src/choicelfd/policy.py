"""The robot's policy: a confidence-based classifier that may learn option classes.

:class:`ConfidencePolicy` is what the robot consults at every step. It is fitted on the
demonstrations so far (``fit``) and answers ``decide(state)`` with the action, how confident it
is, whether that is confident enough to act alone, and which actions it may choose among.

Paper, sections IV-A (classifier, thresholds) and V (option classes); ALGORITHM.md, sections 1-4.
"""

from __future__ import annotations

import logging
from collections.abc import Hashable, Iterable, Sequence
from dataclasses import dataclass
from numbers import Integral, Real
from types import MappingProxyType
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial import cKDTree
from sklearn.base import BaseEstimator, clone
from sklearn.exceptions import NotFittedError
from sklearn.utils.validation import check_is_fitted

from choicelfd.classifiers._cache import FitCache
from choicelfd.classifiers._fast import fast_enabled
from choicelfd.classifiers.adapter import ProbabilisticClassifier
from choicelfd.classifiers.gmm import GMMClassifier
from choicelfd.confidence import (
    NearestQuery,
    NoveltyTest,
    boundary_thresholds,
    compatibility_matrix,
)
from choicelfd.options import (
    MEMBER_RULES,
    OptionClass,
    conflict_mask,
    find_option_groups,
    grow_groups,
    option_name,
)
from choicelfd.separability import (
    inseparable_groups,
    local_separability,
    nearest_neighbours,
    neighbour_geometry,
)

__all__ = ["Classification", "ConfidencePolicy", "Decision"]

logger = logging.getLogger(__name__)

# The nearest demonstrations of one state: NoveltyTest.query.
_Nearest = NearestQuery


@dataclass(frozen=True)
class Decision:
    """What the policy says about one state.

    Attributes
    ----------
    action : hashable
        The action to take (for an option class, the one chosen among ``choices``).
    confidence : float
        Confidence of the predicted label, in [0, 1].
    boundary : int
        The decision boundary (Gaussian component, or class) that carried the prediction.
    threshold : float
        That boundary's confidence threshold.
    autonomous : bool
        Whether the robot may act without asking: confident (``confidence > threshold``) and,
        when the distance test is on, not novel.
    choices : frozenset
        The actions the robot may take here: one action, or an option class's actions.
    reason : str
        ``"confident"``, ``"low_confidence"`` or ``"novel"`` (far from every demonstration).
    label : str
        Name of the predicted label: an action, or an option class such as ``"O-LR"``.
    distance : float
        Distance to the nearest demonstrated state (``inf`` when the distance test is off).
    """

    action: Hashable
    confidence: float
    boundary: int
    threshold: float
    autonomous: bool
    choices: frozenset[Hashable]
    reason: str
    label: str
    distance: float


@dataclass(frozen=True, eq=False)
class Classification:
    """The policy's view of many states at once (for maps, sweeps and replays).

    Every attribute is an array with one entry per state. ``label`` indexes
    :attr:`ConfidencePolicy.labels_`. ``distance`` is the distance to the nearest
    demonstration where the state is not novel, and ``inf`` where it is (beyond the threshold
    the exact value is not computed; ``policy.novelty_.distance(X)`` gives it).
    """

    label: NDArray[np.intp]
    confidence: NDArray[np.float64]
    boundary: NDArray[np.intp]
    threshold: NDArray[np.float64]
    confident: NDArray[np.bool_]
    distance: NDArray[np.float64]
    novel: NDArray[np.bool_]

    @property
    def autonomous(self) -> NDArray[np.bool_]:
        """Confident and not novel: the states where the robot would act on its own."""
        return self.confident & ~self.novel


def _check_float_matrix(X: ArrayLike, name: str, n_features: int | None = None) -> NDArray:
    try:
        arr = np.asarray(X, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise TypeError(f"{name} must be an array of numbers; got {type(X).__name__}") from exc
    if arr.ndim != 2:
        raise ValueError(
            f"{name} must be 2-D, of shape (n_samples, n_features); got shape {arr.shape}"
        )
    if arr.shape[0] == 0:
        raise ValueError(f"{name} is empty: at least one demonstration is needed")
    if n_features is not None and arr.shape[1] != n_features:
        raise ValueError(
            f"{name} has {arr.shape[1]} features per state, but the policy was fitted "
            f"with {n_features}"
        )
    if arr.shape[1] == 0:
        raise ValueError(f"{name} has no features: states need at least one coordinate")
    bad = ~np.isfinite(arr)
    if bad.any():
        row = int(np.flatnonzero(bad.any(axis=1))[0])
        raise ValueError(f"{name} contains NaN or infinity (first at row {row}: {arr[row]})")
    return arr


def _order_actions(y: Sequence[Hashable]) -> list[Hashable]:
    """Distinct actions, sorted when they are comparable, else in order of first appearance."""
    distinct = list(dict.fromkeys(y))
    try:
        return sorted(distinct)  # type: ignore[type-var]
    except TypeError:
        return distinct


class ConfidencePolicy(BaseEstimator):
    """Confidence-based policy that learns equivalent action choices as option classes.

    Parameters
    ----------
    options : bool, default=True
        Learn option classes (CE-Opt). ``False`` gives the plain Confident Execution policy (CE).
    distance_multiplier : float or None, default=1.0
        A state farther than ``distance_multiplier`` times the mean nearest-neighbour distance
        from every demonstration is *novel* and asks for help (ALGORITHM.md, section 3).
        ``None`` switches the distance test off (confidence alone, as in the paper's summary).
        1.0 was chosen by measurement on the Table I protocol (library seeds 1-3, 8 orders):
        0.75 asks for 224-256 demonstrations; 1.0 for 68 (CE-Opt) and 85 (CE), with 91-92% of
        the final policies passing the post in closed loop; 1.5-3.0 for only 16-24, with 73-81%
        closed-loop success: the threshold scales with the data's own spacing, so with few
        demonstrations it is wide and the robot stops asking before it has seen enough.
    option_scale : float, default=1.5
        Linking radius of Algorithm 1's connected components, in units of the mean
        nearest-neighbour distance (paper, section V: "scaling ... by 1.5 provides a good
        balance").
    max_components : int, default=4
        Largest number of Gaussian components per label of the default classifier.
    classifier : estimator or None, default=None
        The policy classifier. ``None`` uses :class:`~choicelfd.GMMClassifier`. Any
        scikit-learn classifier with ``predict_proba`` may stand in (its decision boundary is
        the predicted class); it is cloned at every fit.
    confidence : {"posterior", "component"}, default="posterior"
        Confidence measure of the default classifier (ignored with ``classifier``).
    option_members : {"low_confidence", "conflict", "both", "inseparable"}, \
default="inseparable"
        Which points may form option classes: Algorithm 1's low-confidence set (the literal
        reading), points with a differently labelled neighbour within the linking radius,
        either, or ``"inseparable"``: points whose ``option_neighbours`` nearest
        demonstrations a leave-one-out nearest-neighbour classifier labels no better than
        chance (:mod:`choicelfd.separability`; the paper's "cannot be separated"). The
        default by measurement (README, "Beyond the paper"): with the default ``option_split``,
        ``option_weights`` and ``novel_action`` it made 87-100% of Table I runs complete
        against 0-17% for the literal reading, with 93-95% closed-loop success (literal 85-92%)
        and fewer demonstrations (47-61 against 68-80).
        ``"low_confidence"`` is the paper's Algorithm 1, which ``choicelfd reproduce`` runs.
    option_neighbours : int, default=12
        Neighbourhood size of the ``"inseparable"`` test.
    option_alpha : float, default=0.05
        Level of the ``"inseparable"`` test: a neighbourhood whose agreement beats chance with
        p-value at most ``option_alpha`` is separable.
    option_ring : bool, default=True
        With ``"inseparable"``: add once the conflicting points at the rim of the inseparable
        region that carry one of its actions (:func:`~choicelfd.separability.extend_ring`).
    option_absorb : bool, default=True
        With ``"inseparable"``: the points the classifier misclassifies join an inseparable
        region they touch (through their near neighbours). With ``option_passes`` above 1 the
        acting classifier's errors of one pass are absorbed by the next.
    option_throughout : float or None, default=0.5
        With ``"inseparable"``: an option keeps an action only if it occurs among the nearest
        demonstrations of at least this share of its points
        (:func:`~choicelfd.separability.restrict_throughout`); ``None`` keeps every action.
    option_split : bool, default=True
        With ``"inseparable"``: a point stays in an option only while its conflict is the
        option's own; a point whose near neighbours disagree with it only through actions the
        option does not offer leaves it, and the region's remaining points are grouped and
        tested again (:func:`~choicelfd.separability.split_region`). One inseparable region
        running from the left of the post round its front to its right thus becomes O-FL,
        O-FLR and O-FR instead of one O-FR that offers Right beside the post's left edge. An
        option that keeps every action of its region is not split. Measured on the Table I
        protocol (README, "Beyond the paper"): 87-100% of runs complete against 50-92% unsplit.
    option_passes : int, default=1
        Passes of Algorithm 1 per fit. Each further pass re-runs it on the relabelled policy,
        keeping earlier option points as candidates, and stops early at a fixed point.
    option_growth : bool, default=False
        Grow each option class through neighbouring points demonstrated with one of its actions.
    option_min_size : int, default=3
        A component becomes an option class when it has *more than* this many points.
    commit : {"keep", "hold", "no_reverse"} or bool, default="no_reverse"
        How an option class honours the action the robot is committed to in this trial (the
        last action it took that binds, see ``commit_actions`` and :meth:`next_commitment`), so
        that it does not oscillate (paper, section III). ``"keep"`` (or ``True``): keep that
        action while the option offers it (ALGORITHM.md, section 4). ``"no_reverse"``: never
        take another binding action while committed, but draw freely among the rest (having
        sidestepped left, the robot may walk on or keep left, never turn right; the default:
        ALGORITHM.md section 4 measured this rule safest, and on the Table I protocol it equals
        ``"keep"`` with the literal option classes and beats it with wider ones, 82% against
        37% closed-loop success with ``option_members="inseparable"``). ``"hold"``: keep
        the committed action while the option still offers another binding one (in front of
        the post, where either side is open, keep sidestepping the chosen way), and elsewhere
        draw as ``"no_reverse"`` does (in O-FL, walk on or keep left). ``False``: draw anew at
        every step.
    commit_actions : iterable or None, default=None
        The actions that bind a commitment; ``None`` means all. In the obstacle domain only the
        sidesteps should bind: committing to Forward in front of the post walks into it.
    option_weights : {"class", "local", "neighbours"}, default="neighbours"
        How the choice among an option's actions is biased. ``"class"``: by how often each
        was demonstrated in the whole option class (paper, section V). ``"local"``: by the
        option-free classifier's posterior of each action at the current state.
        ``"neighbours"``: by how often each was demonstrated among the ``option_neighbours``
        nearest demonstrations, each weighted by a Gaussian kernel of its distance with the
        data's mean nearest-neighbour distance as bandwidth (a Nadaraya-Watson estimate of the
        teacher's choice where the robot is). The default by measurement on the Table I
        protocol (README, "Beyond the paper"; four seed sets, inseparable split options): with
        few demonstrations a K <= 4 mixture's posterior is smooth over the whole front of the
        post, so "local" walked Forward one sidestep short of clearance where the nearest
        demonstrations sidestep. Closed-loop success 93-95% ("neighbours"), 90-95% ("local"),
        85-93% ("class"); complete 87-100%, 80-100% and 75-92%.
    novel_action : {"classifier", "neighbours"}, default="neighbours"
        What the robot does in a novel state (far from every demonstration, where it asks when
        a teacher is there, and acts alone when none is). ``"classifier"``: the acting
        classifier's label, as near the data (see ``options_in_novel_states``).
        ``"neighbours"``: the actions of the nearest demonstrations, kernel-weighted as in
        ``option_weights="neighbours"`` (an action under 1% left out), with the commitment
        honoured as in an option class: a classifier's far tails extend an option class into
        ground where no choice was ever shown (the robot sidestepped on, far beside the post,
        until it timed out). It changes only the unsupervised action; the robot still asks.
    options_in_novel_states : bool, default=True
        Whether an option class also governs states far from every demonstration (novel ones,
        where the robot asks when a teacher is there). ``False``: an option class holds only
        where there are data; in a novel state the robot's best guess is the option-free
        classifier's action (``base_classifier_``), not a draw among the option's actions.
        Used only with ``novel_action="classifier"``.
    random_state : int, Generator or None, default=None
        Seeds the classifier's initialisations and the choice among an option's actions.

    Attributes
    ----------
    classes_ : ndarray of object, shape (n_actions,)
        The demonstrated actions.
    labels_ : list of frozenset
        The labels of the acting classifier: actions (sets of one) and option classes.
    label_names_ : list of str
    option_classes_ : list of OptionClass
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
    novelty_ : NoveltyTest or None
    spacing_ : float
        The data's spacing: the mean nearest-neighbour distance of the demonstrations.
    option_radius_ : float
        The linking radius used: ``option_scale`` times ``spacing_``.
    n_features_in_ : int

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
    """

    def __init__(
        self,
        options: bool = True,
        distance_multiplier: float | None = 1.0,
        option_scale: float = 1.5,
        max_components: int = 4,
        classifier: Any = None,
        *,
        confidence: str = "posterior",
        option_members: str = "inseparable",
        option_passes: int = 1,
        option_growth: bool = False,
        option_min_size: int = 3,
        option_neighbours: int = 12,
        option_alpha: float = 0.05,
        option_ring: bool = True,
        option_absorb: bool = True,
        option_throughout: float | None = 0.5,
        option_split: bool = True,
        commit: bool | str = "no_reverse",
        commit_actions: Iterable[Hashable] | None = None,
        options_in_novel_states: bool = True,
        option_weights: str = "neighbours",
        novel_action: str = "neighbours",
        random_state: int | np.random.Generator | None = None,
    ) -> None:
        self.options = options
        self.distance_multiplier = distance_multiplier
        self.option_scale = option_scale
        self.max_components = max_components
        self.classifier = classifier
        self.confidence = confidence
        self.option_members = option_members
        self.option_passes = option_passes
        self.option_growth = option_growth
        self.option_min_size = option_min_size
        self.option_neighbours = option_neighbours
        self.option_alpha = option_alpha
        self.option_ring = option_ring
        self.option_absorb = option_absorb
        self.option_throughout = option_throughout
        self.option_split = option_split
        self.commit = commit
        self.commit_actions = commit_actions
        self.options_in_novel_states = options_in_novel_states
        self.option_weights = option_weights
        self.novel_action = novel_action
        self.random_state = random_state

    # -- validation ----------------------------------------------------------------------------

    def _check_params(self) -> None:
        def positive(name: str, value: Any, allow_none: bool = False) -> None:
            if value is None and allow_none:
                return
            if not isinstance(value, Real) or isinstance(value, bool) or not float(value) > 0:
                raise ValueError(f"{name} must be a positive number; got {value!r}")

        positive("distance_multiplier", self.distance_multiplier, allow_none=True)
        positive("option_scale", self.option_scale)
        for name in ("max_components", "option_passes"):
            value = getattr(self, name)
            if not isinstance(value, Integral) or isinstance(value, bool) or value < 1:
                raise ValueError(f"{name} must be an integer >= 1; got {value!r}")
        if not isinstance(self.option_min_size, Integral) or int(self.option_min_size) < 0:
            raise ValueError(
                f"option_min_size must be an integer >= 0; got {self.option_min_size!r}"
            )
        if self.option_members not in MEMBER_RULES:
            raise ValueError(
                f"option_members must be one of {MEMBER_RULES}; got {self.option_members!r}"
            )
        if (
            not isinstance(self.option_neighbours, Integral)
            or isinstance(self.option_neighbours, bool)
            or self.option_neighbours < 3
        ):
            raise ValueError(
                f"option_neighbours must be an integer >= 3; got {self.option_neighbours!r}"
            )
        if not isinstance(self.option_alpha, Real) or not 0 < float(self.option_alpha) < 1:
            raise ValueError(f"option_alpha must be in (0, 1); got {self.option_alpha!r}")
        if self.option_throughout is not None and (
            not isinstance(self.option_throughout, Real)
            or not 0 <= float(self.option_throughout) <= 1
        ):
            raise ValueError(
                f"option_throughout must be in [0, 1] or None; got {self.option_throughout!r}"
            )
        if not any(
            self.commit is v or self.commit == v
            for v in (True, False, "keep", "hold", "no_reverse")
        ):
            raise ValueError(
                f"commit must be 'keep', 'hold', 'no_reverse', True or False; got {self.commit!r}"
            )
        if self.option_weights not in ("class", "local", "neighbours"):
            raise ValueError(
                "option_weights must be 'class', 'local' or 'neighbours'; got "
                f"{self.option_weights!r}"
            )
        if not isinstance(self.option_split, (bool, np.bool_)):
            raise ValueError(f"option_split must be True or False; got {self.option_split!r}")
        if self.novel_action not in ("classifier", "neighbours"):
            raise ValueError(
                f"novel_action must be 'classifier' or 'neighbours'; got {self.novel_action!r}"
            )
        if self.confidence not in ("posterior", "component"):
            raise ValueError(
                f"confidence must be 'posterior' or 'component'; got {self.confidence!r}"
            )
        if self.classifier is not None and not (
            hasattr(self.classifier, "classify") or hasattr(self.classifier, "predict_proba")
        ):
            raise TypeError(
                "classifier must be a scikit-learn classifier with predict_proba (or a policy "
                f"classifier with classify); got {type(self.classifier).__name__}"
            )

    def _check_state(self, state: ArrayLike) -> NDArray[np.float64]:
        arr = np.asarray(state, dtype=np.float64) if not isinstance(state, np.ndarray) else state
        if arr.ndim == 2 and arr.shape[0] == 1:
            arr = arr[0]
        if arr.ndim != 1 or arr.shape[0] != self.n_features_in_:
            raise ValueError(
                f"state must be one state of {self.n_features_in_} coordinates; got shape "
                f"{np.shape(state)}"
            )
        if not np.isfinite(arr).all():
            raise ValueError(f"state contains NaN or infinity: {arr}")
        return arr.astype(np.float64, copy=False)

    # -- fitting -------------------------------------------------------------------------------

    def _seed(self) -> int | None:
        rs = self.random_state
        if rs is None:
            return None
        if isinstance(rs, np.random.Generator):
            return int(rs.integers(np.iinfo(np.int32).max))
        return int(rs)

    def _new_classifier(self, seed: int | None) -> Any:
        if self.classifier is None:
            clf = GMMClassifier(self.max_components, confidence=self.confidence, random_state=seed)
            clf._fit_cache = self._fit_cache  # labels whose points did not change are not refitted
            return clf
        if hasattr(self.classifier, "classify") and hasattr(self.classifier, "fit"):
            clf = clone(self.classifier)
        else:
            clf = ProbabilisticClassifier(clone(self.classifier))
        # A classifier given without a seed of its own is seeded by the policy's, so the same
        # random_state gives the same policy whatever classifier stands in.
        inner = clf.estimator if isinstance(clf, ProbabilisticClassifier) else clf
        params = inner.get_params(deep=False) if hasattr(inner, "get_params") else {}
        if "random_state" in params and params["random_state"] is None and seed is not None:
            inner.set_params(random_state=seed)
        return clf

    def _fit_labels(
        self,
        X: NDArray[np.float64],
        train: NDArray[np.intp],
        labels: list[frozenset[Hashable]],
        seed: int | None,
    ) -> dict[str, Any]:
        """Fit the classifier on label indices ``train`` and score it on its training points."""
        clf = self._new_classifier(seed).fit(X, train)
        pred, conf, bnd = self._classify_with(clf, X)
        compat = compatibility_matrix(labels)
        wrong = ~compat[train, pred]
        n_b = int(clf.n_boundaries_)
        thresholds = boundary_thresholds(conf, bnd, wrong, n_b)
        return {
            "classifier": clf,
            "pred": pred,
            "confidence": conf,
            "boundary": bnd,
            "misclassified": wrong,
            "thresholds": thresholds,
        }

    @staticmethod
    def _classify_with(
        clf: Any, X: NDArray[np.float64]
    ) -> tuple[NDArray[np.intp], NDArray[np.float64], NDArray[np.intp]]:
        """(label index, confidence, boundary), trusting ``X`` to be validated already."""
        if isinstance(clf, GMMClassifier):
            return clf._classify_labels(X)
        lab, conf, bnd = clf.classify(X)
        return np.asarray(lab, dtype=np.intp), np.asarray(conf, dtype=np.float64), bnd

    def fit(self, X: ArrayLike, y: ArrayLike | Sequence[Hashable]) -> ConfidencePolicy:
        """Learn the policy from demonstrations.

        Parameters
        ----------
        X : array-like of shape (n_samples, n_features)
            The states at which the teacher demonstrated.
        y : sequence of hashable, length n_samples
            The demonstrated actions (any hashable: strings, enum members, integers).

        Returns
        -------
        self : ConfidencePolicy
        """
        self._check_params()
        X = _check_float_matrix(X, "X")
        y_list: list[Any] = y.tolist() if isinstance(y, np.ndarray) else list(y)  # type: ignore[arg-type]
        if len(y_list) != X.shape[0]:
            raise ValueError(
                f"y has {len(y_list)} actions but X has {X.shape[0]} states; they must match"
            )
        for i, a in enumerate(y_list):
            if a is None or not isinstance(a, Hashable):
                raise TypeError(f"y[{i}] = {a!r} is not a valid action (a hashable, not None)")
        actions = _order_actions(y_list)
        code_of = {a: i for i, a in enumerate(actions)}
        y_codes = np.fromiter((code_of[a] for a in y_list), dtype=np.intp, count=len(y_list))
        seed = self._seed()
        # Kept across refits of this object; CBALearner hands its own to every clone it fits.
        if getattr(self, "_fit_cache", None) is None:
            self._fit_cache = FitCache()

        self.n_features_in_ = X.shape[1]
        self.classes_ = np.empty(len(actions), dtype=object)
        self.classes_[:] = actions
        # Each point's nearest neighbours, updated from the last retrain's: the mean
        # nearest-neighbour distance, the inseparable test's neighbourhoods and the ring's pairs.
        inseparable = self.options and self.option_members == "inseparable"
        table = nearest_neighbours(
            X, self.option_neighbours if inseparable else 1, self._fit_cache.neighbours
        )
        self._fit_cache.neighbours = table
        self.novelty_ = (
            None
            if self.distance_multiplier is None
            else NoveltyTest(X, self.distance_multiplier, neighbours=table)
        )
        mean_nn = table.mean_distance
        self.spacing_ = float(mean_nn)
        self.option_radius_ = self.option_scale * mean_nn
        known = self.novelty_._tree if self.novelty_ is not None else None
        self._tree: cKDTree = known if known is not None else cKDTree(X)
        self._y_codes = y_codes
        self._code_of = {a: i for i, a in enumerate(self.classes_)}

        labels: list[frozenset[Hashable]] = [frozenset([a]) for a in actions]
        base = self._fit_labels(X, y_codes, labels, seed)
        self.base_classifier_ = base["classifier"]
        self.base_thresholds_ = base["thresholds"]
        fit, train = base, y_codes
        if self.options and len(actions) > 1:
            fit, train, labels = self._option_passes(X, y_codes, labels, base, seed)

        # Every action keeps a label of its own, even one whose points all went into option
        # classes: a state outside the data's support may fall back to it (options_in_novel_states).
        labels = labels + [frozenset([a]) for a in actions if frozenset([a]) not in labels]
        self._singleton = {next(iter(s)): k for k, s in enumerate(labels) if len(s) == 1}
        self.labels_ = labels
        self.label_names_ = [
            str(getattr(next(iter(s)), "name", next(iter(s))))
            if len(s) == 1
            else option_name(s, actions)
            for s in labels
        ]
        self.classifier_ = fit["classifier"]
        self.thresholds_ = fit["thresholds"]
        self.train_labels_ = train
        self.misclassified_ = fit["misclassified"]
        self.training_confidence_ = fit["confidence"]
        self.training_boundary_ = fit["boundary"]
        clf = self.classifier_
        if isinstance(clf, GMMClassifier):
            self.boundary_label_ = clf.classes_[clf.component_class_].astype(np.intp)
        else:
            self.boundary_label_ = np.asarray(clf.classes_, dtype=np.intp)
        self.is_complete_ = bool(np.all(self.thresholds_ == 0))
        self.option_classes_ = [
            OptionClass.from_points(np.flatnonzero(train == k), y_list, actions)
            for k, s in enumerate(labels)
            if len(s) > 1
        ]
        self._option_of_label = {
            k: opt
            for k, opt in zip(
                [k for k, s in enumerate(labels) if len(s) > 1], self.option_classes_, strict=True
            )
        }
        # The action predict() gives for each label: an option class's most demonstrated action.
        self._label_action = [self._representative(k) for k in range(len(labels))]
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
        # OptionClass.choose draws with Generator.choice(n, p=p), which is cumsum, normalise,
        # one random() and searchsorted(side="right"); doing those steps here draws the same
        # action from the same stream in ~2 µs instead of ~25 µs of argument checking.
        self._option_cdf = {}
        for k, opt in self._option_of_label.items():
            p = np.fromiter(opt.weights.values(), dtype=np.float64, count=len(opt.weights))
            cdf = p.cumsum()
            cdf /= cdf[-1]
            self._option_cdf[k] = (list(opt.weights), cdf)

    def _representative(self, k: int) -> Hashable:
        if k in self._option_of_label:
            w = self._option_of_label[k].weights
            return max(w, key=w.__getitem__)
        return next(iter(self.labels_[k]))

    def _option_passes(
        self,
        X: NDArray[np.float64],
        y_codes: NDArray[np.intp],
        action_labels: list[frozenset[Hashable]],
        base: dict[str, Any],
        seed: int | None,
    ) -> tuple[dict[str, Any], NDArray[np.intp], list[frozenset[Hashable]]]:
        """Algorithm 1, repeated up to ``option_passes`` times or until nothing changes."""
        n_actions = len(action_labels)
        actions = [next(iter(s)) for s in action_labels]
        radius = self.option_radius_
        conflict = (
            conflict_mask(X, y_codes, radius)
            if self.option_members in ("conflict", "both")
            else None
        )
        separability = None
        if self.option_members == "inseparable":
            # The neighbourhoods of the last retrain's demonstrations, updated for this one's.
            cache = self._fit_cache
            geometry = neighbour_geometry(
                X, self.option_neighbours, 3.0 * radius, cache.geometry, table=cache.neighbours
            )
            cache.geometry = geometry
            separability = local_separability(
                X, y_codes, self.option_neighbours, 3.0 * radius, geometry=geometry
            )
        fit, train, labels = base, y_codes, action_labels
        previous: list[tuple[tuple[int, ...], frozenset[int]]] | None = None
        for _ in range(self.option_passes):
            low = fit["confidence"] <= fit["thresholds"][fit["boundary"]]
            if self.option_members == "low_confidence":
                members = low
            elif self.option_members == "conflict":
                members = conflict
            elif self.option_members == "both":
                members = low | conflict
            else:  # "inseparable": its own members, below
                members = low
            members = members | (train >= n_actions)
            if separability is not None:
                groups = inseparable_groups(
                    X,
                    y_codes,
                    separability,
                    alpha=float(self.option_alpha),
                    radius=radius,
                    ring=self.option_ring,
                    throughout=self.option_throughout,
                    min_size=self.option_min_size,
                    extra=train >= n_actions,
                    absorb=fit["misclassified"] if self.option_absorb else None,
                    split=bool(self.option_split),
                )
            else:
                groups = find_option_groups(X, y_codes, members, radius, self.option_min_size)
            if self.option_growth:
                groups = grow_groups(X, y_codes, groups, radius)
            key = sorted((tuple(g.tolist()), a) for g, a in groups)
            if key == previous or (not groups and previous is None):
                break
            previous = key
            train, labels = self._relabel(y_codes, groups, actions, n_actions)
            fit = self._fit_labels(X, train, labels, seed)
        return fit, train, labels

    @staticmethod
    def _relabel(
        y_codes: NDArray[np.intp],
        groups: list[tuple[NDArray[np.intp], frozenset[int]]],
        actions: list[Hashable],
        n_actions: int,
    ) -> tuple[NDArray[np.intp], list[frozenset[Hashable]]]:
        """Label indices with option classes (Algorithm 1, line 8), unused labels dropped."""
        train = y_codes.copy()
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
        X = _check_float_matrix(X, "X", self.n_features_in_)
        pred, conf, bnd = self._classify_with(self.classifier_, X)
        thr = self.thresholds_[bnd]
        if self.novelty_ is None:
            dist = np.full(X.shape[0], np.inf)
            novel = np.zeros(X.shape[0], dtype=bool)
        else:
            dist = self.novelty_.distance(X, exact=False)
            novel = self.novelty_.is_novel(dist)
            if not self.options_in_novel_states and self._option_of_label:
                swap = novel & np.isin(pred, list(self._option_of_label))
                if swap.any():
                    pred = pred.copy()
                    pred[swap] = self._base_label(X[swap])
        return Classification(pred, conf, bnd, thr, conf > thr, dist, novel)

    def predict(self, X: ArrayLike) -> NDArray:
        """The most likely action of each state (an option class's most demonstrated action).

        A batch summary: in an option class it is the class-wide most demonstrated action,
        whatever ``option_weights`` says, and in a novel state the classifier's. What the robot
        does, drawn as ``option_weights`` and ``novel_action`` say, is :meth:`decide`.
        """
        res = self.classify(X)
        out = np.empty(len(res.label), dtype=object)
        acts = self._label_action
        out[:] = [acts[k] for k in res.label]
        return out

    def decide(
        self,
        state: ArrayLike,
        *,
        previous_action: Hashable | None = None,
        rng: np.random.Generator | None = None,
    ) -> Decision:
        """Decide what to do in one state.

        Parameters
        ----------
        state : array-like of shape (n_features,)
        previous_action : hashable, optional
            The action this trial is committed to: the last one taken that binds (use
            :meth:`next_commitment` to keep it; with ``commit_actions=None`` it is simply the
            previous action). In an option class it is honoured as ``commit`` says.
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
        x1 = self._check_state(state)
        x = x1[None, :]
        d2: _Nearest | None = None
        # The single-state path: the classifier's ComponentTable, one query for the nearest
        # points (NoveltyTest.query, reused for the neighbour weights) and the option draw
        # done inline give decide() in
        # ~23 µs where the batch code on one row takes ~560 µs (benchmarks/run.py);
        # tests/test_fast_path.py checks that both give the same decisions.
        fast = fast_enabled() and self._label_of_code is not None
        if fast:
            code, c, b = self.classifier_._table.classify_one(x1)
            k = self._label_of_code[code]  # type: ignore[index]
        else:
            pred, conf, bnd = self._classify_with(self.classifier_, x)
            k, c, b = int(pred[0]), float(conf[0]), int(bnd[0])
        threshold = float(self.thresholds_[b])
        if self.novelty_ is None:
            distance, novel = float("inf"), False
        else:
            if fast:  # one query for the novelty test and the neighbour weights
                d2 = self.novelty_.query(x1, int(self.option_neighbours))
                distance = d2.distance
            else:
                distance = float(self.novelty_.distance(x)[0])
            novel = distance > self.novelty_.threshold
        if novel and not self.options_in_novel_states and k in self._option_of_label:
            k = self._base_label(x)[0]
        label = self.label_names_[k]
        if novel and self.novel_action == "neighbours":
            nearest = self._neighbour_choice(x1, d2)
            choices, label = nearest.actions, nearest.name
            action = self._choose_in_option(
                k, nearest, choices, previous_action, rng, False, x, True
            )
        else:
            choices = self.labels_[k]
            option = self._option_of_label.get(k)
            if option is None:
                action = next(iter(choices))
            else:
                action = self._choose_in_option(
                    k, option, choices, previous_action, rng, fast, x, d2=d2
                )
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

    def _binds(self, action: Hashable) -> bool:
        # The set is built once per fit (decide() asks several times per option decision);
        # an unfitted policy (next_commitment before fit) builds it on the spot.
        binding = getattr(self, "_binding", None)
        if binding is None or binding[0] is not self.commit_actions:
            ca = self.commit_actions
            binding = (ca, None if ca is None else frozenset(ca))
            self._binding = binding
        return binding[1] is None or action in binding[1]

    def next_commitment(self, commitment: Hashable | None, action: Hashable) -> Hashable | None:
        """The action a trial is committed to after taking ``action``.

        ``action`` if it binds (it is in ``commit_actions``, or ``commit_actions`` is ``None``),
        else the commitment before it: in the obstacle domain, a forward step after a left
        sidestep leaves the robot committed to the left. Pass the result as ``previous_action``
        to the next :meth:`decide`; start each trial from ``None``.

        Examples
        --------
        >>> p = ConfidencePolicy(commit_actions={"L", "R"})
        >>> p.next_commitment(None, "F"), p.next_commitment(None, "L"), p.next_commitment("L", "F")
        (None, 'L', 'L')
        """
        return action if self._binds(action) else commitment

    def _choose_in_option(
        self,
        k: int,
        option: OptionClass,
        choices: frozenset[Hashable],
        committed: Hashable | None,
        rng: np.random.Generator | None,
        fast: bool,
        x: NDArray[np.float64],
        weighted: bool = False,
        d2: _Nearest | None = None,
    ) -> Hashable:
        """The action taken in option class ``k``, honouring the commitment (see ``commit``).

        ``weighted``: ``option`` already carries the weights to draw with. ``d2``: the squared
        distances from ``x`` to every training point, when decide() has them.
        """
        rng = self.choice_rng_ if rng is None else rng
        if not weighted and self.option_weights == "local":
            option, fast = self._local_option(option, x), False
        elif not weighted and self.option_weights == "neighbours":
            option, fast = self._neighbour_option(option, x[0], d2), False
        rule = "keep" if self.commit is True else self.commit
        if rule and committed is not None and self._binds(committed):
            rivals = any(a != committed and self._binds(a) for a in choices)
            if committed in choices and (rule == "keep" or (rule == "hold" and rivals)):
                return committed
            if rule in ("no_reverse", "hold") and rivals:
                allowed = {a for a in choices if a == committed or not self._binds(a)}
                return option.choose(rng, allowed)
        if fast:
            acts, cdf = self._option_cdf[k]
            return acts[int(cdf.searchsorted(rng.random(), side="right"))]
        return option.choose(rng)

    def _base_label(self, X: NDArray[np.float64]) -> NDArray[np.intp]:
        """Index into ``labels_`` of the action the option-free classifier gives each row."""
        codes, _, _ = self._classify_with(self.base_classifier_, X)
        return np.array([self._singleton[self.classes_[c]] for c in codes], dtype=np.intp)

    def _neighbour_weights(
        self, x: NDArray[np.float64], d2: _Nearest | None = None
    ) -> NDArray[np.float64]:
        """Kernel-weighted share of each action (``classes_`` order) near the state ``x``.

        The ``option_neighbours`` nearest demonstrations, each weighted by a Gaussian kernel of
        its distance with the data's spacing ``spacing_`` (the mean nearest-neighbour distance)
        as bandwidth (a Nadaraya-Watson estimate of the teacher's choice at ``x``): a far
        demonstration counts for little, so where the data are sparse the nearest ones decide.
        The weights are taken relative to the nearest demonstration's, which keeps them finite
        however far ``x`` lies.

        ``d2``, decide()'s query for the novelty test (:meth:`NoveltyTest.query`), gives the
        same neighbours from the same scan or tree query, so there is no second one.
        """
        k = min(int(self.option_neighbours), self.n_samples_)
        if d2 is not None:
            dist, idx = d2.nearest()
            sq = dist**2
        else:
            dist, idx = self._tree.query(x, k=k)
            idx = np.atleast_1d(idx)
            sq = np.atleast_1d(dist) ** 2
        h2 = self.spacing_**2 if self.spacing_ > 0 else 1.0
        w = np.exp((sq.min() - sq) / (2.0 * h2))
        sums = np.bincount(self._y_codes[idx], weights=w, minlength=len(self.classes_))
        return sums / sums.sum()

    def _neighbour_choice(self, x: NDArray[np.float64], d2: _Nearest | None = None) -> OptionClass:
        """The actions of the nearest demonstrations to ``x``, with their kernel weights.

        An action whose share is under 1% (demonstrated only far beyond the nearest ones) is
        left out, so the choices name what the data near ``x`` show.
        """
        share = self._neighbour_weights(x, d2)
        keep = np.flatnonzero(share >= 0.01)
        acts = [self.classes_[i] for i in keep]
        weights = MappingProxyType(dict(zip(acts, share[keep] / share[keep].sum(), strict=True)))
        name = (
            str(getattr(acts[0], "name", acts[0]))
            if len(acts) == 1
            else option_name(acts, list(self.classes_))
        )
        return OptionClass(frozenset(acts), np.empty(0, dtype=np.intp), weights, name)

    def _neighbour_option(
        self, option: OptionClass, x: NDArray[np.float64], d2: _Nearest | None = None
    ) -> OptionClass:
        """``option`` with weights from the actions of the nearest demonstrations to ``x``."""
        share = self._neighbour_weights(x, d2)
        w = {a: float(share[self._code_of[a]]) for a in option.weights}
        total = sum(w.values())
        if not total > 0:
            return option
        # A plain dict: this option lives for one draw.
        weights = {a: v / total for a, v in w.items()}
        return OptionClass(option.actions, option.indices, weights, option.name)

    def _local_option(self, option: OptionClass, x: NDArray[np.float64]) -> OptionClass:
        """``option`` with weights from the option-free classifier's posterior at ``x``."""
        clf = self.base_classifier_
        if isinstance(clf, GMMClassifier):
            proba = clf._classify_codes(x)[0][0]
            codes = clf.classes_
        else:
            proba = clf.predict_proba(x)[0]
            codes = clf.classes_
        post = {self.classes_[int(c)]: float(p) for c, p in zip(codes, proba, strict=True)}
        w = {a: post.get(a, 0.0) for a in option.weights}
        total = sum(w.values())
        if not total > 0:
            return option
        weights = MappingProxyType({a: v / total for a, v in w.items()})
        return OptionClass(option.actions, option.indices, weights, option.name)
