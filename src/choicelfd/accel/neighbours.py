"""The nearest demonstrations of a state: one index, its route chosen by a fixed rule.

:class:`NearestIndex` answers the two questions a policy asks of its demonstrations: how far a
state is from the nearest one (the novelty test), and which are its ``k`` nearest (the choice
rules that weigh neighbours). It answers them by one of four routes:

- ``"brute"``: every distance computed, feature by feature (one state: a scan of the points; a
  batch: blocks of states against all points);
- ``"kd_tree"``: scipy's :class:`~scipy.spatial.cKDTree`;
- ``"pca_tree"``: for many states, a KD-tree grown on the points' principal axes (a rotation,
  so the same distances), whose boxes follow points that spread along a few directions of many
  features; each distance found is computed again from the original features. One state's
  query goes by the KD-tree;
- ``"cubes"``: the points binned in cubes of side ``radius`` (:mod:`choicelfd.accel.cubes`), at
  most three features: the nearest distance within ``radius`` from a state's own and
  neighbouring cubes; the ``k`` nearest, and distances beyond ``radius``, from the KD-tree.

The demonstrations' own table (each one's nearest demonstrations, every pair within a radius:
:mod:`choicelfd.accel.table`) is computed by the KD-tree or by ``"brute"``, blocks of a matrix
product (:mod:`choicelfd.accel.allpoints`).

``"auto"`` takes a route by a fixed rule on the number of points ``n`` and of features ``d``
(:func:`auto_algorithm`), measured with ``benchmarks/neighbours.py`` (the table is in the docs,
Performance). Whatever the route, the answers are the same to rounding: distances to a relative
1e-9 and the same neighbours. Where the ``k``-th nearest ties with the next one, every route
returns the KD-tree's choice among them.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from choicelfd.accel.cubes import MAX_FEATURES, Cubes

__all__ = ["ALGORITHMS", "NearestIndex", "NearestQuery", "Routes", "auto_algorithm"]

#: The routes :class:`NearestIndex` takes (``"auto"`` chooses one of the others).
ALGORITHMS = ("auto", "brute", "kd_tree", "pca_tree", "cubes")

#: ``"auto"`` scans the points for one state while ``n * (d + 4)`` is at most this.
BRUTE_BUDGET = 10_000

#: ``"auto"`` searches many states' nearest points on the principal axes from this many
#: features on (fewer: the tree on the features themselves is as fast).
PCA_TREE_FEATURES = 8

#: ``"auto"`` compares every point with every other by brute force from this many features on
#: (fewer: a KD-tree prunes well) ...
TABLE_BRUTE_FEATURES = 24
#: ... and up to this many points (beyond, the ``n**2`` products cost more than the tree).
TABLE_BRUTE_MAX = 20_000

# The smallest bound whose square cKDTree does not flush to 0: a bounded search keeps distances
# strictly below its bound, compared squared, so a bound of nextafter(0) would drop distance 0.
_MIN_BOUND = float(np.sqrt(np.finfo(np.float64).tiny))
# Rows per KD-tree query of a batch: the (rows,) distance and index arrays stay near 4 MiB.
_QUERY_ROWS = 1 << 18
# Values per block of a batch on the principal axes: its rotated copy stays near 8 MiB.
_AXES_VALUES = 1 << 20
# Rows per block of a batch from the cubes (larger blocks' temporaries cost more in fresh
# pages than they save in calls).
_CUBE_ROWS = 1 << 13
# (state, point) pairs per block of a brute-force batch.
_BRUTE_PAIRS = 1 << 20
# Features from which a scan forms the (n, d) differences at once (below, feature by feature).
_SCAN_ROWS_FROM = 5


class Routes(NamedTuple):
    """The routes ``"auto"`` takes (:func:`auto_algorithm`)."""

    #: One state's nearest points (:meth:`NearestIndex.query`).
    one: str
    #: Many states' nearest distances (:meth:`NearestIndex.distances`).
    batch: str
    #: Every point against every other: each one's nearest points and the pairs within a radius
    #: (:func:`~choicelfd.accel.table.nearest_neighbours`), ``"brute"`` or ``"kd_tree"``.
    table: str


def auto_algorithm(n: int, d: int, radius: float | None) -> Routes:
    """The routes ``"auto"`` takes for ``n`` points of ``d`` features.

    One state: ``"brute"`` while ``n * (d + 4) <= 10,000`` (a scan beats a tree query's call
    overhead); beyond, ``"cubes"`` in at most three features (a lookup of a few points), else
    ``"kd_tree"``. A batch: ``"cubes"`` in at most three features, ``"pca_tree"`` from eight,
    else ``"kd_tree"``. The cubes need a ``radius``. Every point against every other:
    ``"brute"`` (blocks of a matrix product, :mod:`choicelfd.accel.allpoints`) from 24
    features on, while ``n <= 20,000``, else ``"kd_tree"``.

    Examples
    --------
    >>> auto_algorithm(954, 2, 0.5)
    Routes(one='brute', batch='cubes', table='kd_tree')
    >>> auto_algorithm(3000, 2, None)
    Routes(one='kd_tree', batch='kd_tree', table='kd_tree')
    >>> auto_algorithm(20_000, 32, 0.5)
    Routes(one='kd_tree', batch='pca_tree', table='brute')
    """
    cubes = radius is not None and d <= MAX_FEATURES
    if n * (d + 4) <= BRUTE_BUDGET:
        one = "brute"
    elif cubes:
        one = "cubes"
    else:
        one = "kd_tree"
    table = "brute" if d >= TABLE_BRUTE_FEATURES and n <= TABLE_BRUTE_MAX else "kd_tree"
    batch = "cubes" if cubes else "pca_tree" if d >= PCA_TREE_FEATURES else "kd_tree"
    return Routes(one, batch, table)


class NearestIndex:
    """Nearest-neighbour searches over fixed points, by a route chosen by a fixed rule.

    Parameters
    ----------
    algorithm : {"auto", "brute", "kd_tree", "pca_tree", "cubes"}, default="auto"
        The route (see the module): ``"auto"`` chooses by :func:`auto_algorithm`. ``"cubes"``
        needs at most three features and a ``radius`` at :meth:`fit`.

    Attributes
    ----------
    algorithm_ : {"brute", "kd_tree", "cubes"}
        The route of one state's query.
    batch_algorithm_ : {"brute", "kd_tree", "pca_tree", "cubes"}
        The route of :meth:`distances` within a bound (and of all of them for ``"pca_tree"``).
    radius_ : float or None
        The distance within which a nearest distance must be exact (the novelty threshold).
    n_samples_, n_features_in_ : int

    Examples
    --------
    >>> import numpy as np
    >>> index = NearestIndex().fit(np.array([[0.0, 0.0], [3.0, 4.0]]))
    >>> dist, idx = index.kneighbors(np.array([3.0, 3.0]), 2)
    >>> dist.tolist(), idx.tolist(), index.algorithm_
    ([1.0, 4.242640687119285], [1, 0], 'brute')
    """

    def __init__(self, algorithm: str = "auto") -> None:
        self.algorithm = algorithm

    def fit(
        self,
        X: NDArray[np.float64],
        *,
        radius: float | None = None,
        tree: cKDTree | None = None,
    ) -> NearestIndex:
        """Index the points ``X`` (n_samples, n_features); ``tree``, a KD-tree over them."""
        if self.algorithm not in ALGORITHMS:
            raise ValueError(
                f"algorithm must be one of {', '.join(map(repr, ALGORITHMS))}; "
                f"got {self.algorithm!r}"
            )
        X = np.asarray(X, dtype=np.float64)
        n, d = X.shape
        if self.algorithm == "cubes" and (d > MAX_FEATURES or radius is None):
            raise ValueError(
                f"the 'cubes' neighbour algorithm indexes states of at most {MAX_FEATURES} "
                f"features within a radius (the novelty threshold); these have {d} features"
                + ("" if radius is not None else " and no radius (no novelty test)")
                + ": use 'auto' or 'kd_tree'"
            )
        self.X_ = X
        self.radius_ = None if radius is None else float(radius)
        self.n_samples_, self.n_features_in_ = n, d
        if self.algorithm == "auto":
            self.algorithm_, self.batch_algorithm_, _ = auto_algorithm(n, d, self.radius_)
        elif self.algorithm == "pca_tree":
            self.algorithm_, self.batch_algorithm_ = "kd_tree", "pca_tree"
        else:
            self.algorithm_ = self.batch_algorithm_ = self.algorithm
        self._tree = tree
        self._build()
        return self

    def _build(self) -> None:
        """The structures the routes read (the KD-tree, the points by feature, the cubes)."""
        X, n = self.X_, self.n_samples_
        if self._tree is None and n and "brute" not in (self.algorithm_, self.batch_algorithm_):
            self._tree = cKDTree(X)
        self._cols = np.ascontiguousarray(X.T) if self.algorithm_ == "brute" and n else None
        self._axes: _AxesTree | None = None
        self._cubes = None
        if "cubes" in (self.algorithm_, self.batch_algorithm_) and n:
            radius = float(self.radius_)  # type: ignore[arg-type]
            if Cubes.fits(X, radius):
                self._cubes = Cubes(X, radius)

    @property
    def tree(self) -> cKDTree | None:
        """The KD-tree over the points (built on first use by the brute route; ``None`` without
        points)."""
        if self._tree is None and self.n_samples_:
            self._tree = cKDTree(self.X_)
        return self._tree

    # -- one state --------------------------------------------------------------------------

    def query(self, x: NDArray[np.float64], k: int = 1, *, eager: bool = False) -> NearestQuery:
        """One state's nearest points: its :attr:`NearestQuery.distance` at once, and its ``k``
        nearest from :meth:`NearestQuery.nearest` (``eager``: they will be read, so a route that
        would answer the distance first asks for the ``k`` at once)."""
        return NearestQuery(self, x, min(int(k), self.n_samples_), eager)

    def kneighbors(
        self, x: NDArray[np.float64], k: int = 1
    ) -> tuple[NDArray[np.float64], NDArray[np.intp]]:
        """The ``k`` nearest points to one state ``x``: sorted distances and their indices."""
        return self.query(x, k, eager=True).nearest()

    def _scan(self, x: NDArray[np.float64]) -> NDArray[np.float64]:
        """Squared distances from ``x`` to every point (the brute route)."""
        cols: NDArray[np.float64] = self._cols  # type: ignore[assignment]
        if cols.shape[0] >= _SCAN_ROWS_FROM:
            diff = self.X_ - x
            return np.einsum("ij,ij->i", diff, diff)
        d2 = cols[0] - x[0]
        d2 *= d2
        for j in range(1, cols.shape[0]):
            step = cols[j] - x[j]
            step *= step
            d2 += step
        return d2

    def _tree_k(
        self, x: NDArray[np.float64], k: int
    ) -> tuple[NDArray[np.float64], NDArray[np.intp]]:
        dist, idx = self.tree.query(x, k=k)  # type: ignore[union-attr]
        return np.atleast_1d(dist), np.atleast_1d(np.asarray(idx, dtype=np.intp))

    # -- many states ------------------------------------------------------------------------

    def distances(
        self, X: NDArray[np.float64], *, bound: float | None = None
    ) -> NDArray[np.float64]:
        """Distance from each row of ``X`` to its nearest point; with ``bound``, a distance
        beyond it is ``inf`` (those up to it exact, 0 included)."""
        X = np.atleast_2d(np.asarray(X, dtype=np.float64))
        out = np.full(X.shape[0], np.inf)
        if not self.n_samples_ or not X.shape[0]:
            return out
        route = self.algorithm_ if bound is None else self.batch_algorithm_
        if route == "kd_tree" and self.batch_algorithm_ == "pca_tree":
            route = "pca_tree"  # the exact distances too: the same tree on the same axes
        if route == "brute":
            return self._brute_distances(X, out, bound)
        if route == "pca_tree":
            self._axes_distances(X, out, bound)
        else:
            done = 0
            if route == "cubes" and bound is not None and bound <= float(self.radius_):  # type: ignore[arg-type]
                done = self._cube_distances(X, out)
            self._tree_distances(X[done:], out[done:], bound)
        if bound is not None:
            out[out > bound] = np.inf
        return out

    def _brute_distances(
        self, X: NDArray[np.float64], out: NDArray[np.float64], bound: float | None
    ) -> NDArray[np.float64]:
        P = self.X_
        rows = max(1, _BRUTE_PAIRS // P.shape[0])
        for i in range(0, X.shape[0], rows):
            block = X[i : i + rows]
            d2 = np.zeros((block.shape[0], P.shape[0]))
            for j in range(P.shape[1]):
                step = block[:, j, None] - P[None, :, j]
                step *= step
                d2 += step
            out[i : i + block.shape[0]] = np.sqrt(d2.min(axis=1))
        if bound is not None:
            out[out > bound] = np.inf
        return out

    def _cube_distances(self, X: NDArray[np.float64], out: NDArray[np.float64]) -> int:
        """Fill ``out`` from the cubes, block by block, and return how many rows: from the first
        block whose states have too many candidates on, the tree answers the rest."""
        cubes = self._cubes
        if cubes is None:
            return 0
        for i in range(0, X.shape[0], _CUBE_ROWS):
            block = X[i : i + _CUBE_ROWS]
            d2 = cubes.nearest_d2_many(block)
            if d2 is None:
                return i
            out[i : i + block.shape[0]] = np.sqrt(d2)
        return X.shape[0]

    def _axes_distances(
        self, X: NDArray[np.float64], out: NDArray[np.float64], bound: float | None
    ) -> None:
        if self._axes is None:
            self._axes = _AxesTree(self.X_)
        rows = max(1, _AXES_VALUES // X.shape[1])
        for i in range(0, X.shape[0], rows):
            self._axes.distances(X[i : i + rows], out[i : i + rows], bound)

    def _tree_distances(
        self, X: NDArray[np.float64], out: NDArray[np.float64], bound: float | None
    ) -> None:
        # cKDTree keeps neighbours strictly closer than the bound: nudge it past, so a distance
        # equal to the bound is returned exactly, and keep its square off 0.
        upper = np.inf if bound is None else np.nextafter(max(bound, _MIN_BOUND), np.inf)
        tree = self.tree
        for i in range(0, X.shape[0], _QUERY_ROWS):
            block = X[i : i + _QUERY_ROWS]
            out[i : i + block.shape[0]] = tree.query(block, k=1, distance_upper_bound=upper)[0]  # type: ignore[union-attr]

    # -- pickling ----------------------------------------------------------------------------

    def __getstate__(self) -> dict[str, Any]:
        # The derived structures are rebuilt from the points on loading, not stored.
        state = self.__dict__.copy()
        for name in ("_tree", "_cols", "_cubes", "_axes"):
            state.pop(name, None)
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state)
        if "X_" in state:
            self._tree = None
            self._build()

    def __repr__(self) -> str:
        return f"NearestIndex(algorithm={self.algorithm!r})"


class _AxesTree:
    """A KD-tree over points rotated onto their principal axes, for many states' nearest
    distances (the ``"pca_tree"`` route).

    A rotation keeps distances, so the tree finds each state's nearest point as one on the
    features would, up to rounding; the distance is then computed again from the original
    features, so a state on a point is at 0 and the rest agree with the other routes'.
    """

    def __init__(self, X: NDArray[np.float64]) -> None:
        self.X = X
        self.mean = X.mean(axis=0)
        centred = X - self.mean
        # The eigenvectors of the points' scatter, largest first: the tree splits the widest.
        _, vectors = np.linalg.eigh(centred.T @ centred)
        self.axes = np.ascontiguousarray(vectors[:, ::-1])
        self.tree = cKDTree(centred @ self.axes)
        # A state within a bound of a point is within the bound plus the farthest point's
        # distance of the mean. Both are centred on the same mean, so their offset from the
        # origin does not count; rounding in the rotation moves a distance by far less than
        # 1e-9 of that reach.
        self.scale = 2.0 * float(np.sqrt(np.einsum("ij,ij->i", centred, centred).max()))

    def distances(
        self, X: NDArray[np.float64], out: NDArray[np.float64], bound: float | None
    ) -> None:
        """Fill ``out`` (all ``inf``) with each row's nearest distance within ``bound``, if
        given (a row a little beyond it is left for the caller's bound to set to ``inf``)."""
        upper = np.inf
        if bound is not None:
            upper = max(bound + 1e-9 * (bound + self.scale), _MIN_BOUND)
        _, idx = self.tree.query((X - self.mean) @ self.axes, k=1, distance_upper_bound=upper)
        found = np.flatnonzero(idx < self.X.shape[0])
        diff = X[found] - self.X[idx[found]]
        out[found] = np.sqrt(np.einsum("ij,ij->i", diff, diff))


class NearestQuery:
    """The nearest points of one state, from one scan, one tree query or one cube lookup.

    Made by :meth:`NearestIndex.query`. :attr:`distance` is the nearest point's distance;
    :meth:`nearest` the ``k`` nearest, sorted, partitioned from the same scan or read from one
    tree query (asked for only when they are read, unless the query was made ``eager``).
    """

    __slots__ = ("_d2", "_index", "_k", "_result", "_x", "distance")

    def __init__(self, index: NearestIndex, x: NDArray[np.float64], k: int, eager: bool) -> None:
        self._index, self._x, self._k = index, x, k
        self._result: tuple[NDArray[np.float64], NDArray[np.intp]] | None = None
        self._d2: NDArray[np.float64] | None = None
        self.distance = float("inf")
        if k < 1:
            return
        route = index.algorithm_
        if route == "brute":
            self._d2 = index._scan(x)
            self.distance = float(np.sqrt(self._d2.min()))
            return
        if route == "cubes" and not (eager and k > 1) and index._cubes is not None:
            d2 = index._cubes.nearest_d2(x)
            if d2 <= index.radius_**2:  # type: ignore[operator]
                self.distance = float(np.sqrt(d2))
                return
        if eager and k > 1:
            self._result = index._tree_k(x, k)
            self.distance = float(self._result[0][0])
        else:
            self.distance = float(index.tree.query(x, k=1)[0])  # type: ignore[union-attr]

    def nearest(self, k: int | None = None) -> tuple[NDArray[np.float64], NDArray[np.intp]]:
        """The ``k`` nearest points (default: the query's ``k``): sorted distances, indices."""
        n = self._index.n_samples_
        k = self._k if k is None else min(int(k), n)
        if k < 1:
            return np.full(1, np.inf), np.zeros(1, dtype=np.intp)
        if k == self._k and self._result is not None:
            return self._result
        found = self._from_scan(k) if self._d2 is not None else self._index._tree_k(self._x, k)
        if k == self._k:
            self._result = found
        return found

    def _from_scan(self, k: int) -> tuple[NDArray[np.float64], NDArray[np.intp]]:
        d2: NDArray[np.float64] = self._d2  # type: ignore[assignment]
        n = d2.shape[0]
        if k == 1:
            i = int(d2.argmin())
            if (d2 == d2[i]).sum() == 1:
                return np.sqrt(d2[i : i + 1]), np.array([i], dtype=np.intp)
        elif k < n:
            part = d2.argpartition(k)
            idx = part[:k]
            top = d2[idx]
            if d2[part[k]] != top.max():
                order = top.argsort(kind="stable")
                return np.sqrt(top[order]), idx[order]
        else:
            idx = d2.argsort(kind="stable")
            return np.sqrt(d2[idx]), idx
        # A tie at the k-th nearest: the tree's choice among the tied points, as every route.
        return self._index._tree_k(self._x, k)
