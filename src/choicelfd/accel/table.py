"""The nearest-neighbour table of the demonstrations, kept from one retrain to the next.

A policy reads each demonstration's nearest demonstrations several times per fit (the spacing,
the novelty radius, the option finder's neighbourhoods, the pairs within a radius). A learner
retrains after every demonstration; :func:`nearest_neighbours` updates the last retrain's table
for the one appended demonstration (one scan of its distances) instead of querying every point
again.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial import cKDTree

from choicelfd.accel.allpoints import brute_kneighbors, brute_pairs
from choicelfd.accel.neighbours import auto_algorithm

__all__ = ["NeighbourTable", "nearest_neighbours"]


def _row_squares(diff: NDArray[np.float64]) -> NDArray[np.float64]:
    """Each row's sum of squares."""
    return np.einsum("ij,ij->i", diff, diff)


# Pairs within a radius are kept for a radius a little larger than asked, so that the next
# retrain's radius (the data's spacing moves with every demonstration) is usually still covered.
_PAIRS_SLACK = 1.05
_PAIRS_MAX_SLACK = 1.25


@dataclass(frozen=True, eq=False)
class NeighbourTable:
    """Each demonstration's ``k + 1`` nearest demonstrations, kept up to date point by point.

    The result of ``cKDTree(X).query(X, k + 1)`` (itself first), computed once and then
    updated for each demonstration appended to ``X`` (:func:`nearest_neighbours`): the new
    point's distances to all others are one scan, and it enters only the rows whose
    ``k + 1``-th neighbour is farther than it (the same neighbours, the distances to rounding).
    The one column more than ``k`` tells whether the ``k``-th neighbour ties with the next one.

    Attributes
    ----------
    X : ndarray of shape (n_samples, n_features)
    k : int
        Neighbours asked for (the point itself included); rows hold ``min(k + 1, n_samples)``.
    neighbours : ndarray of int, shape (n_samples, min(k + 1, n_samples))
    distances : ndarray of shape (n_samples, min(k + 1, n_samples))
    ties : bool
        Two of a row's distances are equal: the order of those neighbours is the tree's, and
        the next update recomputes the whole (the order a new tree gives may differ).
    tree : cKDTree or None
        The tree the table was computed with, when it was computed whole by the KD-tree.
    algorithm : {"kd_tree", "brute"}
        The route of the whole computations, this table's and :meth:`pairs_within`'s
        (:func:`~choicelfd.accel.neighbours.auto_algorithm`, ``table``).
    """

    X: NDArray[np.float64]
    k: int
    neighbours: NDArray[np.intp]
    distances: NDArray[np.float64]
    ties: bool
    tree: cKDTree | None = None
    algorithm: str = "kd_tree"
    _pairs: dict[str, Any] = field(default_factory=dict, repr=False)

    @property
    def mean_distance(self) -> float:
        """Mean distance from each point to its nearest other point (0 below two points).

        The same number as :func:`~choicelfd.novelty.mean_nearest_neighbor_distance`.
        """
        if self.X.shape[0] < 2:
            return 0.0
        return float(self.distances[:, 1].mean())

    def matches(self, X: NDArray[np.float64]) -> bool:
        """Whether the table was computed for exactly ``X``."""
        return self.X is X or (self.X.shape == X.shape and np.array_equal(self.X, X))

    def pairs_within(self, radius: float) -> tuple[NDArray[np.intp], NDArray[np.intp]]:
        """Every pair of points at most ``radius`` apart, both ways round: ``(i, j)``.

        The pairs ``cKDTree(X).query_pairs(radius)`` finds (by the table's route), kept for a
        slightly larger radius and extended by each appended point, so a retrain does not query
        all pairs again.
        """
        radius = float(radius)
        held = self._pairs
        outer = held.get("radius", -1.0)
        if not (radius <= outer <= radius * _PAIRS_MAX_SLACK):
            outer = radius * _PAIRS_SLACK
            if self.algorithm == "brute":
                i, j, sq = brute_pairs(self.X, outer)
            else:
                pairs = cKDTree(self.X).query_pairs(outer, output_type="ndarray")
                i, j = pairs[:, 0].astype(np.intp), pairs[:, 1].astype(np.intp)
                sq = _row_squares(self.X[i] - self.X[j])
            held.clear()
            held.update(radius=outer, i=i, j=j, sq=sq)
        keep = held["sq"] <= radius * radius
        i, j = held["i"][keep], held["j"][keep]
        return np.concatenate([i, j]), np.concatenate([j, i])


def _table_rows(
    tree: cKDTree, X: NDArray[np.float64], kk: int
) -> tuple[NDArray[np.intp], NDArray[np.float64]]:
    dist, nb = tree.query(X, k=kk)
    n = X.shape[0]
    return np.asarray(nb, dtype=np.intp).reshape(n, kk), np.asarray(dist).reshape(n, kk)


def _brute_rows(X: NDArray[np.float64], kk: int) -> tuple[NDArray[np.intp], NDArray[np.float64]]:
    """:func:`_table_rows` by blocks of a matrix product; the rows with tied distances from
    the KD-tree (its choice among the tied points)."""
    nb, dist, open_rows = brute_kneighbors(X, kk)
    if open_rows.size:
        tree_nb, tree_dist = _table_rows(cKDTree(X), X[open_rows], kk)
        nb[open_rows], dist[open_rows] = tree_nb, tree_dist
    return nb, dist


