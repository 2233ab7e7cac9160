"""Option classes: the choice between equivalent actions, learned from conflicting demonstrations.

Paper, section V, Algorithm 1::

    M <- PointsInLowConfidenceRegion(D)
    d <- MeanNearestNeighborDist(D)            (scaled by 1.5)
    C <- ConnectedComponents(M, d)
    for c in C:
        A <- ActionClasses(c)
        if Size(c) > 3 and Size(A) > 1: CreateClass(D, c, Option-A)
    UpdateClassifier(D); ResetClass(D)

An *option finder* runs this at every fit of :class:`~choicelfd.ConfidencePolicy`:
:class:`Algorithm1Options` is the paper's algorithm (with its ablation switches), and
:class:`InseparableOptions` the library's own method, which tests the paper's definition ("cannot
be separated") directly (:mod:`choicelfd.separability`). Labels are frozensets of actions: an
action label is a set of one, an option class ``O-A`` is the set ``A``.
"""

from __future__ import annotations

import contextvars
from collections.abc import Callable, Hashable, Iterable, Mapping, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from itertools import chain
from numbers import Integral, Real
from types import MappingProxyType
from typing import Any, ClassVar

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree
from sklearn.base import BaseEstimator
from sklearn.utils._param_validation import StrOptions

from choicelfd._params import Number
from choicelfd.choice_regions import (
    choice_groups,
    coincident_radius,
    confirm_pairs,
    discrete_states,
    out_of_bag_votes,
)
from choicelfd.classifiers._cache import FitCache
from choicelfd.classifiers._fast import fast_enabled
from choicelfd.classifiers.adapter import (
    classify_training_labels,
    policy_classifier,
)
from choicelfd.classifiers.gmm import GMMClassifier
from choicelfd.classifiers.held_out import held_out_labels
from choicelfd.confidence import compatibility_matrix
from choicelfd.separability import (
    SplitMemo,
    inseparable_groups,
    local_separability,
    neighbour_geometry,
)
from choicelfd.thresholds import PaperThresholds, ThresholdRule

__all__ = [
    "Algorithm1Options",
    "InseparableOptions",
    "LabelFit",
    "OptionClass",
    "OptionFinder",
    "action_name",
    "conflict_mask",
    "find_option_groups",
    "grow_groups",
    "option_name",
    "radius_components",
    "relabel",
    "weighted_draw",
]

Groups = list[tuple[NDArray[np.intp], frozenset[int]]]
Codes = NDArray[np.intp]
Points = NDArray[np.float64]


def action_name(action: Hashable, names: Mapping[Hashable, str] | None = None) -> str:
    """An action as text: its name in ``names``, an enum member's ``name``, or ``str``."""
    if names is not None and action in names:
        return str(names[action])
    return str(getattr(action, "name", action))


def option_name(
    actions: Iterable[Hashable],
    order: Sequence[Hashable] | None = None,
    names: Mapping[Hashable, str] | None = None,
) -> str:
    """The paper's name of an option class: ``O-`` and its actions, e.g. ``O-FL``.

    Actions are written by :func:`action_name` (their name in ``names``, an ``enum`` member's
    ``name``, or ``str``), in ``order`` when given; single-character names are joined directly
    (``O-FLR``), longer ones with ``|`` (``O-DOWN|RIGHT``), and actions without a name that are
    not strings in braces (``O-{1,2}``).
    """
    acts = list(actions)
    if order is not None:
        rank = {a: i for i, a in enumerate(order)}
        acts.sort(key=lambda a: rank.get(a, len(rank)))
    texts = [action_name(a, names) for a in acts]
    named = names if names is not None else {}
    if not all(a in named or isinstance(getattr(a, "name", a), str) for a in acts):
        return "O-{" + ",".join(texts) + "}"
    sep = "" if all(len(n) == 1 for n in texts) else "|"
    return "O-" + sep.join(texts)


