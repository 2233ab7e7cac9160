"""Option classes: the choice between equivalent actions, learned from conflicting demonstrations.

Paper, section V, Algorithm 1::

    M <- PointsInLowConfidenceRegion(D)
    d <- MeanNearestNeighborDist(D)            (scaled by 1.5)
    C <- ConnectedComponents(M, d)
    for c in C:
        A <- ActionClasses(c)
        if Size(c) > 3 and Size(A) > 1: CreateClass(D, c, Option-A)
    UpdateClassifier(D); ResetClass(D)

This module holds the pure pieces (components, membership rules, growth, the biased choice);
:class:`~choicelfd.ConfidencePolicy` runs them at every retrain. Labels are frozensets of actions:
an action label is a set of one, an option class ``O-A`` is the set ``A``.
"""

from __future__ import annotations

from collections.abc import Hashable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from itertools import chain
from types import MappingProxyType

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

__all__ = [
    "OptionClass",
    "conflict_mask",
    "find_option_groups",
    "grow_groups",
    "option_name",
    "radius_components",
]

MEMBER_RULES = ("low_confidence", "conflict", "both", "inseparable")


def option_name(actions: Iterable[Hashable], order: Sequence[Hashable] | None = None) -> str:
    """The paper's name of an option class: ``O-`` and its actions, e.g. ``O-FL``.

    Actions are written by their ``name`` (an ``enum`` member) or ``str``, in ``order`` when
    given; single-character names are joined directly (``O-FLR``), longer ones with ``|``.
    """
    acts = list(actions)
    if order is not None:
        rank = {a: i for i, a in enumerate(order)}
        acts.sort(key=lambda a: rank.get(a, len(rank)))
    names = [str(getattr(a, "name", a)) for a in acts]
    sep = "" if all(len(n) == 1 for n in names) else "|"
    return "O-" + sep.join(names)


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
    ) -> OptionClass:
        """Build the class of the points ``indices``, whose demonstrated actions are given."""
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
        return cls(frozenset(counts), idx, weights, option_name(counts, order))

    def choose(
        self, rng: np.random.Generator, among: frozenset[Hashable] | set[Hashable] | None = None
    ) -> Hashable:
        """Draw one action, with probability proportional to how often it was demonstrated.

        ``among`` restricts the draw to some of the class's actions (their weights renormalised,
        or equal when none of them has any); when it leaves none, all are drawn from.
        """
        acts = list(self.weights)
        if among is not None and any(a in among for a in acts):
            acts = [a for a in acts if a in among]
        p = [float(self.weights[a]) for a in acts]
        total = sum(p)
        if not total > 0:
            p, total = [1.0] * len(acts), float(len(acts))
        # ``rng.choice(len(acts), p=p / total)``, step by step: the same sequential cumulative
        # sum, the same single ``rng.random()`` and the same search (side="right"), so the same
        # draw to the bit (tested), in plain floats: 1.5 µs where ``choice`` takes 7 (its checks
        # on ``p`` dominate one draw of a few actions).
        cdf, run = [], 0.0
        for w in p:
            run += w / total
            cdf.append(run)
        u = rng.random()
        last = cdf[-1]
        return acts[sum(c / last <= u for c in cdf)]

    def __repr__(self) -> str:
        w = ", ".join(f"{getattr(a, 'name', a)}: {p:.2f}" for a, p in self.weights.items())
        return f"OptionClass({self.name}, {len(self.indices)} points, weights={{{w}}})"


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