def _has_ties(dist: NDArray[np.float64]) -> bool:
    return bool(np.any(dist[:, 1:] == dist[:, :-1]))


def nearest_neighbours(
    X: ArrayLike, k: int, previous: NeighbourTable | None = None, *, algorithm: str = "auto"
) -> NeighbourTable:
    """The :class:`NeighbourTable` of ``X``, updated from ``previous`` when it can be.

    With ``previous`` computed for ``X`` without its last row, and without ties, the update
    costs one scan of the new point's distances (``O(n d)``) and a few row insertions, where a
    whole query costs a tree search per point (at 32 features nearly a scan each). The result is
    the whole computation's (its distances to rounding); where the new point ties with a
    distance in a row it reaches, the whole is recomputed.

    Parameters
    ----------
    X : array-like of shape (n_samples, n_features)
    k : int
        Neighbours per point, the point itself included (at least 1).
    previous : NeighbourTable, optional
    algorithm : {"auto", "brute", "kd_tree", "pca_tree", "cubes"}, default="auto"
        The route of a whole computation (a :class:`~choicelfd.accel.neighbours.NearestIndex`
        algorithm; ``"pca_tree"`` and ``"cubes"`` answer these by the KD-tree). ``"auto"``:
        :func:`~choicelfd.accel.neighbours.auto_algorithm`. Every route gives the same table.

    Returns
    -------
    NeighbourTable
    """
    X = np.asarray(X, dtype=np.float64)
    if isinstance(k, bool) or not isinstance(k, (int, np.integer)) or k < 1:
        raise ValueError(f"k must be an int >= 1; got {k!r}")
    k = int(k)
    n = X.shape[0]
    kk1 = min(k + 1, n)
    route = table_algorithm(algorithm, n, X.shape[1])
    prev = previous
    if prev is not None and prev.k == k and prev.X.shape[1] == X.shape[1]:
        m = prev.X.shape[0]
        if m == n and prev.matches(X):
            return prev
        if (
            m == n - 1
            and not prev.ties
            and prev.neighbours.shape[1] == kk1
            and np.array_equal(prev.X, X[:m])
        ):
            table = _append_point(prev, X, k, route)
            if table is not None:
                return table
    if n == 0:
        empty = np.empty((0, 0))
        return NeighbourTable(X.copy(), k, empty.astype(np.intp), empty, False)
    if route == "brute":
        nb, dist = _brute_rows(X, kk1)
        return NeighbourTable(X.copy(), k, nb, dist, _has_ties(dist), None, route)
    tree = cKDTree(X)
    nb, dist = _table_rows(tree, X, kk1)
    return NeighbourTable(X.copy(), k, nb, dist, _has_ties(dist), tree, route)


def table_algorithm(algorithm: str, n: int, d: int) -> str:
    """The route of the all-points questions for ``algorithm`` on ``n`` points of ``d``
    features: ``"brute"`` or ``"kd_tree"``."""
    if algorithm == "auto":
        return auto_algorithm(n, d, None).table
    return "brute" if algorithm == "brute" else "kd_tree"


def _append_point(
    prev: NeighbourTable, X: NDArray[np.float64], k: int, route: str
) -> NeighbourTable | None:
    """``prev`` updated for the last row of ``X``; None where a tie asks for the whole."""
    m, kk1 = prev.neighbours.shape
    n = m + 1
    new = m
    d2 = _row_squares(prev.X - X[-1])
    r = np.sqrt(d2)
    dist_old = prev.distances
    enter = np.flatnonzero(r <= dist_old[:, -1])
    if enter.size and bool((r[enter, None] == dist_old[enter]).any()):
        return None
    # The new row: its kk1 nearest among all points, itself (distance 0) included.
    all_d2 = np.append(d2, 0.0)
    part = np.argpartition(all_d2, kk1 - 1)[:kk1] if kk1 < n else np.arange(n)
    part = part[np.argsort(all_d2[part], kind="stable")]
    row_d = np.sqrt(all_d2[part])
    if bool(np.any(row_d[1:] == row_d[:-1])):
        return None
    nb = np.empty((n, kk1), dtype=np.intp)
    dist = np.empty((n, kk1))
    nb[:m], dist[:m] = prev.neighbours, dist_old
    nb[new], dist[new] = part, row_d
    if enter.size:
        old_nb, old_d = prev.neighbours[enter], dist_old[enter]
        pos = (old_d < r[enter, None]).sum(axis=1)  # >= 1: the point itself is at 0 < r
        cols = np.arange(kk1)[None, :]
        before, at = cols < pos[:, None], cols == pos[:, None]
        shift_nb = np.concatenate([old_nb[:, :1], old_nb[:, :-1]], axis=1)
        shift_d = np.concatenate([old_d[:, :1], old_d[:, :-1]], axis=1)
        nb[enter] = np.where(before, old_nb, np.where(at, new, shift_nb))
        dist[enter] = np.where(before, old_d, np.where(at, r[enter, None], shift_d))
    table = NeighbourTable(X.copy(), k, nb, dist, False, algorithm=route)
    held = prev._pairs
    if held:  # extend the pairs kept within a radius by the new point's
        close = np.flatnonzero(d2 <= held["radius"] ** 2)
        table._pairs.update(
            radius=held["radius"],
            i=np.concatenate([held["i"], close]),
            j=np.concatenate([held["j"], np.full(close.size, new, dtype=np.intp)]),
            sq=np.concatenate([held["sq"], d2[close]]),
        )
    return table