def label_name(
    label: frozenset[Hashable],
    order: Sequence[Hashable],
    names: Mapping[Hashable, str] | None = None,
) -> str:
    """The name of a policy label: its action's for a set of one, else :func:`option_name`."""
    if len(label) == 1:
        return action_name(next(iter(label)), names)
    return option_name(label, order, names)


def weighted_draw(
    rng: np.random.Generator,
    weights: Mapping[Hashable, float],
    among: frozenset[Hashable] | set[Hashable] | None = None,
) -> Hashable:
    """One action of ``weights``, drawn with probability proportional to its weight.

    The one weighted draw of the package: every choice among an option's actions goes through
    it, with one ``rng.random()`` a draw. ``among`` restricts the draw to some of the actions
    (their weights renormalised, or equal when none of them has any); when it leaves none, all
    are drawn from.

    Examples
    --------
    >>> rng = np.random.default_rng(0)
    >>> draws = [weighted_draw(rng, {"L": 0.75, "R": 0.25}) for _ in range(1000)]
    >>> 0.7 < draws.count("L") / 1000 < 0.8
    True
    >>> weighted_draw(rng, {"L": 0.75, "R": 0.25}, among={"R"})
    'R'
    """
    acts = list(weights)
    if among is not None and any(a in among for a in acts):
        acts = [a for a in acts if a in among]
    p = [float(weights[a]) for a in acts]
    total = sum(p)
    if not total > 0:
        p, total = [1.0] * len(acts), float(len(acts))
    cdf, run = [], 0.0
    for w in p:
        run += w / total
        cdf.append(run)
    u = rng.random()
    last = cdf[-1]
    return acts[sum(c / last <= u for c in cdf)]


@dataclass(frozen=True, eq=False)
class OptionClass:
    """A region where several actions were demonstrated and any of them may be taken.

    Attributes
    ----------
    actions : frozenset
        The actions among which the robot chooses (``A`` of ``O-A``).
    indices : ndarray of int
        The training points relabelled into this class (read-only).
    weights : Mapping
        Probability of choosing each action: its share of the class's demonstrated points
        (paper, section V: "more frequently demonstrated actions are more likely to be selected").
    name : str
        ``O-`` followed by the actions, e.g. ``O-LR``.
    """

    actions: frozenset[Hashable]
    indices: NDArray[np.intp]
    weights: Mapping[Hashable, float]
    name: str

    @classmethod
    def from_points(
        cls,
        indices: ArrayLike,
        point_actions: Sequence[Hashable] | NDArray,
        order: Sequence[Hashable] | None = None,
        names: Mapping[Hashable, str] | None = None,
    ) -> OptionClass:
        """Build the class of the points ``indices``, whose demonstrated actions are given
        (named as :func:`option_name` names them)."""
        idx = np.array(sorted(np.asarray(indices, dtype=np.intp).tolist()), dtype=np.intp)
        idx.setflags(write=False)
        acts = [point_actions[i] for i in idx]
        counts: dict[Hashable, int] = {}
        for a in acts:
            counts[a] = counts.get(a, 0) + 1
        if order is not None:
            rank = {a: i for i, a in enumerate(order)}
            counts = dict(sorted(counts.items(), key=lambda kv: rank.get(kv[0], len(rank))))
        total = sum(counts.values())
        weights = MappingProxyType({a: c / total for a, c in counts.items()})
        return cls(frozenset(counts), idx, weights, option_name(counts, order, names))

    def choose(
        self,
        rng: np.random.Generator,
        among: frozenset[Hashable] | set[Hashable] | None = None,
    ) -> Hashable:
        """Draw one action, with probability proportional to how often it was demonstrated
        (:func:`weighted_draw` of :attr:`weights`, restricted to ``among`` when given)."""
        return weighted_draw(rng, self.weights, among)

    def __reduce__(self) -> tuple[Any, ...]:
        # A mappingproxy does not pickle: the weights travel as a dict and are wrapped again, so
        # fitted policies pickle, deepcopy and joblib-dump.
        proxy = isinstance(self.weights, MappingProxyType)
        writeable = bool(self.indices.flags.writeable)
        state = (self.actions, self.indices, writeable, dict(self.weights), self.name, proxy)
        return (_restore_option, state)

    def __repr__(self) -> str:
        w = ", ".join(f"{getattr(a, 'name', a)}: {p:.2f}" for a, p in self.weights.items())
        return f"OptionClass({self.name}, {len(self.indices)} points, weights={{{w}}})"


