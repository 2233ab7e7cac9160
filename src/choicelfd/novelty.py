"""The novelty test: a state far from every demonstration asks for help (ALGORITHM.md, section 3).

However confident the classifier is, a state farther than ``multiplier`` radii from every
demonstration is *novel*. The radius is a pure function of the demonstrations:

- :func:`distinct_spacing`: the mean nearest-neighbour distance between distinct states (the
  paper's scale of "close together", section V, :func:`mean_nearest_neighbor_distance`, with a
  repeated state counted once);
- or a quantile of :func:`between_trial_distances`: how far each demonstration lies from the
  other trials' demonstrations, which means the same in any number of dimensions.

:class:`NoveltyTest` holds the threshold and answers distances through one
:class:`~choicelfd.accel.neighbours.NearestIndex`.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial import cKDTree

from choicelfd.accel.neighbours import NearestIndex, NearestQuery
from choicelfd.accel.table import NeighbourTable

__all__ = [
    "NoveltyTest",
    "between_trial_distances",
    "distinct_spacing",
    "mean_nearest_neighbor_distance",
]


def mean_nearest_neighbor_distance(X: ArrayLike, tree: cKDTree | None = None) -> float:
    """Mean Euclidean distance from each point of ``X`` to its nearest *other* point.

    The paper's domain-independent scale of "close together" (section V, Algorithm 1 line 3).
    Duplicated points count with distance 0. Fewer than two points give 0: there is no scale
    yet, so every other state is far.
    """
    X = np.asarray(X, dtype=np.float64)
    if X.shape[0] < 2:
        return 0.0
    tree = cKDTree(X) if tree is None else tree
    dist, _ = tree.query(X, k=2)
    return float(dist[:, 1].mean())


def distinct_spacing(
    X: ArrayLike, nearest: ArrayLike | None = None, tree: cKDTree | None = None
) -> float:
    """Mean distance from each *distinct* state of ``X`` to its nearest other distinct state.

    A repeated state (a grid cell or one-hot state demonstrated many times) counts once, so
    duplicates do not pull the scale to 0; without duplicates it is
    :func:`mean_nearest_neighbor_distance`, to the bit. ``nearest``, each point's distance to
    its nearest other point when known, saves the query. One distinct state gives 0.
    """
    X = np.asarray(X, dtype=np.float64)
    if X.shape[0] < 2:
        return 0.0
    if nearest is None:
        tree = cKDTree(X) if tree is None else tree
        nearest = tree.query(X, k=2)[0][:, 1]
    nearest = np.asarray(nearest, dtype=np.float64)
    if not (nearest == 0).any():
        return float(nearest.mean())
    return mean_nearest_neighbor_distance(np.unique(X, axis=0))


def between_trial_distances(
    X: NDArray[np.float64],
    groups: ArrayLike | None = None,
    tree: cKDTree | None = None,
    neighbours: NeighbourTable | None = None,
) -> NDArray[np.float64]:
    """Each point's distance to the nearest point of another trial (``groups``).

    Without ``groups`` every point is a trial of its own (the nearest other point). Where all
    points are of one trial, the nearest other point of the same trial stands in.

    Parameters
    ----------
    X : ndarray of shape (n_samples, n_features), n_samples >= 2
    groups : array-like of shape (n_samples,), optional
    tree : cKDTree, optional
        A tree over ``X``.
    neighbours : NeighbourTable, optional
        The nearest-neighbour table of ``X``: a row whose listed neighbours include one of
        another trial needs no query.

    Examples
    --------
    >>> X = np.array([[0.0], [1.0], [5.0], [5.5]])
    >>> between_trial_distances(X, groups=[0, 0, 1, 1]).tolist()
    [5.0, 4.0, 4.0, 4.5]
    """
    n = X.shape[0]
    if groups is None:
        if neighbours is not None:
            return np.asarray(neighbours.distances[:, 1], dtype=np.float64)
        tree = cKDTree(X) if tree is None else tree
        return np.asarray(tree.query(X, k=2)[0][:, 1], dtype=np.float64)
    g = np.asarray(groups)
    if g.shape != (n,):
        raise ValueError(f"groups must have one entry per state ({n}); got shape {g.shape}")
    if np.unique(g).size < 2:
        return between_trial_distances(X, None, tree, neighbours)
    out = np.full(n, np.inf)
    if neighbours is not None:
        other = g[neighbours.neighbours] != g[:, None]
        found = other.any(axis=1)
        first = np.argmax(other, axis=1)
        out[found] = neighbours.distances[found, first[found]]
    for trial in np.unique(g[~np.isfinite(out)]):
        rows = np.flatnonzero((g == trial) & ~np.isfinite(out))
        out[rows] = cKDTree(X[g != trial]).query(X[rows], k=1)[0]
    return out


class NoveltyTest:
    """Request a demonstration for states far from all data: ``distance > multiplier * radius``.

    Parameters
    ----------
    X : array-like of shape (n_samples, n_features)
        The demonstrated states.
    multiplier : float
        Scale of the threshold in units of the radius: by default the mean nearest-neighbour
        distance between distinct states (:func:`distinct_spacing`: a state demonstrated many
        times counts once).
    tree : cKDTree, optional
        A tree already built over ``X``.
    neighbours : NeighbourTable, optional
        The nearest-neighbour table of ``X``
        (:func:`~choicelfd.accel.table.nearest_neighbours`): the mean nearest-neighbour
        distance is read from it instead of queried for every point.
    quantile : float, optional
        The radius is instead the ``quantile`` of :func:`between_trial_distances`: how far each
        demonstration lies from the demonstrations of the *other* trials (those that are not
        repeats of another trial's state). A state is then novel when it is farther from every
        demonstration than all but ``1 - quantile`` of the demonstrated states were from the
        other trials', which means the same in any number of dimensions (the mean spacing does
        not: consecutive states of one trial lie much closer together than a new trial comes,
        the more so the more dimensions).
    groups : array-like of shape (n_samples,), optional
        The trial of each demonstration, for ``quantile``; without it each point is its own.
    algorithm : {"auto", "brute", "kd_tree", "pca_tree", "cubes"}, default="auto"
        The route of the nearest-neighbour searches
        (:class:`~choicelfd.accel.neighbours.NearestIndex`); the answers do not depend on it.

    Attributes
    ----------
    mean_distance : float
        The mean nearest-neighbour distance between distinct states.
    radius : float
        ``mean_distance``, or the quantile of the between-trial distances.
    threshold : float
        ``multiplier`` times ``radius``; with no data, every state is novel (the first
        states always ask). A demonstrated state (distance 0) is never novel.
    index : NearestIndex
        The index of the demonstrations, its cube side the threshold.
    n_samples : int
    """

    def __init__(
        self,
        X: ArrayLike,
        multiplier: float,
        tree: cKDTree | None = None,
        *,
        neighbours: NeighbourTable | None = None,
        quantile: float | None = None,
        groups: ArrayLike | None = None,
        algorithm: str = "auto",
    ) -> None:
        X = np.asarray(X, dtype=np.float64)
        if neighbours is not None and not neighbours.matches(X):
            raise ValueError("neighbours must be the nearest-neighbour table of X")
        if tree is None and neighbours is not None:
            tree = neighbours.tree
        if tree is None and X.shape[0]:
            tree = cKDTree(X)
        nearest = None
        if neighbours is not None and X.shape[0] >= 2:
            nearest = neighbours.distances[:, 1]
        self.mean_distance = distinct_spacing(X, nearest, tree)
        self.radius = self.mean_distance
        if quantile is not None and X.shape[0] >= 2:
            between = between_trial_distances(X, groups, tree, neighbours)
            # A state demonstrated in another trial too (distance 0: a grid cell revisited)
            # says nothing of how far a new trial comes; without any other, the spacing.
            between = between[between > 0]
            if between.size:
                self.radius = float(np.quantile(between, quantile))
        self.threshold = multiplier * self.radius
        self.n_samples = X.shape[0]
        self.index = NearestIndex(algorithm).fit(X, radius=self.threshold, tree=tree)

    @property
    def tree(self) -> cKDTree | None:
        """The KD-tree over the demonstrated states (``None`` without any)."""
        return self.index.tree

    def distance(self, X: ArrayLike, *, exact: bool = True) -> NDArray[np.float64]:
        """Distance from each row of ``X`` to its nearest demonstrated state.

        With ``exact=False`` a distance beyond the threshold comes back as ``inf`` (those up to
        it exactly, 0 included): all the novelty test needs, and faster
        (:meth:`~choicelfd.accel.neighbours.NearestIndex.distances`).
        """
        X = np.atleast_2d(np.asarray(X, dtype=np.float64))
        return self.index.distances(X, bound=None if exact else self.threshold)

    def nearest(
        self, x: NDArray[np.float64], k: int = 1
    ) -> tuple[NDArray[np.float64], NDArray[np.intp]]:
        """The ``k`` nearest demonstrated states to one state ``x``: sorted distances and
        their indices."""
        return self.index.kneighbors(x, k)

    def query(self, x: NDArray[np.float64], k: int = 1, *, eager: bool = False) -> NearestQuery:
        """One state's nearest demonstrations, for the distance and up to ``k`` neighbours
        (:meth:`~choicelfd.accel.neighbours.NearestIndex.query`)."""
        return self.index.query(x, k, eager=eager)

    def is_novel(self, distance: ArrayLike) -> NDArray[np.bool_]:
        """Whether each distance exceeds the threshold."""
        return np.asarray(distance, dtype=np.float64) > self.threshold
