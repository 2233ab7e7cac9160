"""The paper's Algorithm 1: components of the low-confidence points become option classes."""

from __future__ import annotations

from itertools import chain
from typing import Any, ClassVar

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree
from sklearn.utils._param_validation import StrOptions

from choicelfd.options.finder import FitData, Groups, LabelFit, OnePass, OptionFinder

__all__ = [
    "Algorithm1Options",
    "conflict_mask",
    "find_option_groups",
    "grow_groups",
    "radius_components",
]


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