def _restore_option(
    actions: frozenset[Hashable],
    indices: NDArray[np.intp],
    writeable: bool,
    weights: dict[Hashable, float],
    name: str,
    proxy: bool,
) -> OptionClass:
    idx = np.array(indices, dtype=np.intp)
    idx.setflags(write=writeable)
    return OptionClass(actions, idx, MappingProxyType(weights) if proxy else weights, name)


def _pairs_within(X: NDArray[np.float64], radius: float) -> NDArray[np.intp]:
    """All index pairs (i < j) of rows of ``X`` at Euclidean distance at most ``radius``."""
    if X.shape[0] < 2:
        return np.empty((0, 2), dtype=np.intp)
    return cKDTree(X).query_pairs(radius, output_type="ndarray")


def radius_components(
    X: ArrayLike, radius: float, mask: ArrayLike | None = None
) -> list[NDArray[np.intp]]:
    """Connected components of the points of ``X`` (those in ``mask``) linked within ``radius``.

    Algorithm 1, line 4: "points that form connected components with a maximum distance d
    between points". Returns the members of each component as indices into ``X``, the
    components ordered by their smallest index.
    """
    X = np.asarray(X, dtype=np.float64)
    sel = np.arange(X.shape[0]) if mask is None else np.flatnonzero(np.asarray(mask, dtype=bool))
    if sel.size == 0:
        return []
    pairs = _pairs_within(X[sel], radius)
    n = sel.size
    graph = coo_matrix(
        (np.ones(len(pairs), dtype=np.int8), (pairs[:, 0], pairs[:, 1])), shape=(n, n)
    )
    _, comp = connected_components(graph, directed=False)
    order = np.argsort(comp, kind="stable")
    splits = np.flatnonzero(np.diff(comp[order])) + 1
    groups = [sel[g] for g in np.split(order, splits)]
    groups.sort(key=lambda g: int(g.min()))
    return groups


def conflict_mask(X: ArrayLike, codes: ArrayLike, radius: float) -> NDArray[np.bool_]:
    """Points with a neighbour within ``radius`` demonstrated with a different action.

    The "local conflict" membership rule, a variant of Algorithm 1's low-confidence set.
    """
    X = np.asarray(X, dtype=np.float64)
    codes = np.asarray(codes)
    out = np.zeros(X.shape[0], dtype=bool)
    pairs = _pairs_within(X, radius)
    if len(pairs):
        differ = codes[pairs[:, 0]] != codes[pairs[:, 1]]
        out[pairs[differ, 0]] = True
        out[pairs[differ, 1]] = True
    return out


def find_option_groups(
    X: ArrayLike,
    codes: ArrayLike,
    candidates: ArrayLike,
    radius: float,
    min_size: int = 3,
) -> list[tuple[NDArray[np.intp], frozenset[int]]]:
    """Algorithm 1, lines 4-8: components of the candidate points that become option classes.

    Parameters
    ----------
    X : array-like of shape (n_samples, n_features)
    codes : array-like of int, shape (n_samples,)
        The action each point was demonstrated with (as an integer code).
    candidates : array-like of bool, shape (n_samples,)
        The set ``M`` (low-confidence points, or a variant's members).
    radius : float
        Linking distance of the connected components.
    min_size : int, default=3
        A component needs *more than* ``min_size`` points ("Size(c) > 3").

    Returns
    -------
    list of (indices, actions)
        For each qualifying component, its points and the set of action codes among them.
    """
    codes = np.asarray(codes)
    groups = []
    for comp in radius_components(X, radius, candidates):
        acts = frozenset(int(a) for a in np.unique(codes[comp]))
        if comp.size > min_size and len(acts) > 1:
            groups.append((comp, acts))
    return groups


def grow_groups(
    X: ArrayLike,
    codes: ArrayLike,
    groups: list[tuple[NDArray[np.intp], frozenset[int]]],
    radius: float,
) -> list[tuple[NDArray[np.intp], frozenset[int]]]:
    """Grow each option group through its neighbourhood (a variant, off by default).

    A point joins a group when it lies within ``radius`` of a member and was demonstrated with
    one of the group's actions; repeated until nothing joins. A point claimed by two groups
    stays with the first. This covers more of a conflict region than the literal algorithm, at
    the risk of spreading into ground where only one of the actions is right (ALGORITHM.md,
    section 4 measures it).
    """
    X = np.asarray(X, dtype=np.float64)
    codes = np.asarray(codes)
    if not groups:
        return groups
    tree = cKDTree(X)
    owner = np.full(X.shape[0], -1)
    for g, (idx, _) in enumerate(groups):
        owner[idx[owner[idx] < 0]] = g
    out = []
    for g, (_, acts) in enumerate(groups):
        allowed = np.isin(codes, list(acts))
        frontier = np.flatnonzero(owner == g)
        while frontier.size:
            lists = tree.query_ball_point(X[frontier], radius)
            near = np.unique(np.fromiter(chain.from_iterable(lists), dtype=np.intp))
            new = near[(owner[near] < 0) & allowed[near]]
            owner[new] = g
            frontier = new
        out.append((np.flatnonzero(owner == g), acts))
    return out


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


class OptionFinder(BaseEstimator):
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
        (:func:`~choicelfd.separability.nearest_neighbours`)."""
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


class Algorithm1Options(OptionFinder):
    """The paper's Algorithm 1: components of the low-confidence points become option classes.

    Parameters
    ----------
    scale : float, default=1.5
        Linking radius in mean nearest-neighbour distances (paper, section V: "scaling ... by
        1.5 provides a good balance").
    members : {"low_confidence", "conflict", "both"}, default="low_confidence"
        The candidate points: the low-confidence set (the paper), the points with a differently
        labelled neighbour within the radius (:func:`conflict_mask`), or either.
    passes : int, default=1
        Passes per fit; a later pass keeps the earlier option points as candidates.
    growth : bool, default=False
        Grow each option class through neighbouring points of its actions (:func:`grow_groups`).
    min_size : int, default=3
        A component becomes an option class when it has *more than* this many points.
    """

    _parameter_constraints: ClassVar[dict[str, list[Any]]] = {
        **OptionFinder._parameter_constraints,
        "members": [StrOptions({"low_confidence", "conflict", "both"})],
        "growth": ["boolean"],
    }

    def __init__(
        self,
        scale: float = 1.5,
        *,
        members: str = "low_confidence",
        passes: int = 1,
        growth: bool = False,
        min_size: int = 3,
    ) -> None:
        self.scale = scale
        self.members = members
        self.passes = passes
        self.growth = growth
        self.min_size = min_size

    def _one_pass(self, fit_data: FitData) -> OnePass:
        X, codes, radius = fit_data.X, fit_data.codes, fit_data.radius
        conflict = conflict_mask(X, codes, radius) if self.members != "low_confidence" else None

        def one_pass(earlier: NDArray[np.bool_], fit: LabelFit) -> Groups:
            if conflict is None:
                members = fit.low_confidence
            elif self.members == "conflict":
                members = conflict
            else:
                members = fit.low_confidence | conflict
            groups = find_option_groups(X, codes, members | earlier, radius, self.min_size)
            return grow_groups(X, codes, groups, radius) if self.growth else groups

        return one_pass


#: The evidence each value of ``InseparableOptions(confirm=)`` asks of an option's pairs.
_CONFIRM: dict[str | None, frozenset[str]] = {
    None: frozenset(),
    "forest": frozenset({"forest"}),
    "coincide": frozenset({"coincide"}),
    "both": frozenset({"forest", "coincide"}),
}


def _same_place(X: Points, trials: NDArray[Any] | None) -> float | None:
    """The radius of "another trial showed it at the same place": 0 (the same state) where
    states are discrete, half a trial's typical step where they are continuous; ``None``
    (no test) without two trials, as only another trial can show the other action there."""
    if trials is None or np.unique(trials).size < 2:
        return None
    return 0.0 if discrete_states(X) else coincident_radius(X, trials)


#: Level at which a confirmation refuses a pair the local test found inseparable: the burden of
#: proof is on the rule, so a real choice is refused only on strong evidence (a sharp rule's
#: p-values are far smaller).
_CONFIRM_ALPHA = 0.01


class InseparableOptions(OptionFinder):
    """Option classes where the demonstrations are not separable (:mod:`choicelfd.separability`).

    A point belongs to an option region when a leave-one-out nearest-neighbour classifier over
    its ``k`` nearest demonstrations agrees with their labels no better than chance.

    Parameters
    ----------
    k : int, default=12
        Neighbourhood size of the test.
    alpha : float, default=0.05
        Level of the test: a neighbourhood whose agreement beats chance with p-value at most
        ``alpha`` is separable.
    throughout : float or None, default=0.5
        An option keeps an action only if it occurs among the nearest demonstrations of at
        least this share of its points; ``None`` keeps every action.
    ring : bool, default=True
        Add once the conflicting points at the region's rim that carry one of its actions.
    absorb : bool, default=True
        Points the classifier misclassifies join an inseparable region they touch.
    split : bool, default=True
        A point stays in an option only while its conflict is the option's own; the rest of
        the region is grouped and tested again (:func:`~choicelfd.separability.split_region`).
    scale : float, default=1.5
        Linking radius (for the ring) in mean nearest-neighbour distances.
    reach : float, default=3.0
        Only demonstrations within ``reach`` linking radii count as a point's neighbours, so
        that in sparse data a neighbourhood stays local.
    passes : int, default=1
        Passes per fit, as in :class:`Algorithm1Options`.
    min_size : int, default=3
        An option class needs *more than* this many points.
    confirm : {"forest", "coincide", "both"} or None, default="both"
        What else each pair of an option's actions must show
        (:func:`~choicelfd.choice_regions.confirm_pairs`; a pair is refused at level 0.01, so
        that a choice the local test found falls only to strong evidence). ``"forest"``: a
        10-tree random forest's out-of-bag predictions
        (:func:`~choicelfd.choice_regions.out_of_bag_votes`) name a point's action no more often
        than the majority share (else a rule decides there, not the teacher's choice).
        ``"coincide"``: when the fit is given two trials or more (``groups``, as the learner
        passes them), more than ``min_size`` of its points have the other action shown by
        another trial at the same place: the same state where the states are discrete
        (:func:`~choicelfd.choice_regions.discrete_states`: a grid, one-hot codes), else within
        half a trial's typical step (:func:`~choicelfd.choice_regions.coincident_radius`).
        ``"both"``: both. ``None``: the local test alone.
    corrections : bool, default=True
        When the fit says which action each demonstration corrected (``corrects``, as the
        learner passes it), a pair is also refused where the teacher corrected one of its
        actions into the other on more than ``min_size`` of its points: a teacher who rejects
        an action in a state says it is not right there, which is what an option class claims
        it is. A teacher who accepts every right action (a lenient one) corrects neither
        action of a real choice.
    refute : bool, default=True
        A correction refutes the action it rejected at its place (within the policy's
        same-place radius, ``place_radius_``): the policy never offers that action there,
        whatever option class the state falls in. One correction is enough.
    """

    _parameter_constraints: ClassVar[dict[str, list[Any]]] = {
        **OptionFinder._parameter_constraints,
        "confirm": [StrOptions(set(_CONFIRM) - {None}), None],
        "k": [Number(Integral, 3, None, closed="left")],
        "alpha": [Number(Real, 0, 1, closed="neither")],
        "throughout": [Number(Real, 0, 1, closed="both"), None],
        "ring": ["boolean"],
        "absorb": ["boolean"],
        "split": ["boolean"],
        "reach": [Number(Real, 0, None, closed="neither")],
        "corrections": ["boolean"],
        "refute": ["boolean"],
    }

    def __init__(
        self,
        k: int = 12,
        alpha: float = 0.05,
        throughout: float | None = 0.5,
        *,
        ring: bool = True,
        absorb: bool = True,
        split: bool = True,
        scale: float = 1.5,
        reach: float = 3.0,
        passes: int = 1,
        min_size: int = 3,
        confirm: str | None = "both",
        corrections: bool = True,
        refute: bool = True,
    ) -> None:
        self.k = k
        self.alpha = alpha
        self.throughout = throughout
        self.ring = ring
        self.absorb = absorb
        self.split = split
        self.scale = scale
        self.reach = reach
        self.passes = passes
        self.min_size = min_size
        self.confirm = confirm
        self.corrections = corrections
        self.refute = refute

    def neighbours(self) -> int:
        return int(self.k)

    def refutes(self) -> bool:
        return bool(self.refute)

    def prepare(
        self, X: Points, codes: Codes, *, seed: int | None = 0, cache: FitCache | None = None
    ) -> None:
        """Grow the confirmation's out-of-bag forest in a thread beside the option-free fit.

        Only with a cache whose last fit read the forest (a retrain that will most likely
        read it again) and from ``_PREFETCH_FROM`` point-features: scikit-learn grows a tree
        without the GIL, so the forest and the mixtures' EM share the machine's cores. The
        votes are the same (:func:`~choicelfd.choice_regions.out_of_bag_votes` of the same
        arguments); a fit that finds no candidate leaves them unread.
        """
        if cache is None:
            return
        wanted, cache.read_votes = cache.read_votes, False
        if not wanted or X.size < _PREFETCH_FROM or "forest" not in _CONFIRM[self.confirm]:
            return
        if not fast_enabled():  # the straightforward build computes it where it reads it
            return
        # A pool of its own each time (shut down at once: its thread ends with the forest),
        # so that a process forked from this one never inherits a pool whose thread it lacks;
        # the forest runs in this context (a new thread would start from a fresh one).
        pool = ThreadPoolExecutor(1, thread_name_prefix="choicelfd-forest")
        try:
            context = contextvars.copy_context()
            future = pool.submit(context.run, out_of_bag_votes, X, codes, seed=seed)
        finally:
            pool.shutdown(wait=False)
        cache.pending_votes = (X, codes, seed, future)

    def _one_pass(self, fit_data: FitData) -> OnePass:
        X, codes, radius, cache = fit_data.X, fit_data.codes, fit_data.radius, fit_data.cache
        seed, trials = fit_data.seed, fit_data.trials
        corrects = fit_data.corrects if self.corrections else None
        # The neighbourhoods of the last retrain's demonstrations, updated for this one's, read
        # from the cache's nearest-neighbour table when the policy keeps one for this k.
        reach = self.reach * radius
        previous = None if cache is None else cache.geometry
        table = None if cache is None else cache.neighbours
        geometry = neighbour_geometry(X, self.k, reach, previous, table=table)
        if cache is not None:
            cache.geometry = geometry
        separability = local_separability(X, codes, self.k, reach, geometry=geometry)
        # The regions' splits, found again where a region reads what it read last retrain.
        split_memo = SplitMemo(None if cache is None else cache.split_memo)
        if cache is not None:
            cache.split_memo = split_memo
        # The evidence the confirmation reads depends on the fit's data only: gathered once,
        # at the first pass that finds candidates, for every pass.
        gathered: list[tuple[NDArray[np.float64] | None, float | None]] = []

        def confirmed(groups: Groups) -> Groups:
            if (self.confirm is None and corrects is None) or not groups:
                return groups
            if not gathered:
                evidence = _CONFIRM[self.confirm]
                gathered.append(
                    (
                        _votes(X, codes, seed, cache) if "forest" in evidence else None,
                        _same_place(X, trials) if "coincide" in evidence else None,
                    )
                )
            votes, same_place = gathered[0]
            return confirm_pairs(
                X,
                codes,
                groups,
                votes=votes,
                core=separability.mixed,
                trials=trials,
                radius=same_place,
                corrects=corrects,
                alpha=_CONFIRM_ALPHA,
                min_size=self.min_size,
            )

        def one_pass(earlier: NDArray[np.bool_], fit: LabelFit) -> Groups:
            return confirmed(
                inseparable_groups(
                    X,
                    codes,
                    separability,
                    alpha=float(self.alpha),
                    radius=radius,
                    ring=self.ring,
                    throughout=self.throughout,
                    min_size=self.min_size,
                    extra=earlier,
                    absorb=fit.misclassified if self.absorb else None,
                    split=bool(self.split),
                    split_memo=split_memo,
                )
            )

        return one_pass


#: Point-features (demonstrations x features) from which InseparableOptions.prepare grows the
#: forest beside the option-free fit (below, a thread costs more than the forest).
_PREFETCH_FROM = 8192


def _votes(X: Points, codes: Codes, seed: int | None, cache: FitCache | None) -> NDArray:
    """The out-of-bag votes of ``X``, ``codes``: the ones ``prepare`` started for these very
    arrays, else computed here."""
    if cache is None:
        return out_of_bag_votes(X, codes, seed=seed)
    cache.read_votes = True
    pending, cache.pending_votes = cache.pending_votes, None
    if pending is not None:
        px, pcodes, pseed, future = pending
        if px is X and pcodes is codes and pseed == seed:
            return future.result()
    return out_of_bag_votes(X, codes, seed=seed)


def action_shares(
    labels: Sequence[frozenset[Hashable]],
    option_of_label: Mapping[int, OptionClass],
    actions: Sequence[Hashable],
) -> NDArray[np.float64]:
    """``(n_labels, n_actions)``: each label's probability spread over the actions.

    An action's label puts all of it on the action; an option class splits it by its choice
    weights (rows sum to 1).
    """
    code_of = {a: i for i, a in enumerate(actions)}
    spread = np.zeros((len(labels), len(actions)))
    for k, members in enumerate(labels):
        option = option_of_label.get(k)
        if option is None:
            spread[k, code_of[next(iter(members))]] = 1.0
        else:
            for a, w in option.weights.items():
                spread[k, code_of[a]] = w
            spread[k] /= spread[k].sum()
    return spread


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
        clf.fit(X, train, fit_cache=cache, label_names=names)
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


class ChoiceOptions(OptionFinder):
    """Option classes where the teacher chose: conflicts without a gradient, shown across trials.

    An alternative to :class:`InseparableOptions` that tests a whole region for a gradient
    (:func:`~choicelfd.choice_regions.choice_groups`, then
    :func:`~choicelfd.choice_regions.confirm_pairs`); its measured trade-off is in the docs
    ("Honest confidence"):

    1. *Conflict points*: a point whose nearest demonstrations (the ``k // 3`` nearest, within
       ``2 * scale`` mean nearest-neighbour distances) hold another action.
    2. *Regions*: connected components of the conflict points through those neighbours.
    3. *Pairs*: two actions of a region are a choice when there are enough of their points to
       have seen a rule (the majority share to the power of their number at most ``alpha``:
       otherwise the robot keeps asking, which brings the data that decide) and a logistic
       regression finds no gradient of their shares across their conflict (a rule's boundary
       blurred by noise has one; a likelihood-ratio test at level ``alpha``).
    4. *Evidence of the teacher's choice*: with ``coincide``, when the fit is given two trials
       or more, more than ``min_size`` of a pair's points have the other action shown at the
       same place by another trial (the same state where states are discrete, else within half
       a trial's typical step). With ``corrections``, a pair is refused where the teacher
       corrected one of its actions into the other on more than ``min_size`` of its points.
       With ``refute``, a correction refutes the action it rejected at its place: the policy
       never offers it there (:meth:`refutes`).
    5. Every maximal set of pairwise chosen actions is an option class over the region's points
       of those actions.

    Parameters
    ----------
    k : int, default=12
        Neighbourhood size; the conflict test reads the ``k // 3`` nearest.
    alpha : float, default=0.05
        Level of the gradient test and of the enough-points rule.
    degree : {1, 2}, default=1
        The gradient test's logistic regression: linear, or with the quadratic terms.
    scale : float, default=1.5
        Neighbours farther than ``2 * scale`` mean nearest-neighbour distances do not count.
    passes : int, default=1
    min_size : int, default=3
        An option class needs *more than* this many points.
    coincide : bool, default=True
        Ask that each pair be shown at the same place by two trials (step 4).
    local_pairs : bool, default=True
        Test each pair on its own conflict only (the points of one with the other among their
        nearest demonstrations), so that one region with two conflicts (F or L on one side, F or
        R on the other) becomes two options instead of none.
    corrections : bool, default=True
        Read the teacher's corrections as evidence against a pair (step 4).
    refute : bool, default=True
        A correction refutes the action it rejected at its place: the policy never offers it
        there (step 4).
    """

    _parameter_constraints: ClassVar[dict[str, list[Any]]] = {
        **OptionFinder._parameter_constraints,
        "k": [Number(Integral, 3, None, closed="left")],
        "alpha": [Number(Real, 0, 1, closed="neither")],
        "degree": [Number(Integral, 1, 2, closed="both")],
        "coincide": ["boolean"],
        "local_pairs": ["boolean"],
        "corrections": ["boolean"],
        "refute": ["boolean"],
    }

    def __init__(
        self,
        k: int = 12,
        alpha: float = 0.05,
        *,
        degree: int = 1,
        scale: float = 1.5,
        passes: int = 1,
        min_size: int = 3,
        coincide: bool = True,
        local_pairs: bool = True,
        corrections: bool = True,
        refute: bool = True,
    ) -> None:
        self.corrections = corrections
        self.refute = refute
        self.k = k
        self.alpha = alpha
        self.degree = degree
        self.scale = scale
        self.passes = passes
        self.min_size = min_size
        self.coincide = coincide
        self.local_pairs = local_pairs

    def _one_pass(self, fit_data: FitData) -> OnePass:
        X, codes, trials = fit_data.X, fit_data.codes, fit_data.trials
        corrects = fit_data.corrects if self.corrections else None
        same = _same_place(X, trials) if self.coincide else None
        groups = choice_groups(
            X,
            codes,
            k=self.k,
            alpha=float(self.alpha),
            degree=int(self.degree),
            min_size=self.min_size,
            link_scale=self.scale * 2,
            local_pairs=self.local_pairs,
        )
        if groups and (same is not None or corrects is not None):
            groups = confirm_pairs(
                X,
                codes,
                groups,
                trials=trials,
                radius=same,
                corrects=corrects,
                alpha=_CONFIRM_ALPHA,
                min_size=self.min_size,
            )

        def one_pass(earlier: NDArray[np.bool_], fit: LabelFit) -> Groups:
            return groups

        return one_pass

    def refutes(self) -> bool:
        return bool(self.refute)
