"""Confidence thresholds, the label compatibility rule and the novelty (distance) test.

Pure functions over any policy classifier's output ``(label, confidence, boundary)``:

- :func:`boundary_thresholds`: one threshold per decision boundary, the mean confidence of the
  training points that boundary misclassified, 0 when it misclassified none (paper, section IV-A;
  ALGORITHM.md, section 2).
- :func:`compatible`: labels are sets of actions; a point is not misclassified by a label that
  contains its own, or that its own contains (paper, section V, the option-class rule).
- :func:`distinct_spacing` and :class:`NoveltyTest`: a state far from every
  demonstration asks for help however confident the classifier is (ALGORITHM.md, section 3).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Hashable, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial import cKDTree

from choicelfd._columns import column_max, column_min
from choicelfd._distances import squared_distances_cols

if TYPE_CHECKING:
    from choicelfd.separability import NeighbourTable

__all__ = [
    "NearestQuery",
    "NoveltyTest",
    "between_trial_distances",
    "boundary_thresholds",
    "compatibility_matrix",
    "compatible",
    "distinct_spacing",
    "is_confident",
    "mean_nearest_neighbor_distance",
]


def compatible(a: frozenset[Hashable], b: frozenset[Hashable]) -> bool:
    """Whether labels ``a`` and ``b`` (sets of actions) do not contradict each other.

    Two labels are compatible when one contains the other: an ``F`` point that falls into the
    option class ``O-FL`` is not misclassified, nor is an ``O-FL`` point that falls into ``F``.

    Examples
    --------
    >>> compatible(frozenset("F"), frozenset("FL")), compatible(frozenset("F"), frozenset("LR"))
    (True, False)
    """
    return a <= b or b <= a


def compatibility_matrix(labels: Sequence[frozenset[Hashable]]) -> NDArray[np.bool_]:
    """``M[i, j]`` is whether ``labels[i]`` and ``labels[j]`` are :func:`compatible`."""
    n = len(labels)
    out = np.empty((n, n), dtype=bool)
    for i, a in enumerate(labels):
        for j, b in enumerate(labels):
            out[i, j] = compatible(a, b)
    return out


def boundary_thresholds(
    confidence: ArrayLike,
    boundary: ArrayLike,
    misclassified: ArrayLike,
    n_boundaries: int,
) -> NDArray[np.float64]:
    """Per-boundary confidence thresholds from the classified training points.

    Parameters
    ----------
    confidence : array-like of shape (n_samples,)
        Confidence of each training point's predicted label.
    boundary : array-like of int, shape (n_samples,)
        Decision boundary that classified each point, in ``[0, n_boundaries)``.
    misclassified : array-like of bool, shape (n_samples,)
        Whether the predicted label is incompatible with the point's own.
    n_boundaries : int
        Number of decision boundaries of the classifier.

    Returns
    -------
    thresholds : ndarray of shape (n_boundaries,)
        ``tau_j``: the mean confidence of the points boundary ``j`` misclassified, 0 if none.
        "Future classifications with confidences at or below this value are likely to be
        misclassifications as well" (paper, section IV-A).
    """
    confidence = np.asarray(confidence, dtype=np.float64)
    boundary = np.asarray(boundary, dtype=np.intp)
    wrong = np.asarray(misclassified, dtype=bool)
    sums = np.bincount(boundary[wrong], weights=confidence[wrong], minlength=n_boundaries)
    counts = np.bincount(boundary[wrong], minlength=n_boundaries)
    out = np.zeros(n_boundaries)
    np.divide(sums, counts, out=out, where=counts > 0)
    return out


def is_confident(
    confidence: ArrayLike, boundary: ArrayLike, thresholds: ArrayLike
) -> NDArray[np.bool_]:
    """Autonomy test ``c > tau[db]``: strict, as confidences at the threshold are likely errors."""
    thresholds = np.asarray(thresholds, dtype=np.float64)
    return (
        np.asarray(confidence, dtype=np.float64) > thresholds[np.asarray(boundary, dtype=np.intp)]
    )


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


# The smallest bound whose square cKDTree does not flush to 0: a bounded search keeps distances
# strictly below its bound, compared squared, so a bound of nextafter(0) would drop distance 0.
_MIN_BOUND = float(np.sqrt(np.finfo(np.float64).tiny))

# NoveltyTest.query scans the points for one state while n_samples * (n_features + 4) is at
# most _SCAN_BUDGET, asks the KD-tree beyond n_samples * n_features = _TREE_BEYOND, and in
# between times both on a few of the demonstrations at fit and keeps the faster: which one wins
# there depends on how the data fill their dimensions, not on d alone. Measured for one state,
# k = 12, one BLAS thread, on the shared 2-core machine (load 4-18, so noisy), scan / tree µs:
# random normal points, d = 2: 1k 31 / 55-134, 4k 60 / 72, 10k 142 / 62; d = 8: 1k 111 /
# 67-134, 4k 104 / 117, 10k 486 / 365; d = 16: 10k 548 / 578, 100k 6,074 / 10,028; d = 32:
# 10k 1,142 / 1,669, 100k 14,477 / 31,334 (a search prunes little in many dimensions); but on
# the obstacle states embedded in 16 features with 5% noise (benchmarks/run.py) the tree won
# at 10k and 20k points by 4-9x. Both give the same answer (the scan's distances are the
# tree's; ties go to the tree), so the choice changes only the time. Below _SCAN_BUDGET (1,666
# points in 2-D) the scan won everywhere measured, and timing would cost more than it saves.
_SCAN_BUDGET = 10_000
_TREE_BEYOND = 4_000_000
# A retrain keeps the last layout while the share of decisions that read neighbours moves by
# at most this much (QueryLayout.holds_for).
_SHARE_HOLDS = 0.05

# Rows per KD-tree query in NoveltyTest.distance: its (rows,) distance and index arrays stay
# near 4 MiB whatever the batch, and only the distances are kept.
_QUERY_ROWS = 1 << 18


# The cube index of NoveltyTest.query serves states of at most _CELL_DIMS features (a state's
# neighbouring cubes number 3^d) from at least _CELL_MIN points (below, the scan is cheaper).
_CELL_DIMS = 3
_CELL_MIN = 4096
# The cubes' side is the threshold widened by this much: a demonstration within the threshold
# then lies, whatever the rounding of the divisions, in the state's own cube or a neighbour.
_CELL_WIDEN = 1e-6
# NoveltyTest.distance answers a batch (exact=False) from the cubes, in whole-array operations,
# _BATCH_ROWS states at a time (larger blocks' temporaries cost more in fresh pages than they
# save in calls: 0.38-0.50 s for 10^6 states in blocks of 4,096-16,384, 0.75-0.82 s in blocks
# of 65,536), while they list at most _BATCH_CUBES cubes or 8 a point (the list of where each
# cube's points start, 8 bytes a cube, is kept beside the test) and a block's states have at
# most _BATCH_PAIRS candidate points each on average. Measured per state, one thread,
# cubes / bounded tree: 0.31 / 0.90 µs at 1.2 candidates, 0.54 / 0.97 at 4.7, 2.13 / 0.80 at
# 18 (954 obstacle states, 2 features); 0.66 / 1.11 at 1.1, 1.25 / 1.35 at 8.5, 4.80 / 1.58 at
# 69 (5,000 normal points, 3 features); the two break even near 8 to 16.
_BATCH_CUBES = 1 << 20
_BATCH_PAIRS = 8
_BATCH_ROWS = 1 << 13


class _Cubes:
    """The demonstrations binned in cubes of side ``h`` (the novelty threshold), sorted by cube.

    The one question a decision asks of the novelty test is the nearest demonstration's
    distance, and it only matters exactly when that distance is within the threshold (beyond
    it the state is novel and the k nearest are asked for anyway). A demonstration within ``h``
    of a state lies in the state's cube or one of its neighbours; in row-major order the three
    neighbours along the last feature are consecutive, so the candidates are ``3^(d-1)`` runs
    of the sorted points. A KD-tree query costs 35-70 µs on this project's machine whatever the
    number of points, and a numpy version of this lookup 86-90 µs (a dozen array calls on a
    few points); in plain Python, on the few points near the state, it costs a few µs
    (``make bench``: decide with 10k-100k 2-D demonstrations). The squared distances are
    summed in cKDTree's order (:mod:`choicelfd._distances`: below four features, left to
    right), so they are the tree's to the bit. Chosen per policy by timing both, like the scan
    (:meth:`NoveltyTest._time_layout`).
    """

    __slots__ = (
        "_dims",
        "_h",
        "_ids",
        "_lead",
        "_listing",
        "_lo",
        "_points",
        "_strides",
    )

    def __init__(self, X: NDArray[np.float64], h: float) -> None:
        d = X.shape[1]
        self._h = h * (1.0 + _CELL_WIDEN)
        lo = column_min(X)
        # Shifted by one so that every neighbour of an occupied cube has an index >= 0, and one
        # empty layer past the largest: a neighbour index off the end of a row lands in an empty
        # cube of the next or previous row, never on another cube's points.
        cell = np.floor((X - lo) / self._h).astype(np.int64) + 1
        dims = column_max(cell) + 2
        strides = np.ones(d, dtype=np.int64)
        for j in range(d - 2, -1, -1):
            strides[j] = strides[j + 1] * dims[j + 1]
        ids = cell @ strides
        order = np.argsort(ids, kind="stable")
        self._lo = lo.tolist()
        self._dims = dims.tolist()
        self._strides = strides.tolist()
        # Arrays, 24 bytes a point in 2-D (Python lists of the same would take about 150): only
        # the few runs near a state become Python floats, at each lookup.
        self._ids = ids[order]
        self._points = np.array(X[order], dtype=np.float64)
        lead = np.zeros(1, dtype=np.int64)
        for j in range(d - 1):
            lead = (lead[:, None] + np.array([-1, 0, 1]) * strides[j]).ravel()
        # The first id of each run and the first id past it, searched for in one call.
        self._lead = np.concatenate([lead - 1, lead + 2])
        self._listing: tuple[int, NDArray[np.intp], NDArray[np.float64]] | None = None

    def listing(self) -> tuple[int, NDArray[np.intp], NDArray[np.float64]] | None:
        """What :meth:`nearest_d2_many` reads, made on the first call: the number of the first
        listed cube, where each cube's run of sorted points starts (for every cube number a
        state's neighbourhood can reach, and one past the last) and the sorted points feature
        by feature; ``None`` where there are too many cubes to list."""
        if self._listing is None:
            pad = int(sum(self._strides))  # a neighbour one step below along every feature
            n_cubes = int(np.prod(self._dims))
            if n_cubes + 2 * pad > max(_BATCH_CUBES, 8 * self._ids.shape[0]):
                return None
            first = -pad
            numbers = np.arange(first, n_cubes + pad + 2, dtype=np.int64)
            starts = self._ids.searchsorted(numbers).astype(np.intp)
            self._listing = (first, starts, np.ascontiguousarray(self._points.T))
        return self._listing

    def nearest_d2_many(self, X: NDArray[np.float64]) -> NDArray[np.float64] | None:
        """:meth:`nearest_d2` of every row of ``X`` (m, d) in whole-array operations, or
        ``None`` where the cubes are too many to list or hold too many points for it to pay
        (more than :data:`_BATCH_PAIRS` candidates a state on average: the tree is faster).

        Each state's candidates are the runs of its neighbouring cubes, gathered into one
        array of (state, point) pairs; their squared distances are summed in cKDTree's order
        and reduced to each state's smallest.
        """
        listing = self.listing()
        if listing is None:
            return None
        first, starts, columns = listing
        m, d = X.shape
        base = np.full(m, -first, dtype=np.int64)
        inside = np.ones(m, dtype=bool)
        for j in range(d):
            c = np.floor((X[:, j] - self._lo[j]) / self._h) + 1.0
            inside &= (c >= 0) & (c <= self._dims[j] - 1)  # NaN falls outside
            base += np.where(inside, c, 0.0).astype(np.int64) * self._strides[j]
        half = self._lead.shape[0] // 2
        cube = base[:, None] + self._lead[None, :half]  # (m, runs)
        lo_run = starts.take(cube)
        cube += 3
        hi_run = starts.take(cube)
        lengths = hi_run - lo_run
        lengths[~inside] = 0  # beyond h of every point along some feature
        lengths = lengths.ravel()
        total = int(lengths.sum())
        if total > _BATCH_PAIRS * m:
            return None
        # The position of each pair's point: its run's start, counted on from the pair's
        # place in the array of all pairs; and the state of each pair.
        offsets = np.cumsum(lengths) - lengths
        pos = np.repeat(lo_run.ravel() - offsets, lengths) + np.arange(total)
        per_run = lengths.reshape(m, -1)
        counts = per_run[:, 0].copy()
        for r in range(1, per_run.shape[1]):
            counts += per_run[:, r]
        state = np.repeat(np.arange(m), counts)
        d2 = np.zeros(total)
        for j in range(d):  # left to right: cKDTree's order below four features
            diff = columns[j].take(pos)
            diff -= np.ascontiguousarray(X[:, j]).take(state)
            diff *= diff
            d2 += diff  # 0 + s is s: the first feature's square as it is
        out = np.full(m, np.inf)
        np.minimum.at(out, state, d2)
        return out

    @classmethod
    def of(cls, X: NDArray[np.float64], h: float, min_points: int = _CELL_MIN) -> _Cubes | None:
        """The cube index of ``X`` with side ``h``, or ``None`` where it does not :meth:`fits`."""
        return cls(X, h) if cls.fits(X, h, min_points) else None

    @staticmethod
    def fits(X: NDArray[np.float64], h: float, min_points: int = _CELL_MIN) -> bool:
        """Whether cubes of side ``h`` can index ``X`` (few features, at least ``min_points``
        points, a finite positive side and cube numbers that fit in 62 bits)."""
        n, d = X.shape
        if not (1 <= d <= _CELL_DIMS and n >= max(min_points, 1) and np.isfinite(h) and h > 0):
            return False
        with np.errstate(over="ignore"):  # a span past float range is no index either
            span = (column_max(X) - column_min(X)) / h + 3.0
            return bool(np.all(np.isfinite(span)) and float(np.prod(span)) < 2.0**62)

    def nearest_d2(self, x: NDArray[np.float64]) -> float:
        """The squared distance of ``x`` to its nearest demonstration if that lies within the
        side ``h``; else a value beyond ``h**2`` (``inf`` when no demonstration is near)."""
        xs = x.tolist()
        base = 0
        for v, lo, dim, stride in zip(xs, self._lo, self._dims, self._strides, strict=True):
            c = math.floor((v - lo) / self._h) + 1
            if c < 0 or c > dim - 1:
                return math.inf  # farther than h from every demonstration along one feature
            base += c * stride
        bounds = self._ids.searchsorted(self._lead + base).tolist()
        half = len(bounds) // 2
        points = self._points
        runs = [points[a:b].tolist() for a, b in zip(bounds[:half], bounds[half:], strict=True)]
        return _NEAREST_D2[len(xs)](xs, runs)


# The smallest squared distance from a state to points, in cKDTree's order of operations
# (below four features: the squared differences summed left to right), per number of features.
def _nearest_d2_1(xs: list[float], runs: list[list[list[float]]]) -> float:
    (x0,) = xs
    return min(((p0 - x0) * (p0 - x0) for run in runs for (p0,) in run), default=math.inf)


def _nearest_d2_2(xs: list[float], runs: list[list[list[float]]]) -> float:
    x0, x1 = xs
    best = math.inf
    for run in runs:
        for p0, p1 in run:
            a, b = p0 - x0, p1 - x1
            s = a * a + b * b
            if s < best:
                best = s
    return best


def _nearest_d2_3(xs: list[float], runs: list[list[list[float]]]) -> float:
    x0, x1, x2 = xs
    best = math.inf
    for run in runs:
        for p0, p1, p2 in run:
            a, b, c = p0 - x0, p1 - x1, p2 - x2
            s = a * a + b * b + c * c
            if s < best:
                best = s
    return best


_NEAREST_D2 = {1: _nearest_d2_1, 2: _nearest_d2_2, 3: _nearest_d2_3}


def _best_times(runs: dict[str, Callable[[], None]]) -> dict[str, float]:
    """Each run's best time of two rounds, after one to warm up (in seconds)."""
    best = {}
    for name, fn in runs.items():
        fn()
        rounds = []
        for _ in range(2):
            t0 = time.perf_counter()
            fn()
            rounds.append(time.perf_counter() - t0)
        best[name] = min(rounds)
    return best


def _check_share(share: float) -> None:
    if not 0.0 <= share <= 1.0:
        raise ValueError(f"neighbour_share must be in [0, 1]; got {share!r}")


@dataclass(frozen=True)
class QueryLayout:
    """How a :class:`NoveltyTest` answers a state's nearest distance, as it chose by timing.

    A retrain hands the last fit's layout to the next test (``layout=``): with as many
    features and within an eighth as many demonstrations, the choice stands without being
    timed again (15-20 ms a retrain with 20,000 demonstrations; measured). Only the time of a
    query depends on it, never its answer.
    """

    n_samples: int
    n_features: int
    scan: bool
    nearest_first: bool
    cubes: bool
    neighbour_share: float = 0.0

    def holds_for(self, n: int, d: int, neighbour_share: float = 0.0) -> bool:
        """Whether the choice carries over to ``n`` demonstrations in ``d`` features, with
        ``neighbour_share`` of the decisions reading the nearest demonstrations (within 0.05
        of the share it was timed for)."""
        return (
            d == self.n_features
            and abs(n - self.n_samples) * 8 <= self.n_samples
            and abs(neighbour_share - self.neighbour_share) <= _SHARE_HOLDS
        )


class NoveltyTest:
    """Request a demonstration for states far from all data: ``distance > multiplier * d_mean``.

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
        (:func:`~choicelfd.separability.nearest_neighbours`): the mean nearest-neighbour
        distance is read from it instead of queried for every point.
    quantile : float, optional
        The radius is instead the ``quantile`` of :func:`between_trial_distances`: how far each
        demonstration lies from the demonstrations of the *other* trials (those that are not
        repeats of another trial's state). A state is then
        novel when it is farther from every demonstration than all but ``1 - quantile`` of the
        demonstrated states were from the other trials', which means the same in any number
        of dimensions (the mean spacing does not: consecutive states of one trial lie much
        closer together than a new trial comes, the more so the more dimensions).
    groups : array-like of shape (n_samples,), optional
        The trial of each demonstration, for ``quantile``; without it each point is its own.
    layout : QueryLayout, optional
        An earlier test's choice of how to answer queries (:attr:`layout`), kept where it
        holds (:meth:`QueryLayout.holds_for`) instead of timed again.
    neighbour_share : float or None, default=0.0
        The share of decisions expected to read the ``k`` nearest demonstrations as well as the
        nearest distance (a policy passes the share of its demonstrations in option classes
        whose choice rule reads neighbours). The ways of answering a query are timed and
        weighed by it; only the time depends on it, never the answer. ``None`` leaves the
        choice to :meth:`choose_layout`.

    Attributes
    ----------
    mean_distance : float
        The mean nearest-neighbour distance between distinct states.
    radius : float
        ``mean_distance``, or the quantile of the between-trial distances.
    threshold : float
        ``multiplier`` times ``radius``; with no data, every state is novel (the first
        states always ask). A demonstrated state (distance 0) is never novel.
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
        layout: QueryLayout | None = None,
        neighbour_share: float | None = 0.0,
    ) -> None:
        X = np.asarray(X, dtype=np.float64)
        if neighbour_share is not None:
            _check_share(neighbour_share)
        self._neighbour_share = 0.0
        if neighbours is not None and not neighbours.matches(X):
            raise ValueError("neighbours must be the nearest-neighbour table of X")
        if tree is None and neighbours is not None:
            tree = neighbours.tree
        self._tree = cKDTree(X) if tree is None and X.shape[0] else tree
        nearest = None
        if neighbours is not None and X.shape[0] >= 2:
            nearest = neighbours.distances[:, 1]
        self.mean_distance = distinct_spacing(X, nearest, self._tree)
        self.radius = self.mean_distance
        if quantile is not None and X.shape[0] >= 2:
            between = between_trial_distances(X, groups, self._tree, neighbours)
            # A state demonstrated in another trial too (distance 0: a grid cell revisited)
            # says nothing of how far a new trial comes; without any other, the spacing.
            between = between[between > 0]
            if between.size:
                self.radius = float(np.quantile(between, quantile))
        self.threshold = multiplier * self.radius
        self.n_samples = X.shape[0]
        n, d = X.shape
        # The points feature by feature, for the scan of query().
        self._cols: NDArray[np.float64] | None = None
        # Whether a query the tree answers asks for the nearest first and for k only when they
        # are read. One neighbour costs the tree no more than k, and a decision known to read
        # the k asks for them at once (eager), so it does (QueryLayout keeps it).
        self._nearest_first = True
        # The cube index, where it answers a state's nearest distance faster than the tree.
        self._cubes: _Cubes | None = None
        # The cube index of batch distances: None until the first batch, False where none fits.
        self._batch: _Cubes | bool | None = None
        # The layout's share is checked when the share is known (choose_layout).
        if layout is not None and not layout.holds_for(n, d, layout.neighbour_share):
            layout = None
        # The cube index, built where it could be chosen.
        cubes = None
        if self._tree is not None and (layout is None or layout.cubes):
            cubes = _Cubes.of(X, self.threshold)
        # Between a scan and the tree (or cubes), the choice waits for the share of decisions
        # that read neighbours; until it is made, queries scan (the same answers).
        self._pending: tuple[NDArray[np.float64], QueryLayout | None, _Cubes | None] | None = None
        self._chosen = False
        if n > 0 and n * d <= _TREE_BEYOND:
            self._cols = np.array(X.T, dtype=np.float64, order="C")
            if n * (d + 4) > _SCAN_BUDGET:
                self._pending = (X, layout, cubes)
        elif cubes is not None and (layout is not None or self._cubes_are_faster(X, cubes)):
            self._cubes = cubes
        if neighbour_share is not None:
            self.choose_layout(neighbour_share)

    def choose_layout(self, neighbour_share: float) -> None:
        """Choose how queries are answered, for decisions of which ``neighbour_share`` read
        the nearest demonstrations too (see ``neighbour_share``); a test made with
        ``neighbour_share=None`` waits for this call (a policy makes it once its option
        classes are known, and builds the test before them, beside the option finder's forest).
        """
        if self._chosen:
            raise ValueError(
                "this novelty test's layout is chosen already (made with a neighbour_share)"
            )
        _check_share(neighbour_share)
        self._chosen = True
        self._neighbour_share = float(neighbour_share)
        if self._pending is None:
            return
        X, layout, cubes = self._pending
        self._pending = None
        n, d = X.shape
        if layout is not None and not layout.holds_for(n, d, self._neighbour_share):
            layout = None
        if layout is not None:
            scan, self._nearest_first, by_cubes = layout.scan, layout.nearest_first, layout.cubes
        else:
            if cubes is None and self._tree is not None:
                cubes = _Cubes.of(X, self.threshold)
            scan, by_cubes = self._time_layout(X, cubes)
        if not scan:
            self._cols = None
            self._cubes = cubes if by_cubes else None

    @property
    def tree(self) -> cKDTree | None:
        """The KD-tree over the demonstrated states (``None`` without any)."""
        return self._tree

    @property
    def layout(self) -> QueryLayout:
        """How this test answers queries (scan, tree or cube index), for the next retrain."""
        return QueryLayout(
            n_samples=self.n_samples,
            n_features=0 if self._tree is None else int(self._tree.m),
            scan=self._cols is not None,
            nearest_first=self._nearest_first,
            cubes=self._cubes is not None,
            neighbour_share=self._neighbour_share,
        )

    def _time_layout(
        self, X: NDArray[np.float64], cubes: _Cubes | None, k: int = 12
    ) -> tuple[bool, bool]:
        """Time the ways of answering a query on a few demonstrations (best of two rounds
        each) and keep the one a decision costs least by: (scan, cubes).

        Decisions are weighed as ``neighbour_share`` of them read the ``k`` nearest
        demonstrations as well as the nearest distance. A scan answers both at once (the ``k``
        by partitioning its distances). The tree answers the distance alone with one query for
        the nearest, and the ``k`` with one query for them (``NoveltyTest.query(eager=True)``);
        the cube index answers the distance alone.
        """
        probes = X[np.linspace(0, X.shape[0] - 1, 8).astype(np.intp)]
        cols, tree = self._cols, self._tree
        assert cols is not None and tree is not None
        kk = min(k, X.shape[0] - 1)

        def scan() -> None:
            for p in probes:
                squared_distances_cols(cols, p).min()

        def scan_k() -> None:
            for p in probes:
                squared_distances_cols(cols, p).argpartition(kk)

        def search() -> None:
            for p in probes:
                tree.query(p, k=kk + 1)

        def search_one() -> None:
            for p in probes:
                tree.query(p, k=1)

        runs = {"scan": scan, "scan_k": scan_k, "tree": search, "one": search_one}
        if cubes is not None:

            def look_up() -> None:
                for p in probes:
                    cubes.nearest_d2(p)

            runs["cubes"] = look_up
        t = _best_times(runs)
        share = self._neighbour_share
        cost = {
            "scan": (1.0 - share) * t["scan"] + share * t["scan_k"],
            "tree": (1.0 - share) * t["one"] + share * t["tree"],
        }
        if cubes is not None:
            cost["cubes"] = (1.0 - share) * t["cubes"] + share * t["tree"]
        best = min(cost, key=cost.__getitem__)
        return best == "scan", best == "cubes"

    def _distance_from_cubes(
        self, X: NDArray[np.float64], cubes: _Cubes, out: NDArray[np.float64]
    ) -> int:
        """Fill ``out`` with the nearest distances of the first states of ``X`` from the cubes,
        as the bounded tree search gives them (to the bit within the threshold), and return
        how many: the tree answers the rest, from the first block whose states have too many
        candidates on (:data:`_BATCH_PAIRS`)."""
        for i in range(0, X.shape[0], _BATCH_ROWS):
            block = X[i : i + _BATCH_ROWS]
            d2 = cubes.nearest_d2_many(block)
            if d2 is None:
                return i
            out[i : i + block.shape[0]] = np.sqrt(d2)
        return X.shape[0]

    def _batch_cubes(self) -> _Cubes | None:
        """The cube index for batches of states (built on the first, from any number of
        points), or ``None`` where cubes cannot index the demonstrations."""
        if self._batch is None:
            cubes = self._cubes
            tree = self._tree
            if cubes is None and tree is not None:
                cubes = _Cubes.of(np.asarray(tree.data), self.threshold, min_points=1)
            # Listed now, not inside the first block's timing.
            listed = cubes is not None and cubes.listing() is not None
            self._batch = cubes if listed else False
        return self._batch if isinstance(self._batch, _Cubes) else None

    def __getstate__(self) -> dict[str, object]:
        # The cube index is rebuilt from the tree's points on loading (a few ms for 20k
        # demonstrations), not stored: it would add 24 bytes a demonstration to every pickle.
        state = self.__dict__.copy()
        state["_cubes"] = self._cubes is not None
        state["_batch"] = None
        state["_pending"] = None  # a choice still to make: the test keeps scanning
        return state

    def __setstate__(self, state: dict[str, object]) -> None:
        kept = bool(state.pop("_cubes", False))  # a test pickled before the index had none
        state.setdefault("_batch", None)
        state.setdefault("_neighbour_share", 0.0)  # a test pickled before the share
        state.setdefault("_pending", None)
        state.setdefault("_chosen", True)
        self.__dict__.update(state)
        tree = self._tree
        self._cubes = (
            _Cubes(np.asarray(tree.data), self.threshold) if kept and tree is not None else None
        )

    def _cubes_are_faster(self, X: NDArray[np.float64], cubes: _Cubes, k: int = 12) -> bool:
        """Time the cube index and the tree query a decision would make instead, on a few
        demonstrations (best of two rounds each)."""
        probes = X[np.linspace(0, X.shape[0] - 1, 8).astype(np.intp)]
        tree = self._tree
        assert tree is not None
        kk = 1 if self._nearest_first else min(k, X.shape[0])

        def search() -> None:
            for p in probes:
                tree.query(p, k=kk)

        def look_up() -> None:
            for p in probes:
                cubes.nearest_d2(p)

        best = _best_times({"tree": search, "cubes": look_up})
        return best["cubes"] < best["tree"]

    def distance(self, X: ArrayLike, *, exact: bool = True) -> NDArray[np.float64]:
        """Distance from each row of ``X`` to its nearest demonstrated state.

        With ``exact=False`` a distance beyond the threshold comes back as ``inf`` (those up to
        it exactly, 0 included, as ``decide`` computes them): all the
        novelty test needs, and a bounded KD-tree search prunes most of the tree (0.69 s ->
        0.39 s for 10^6 states against the 954-point obstacle library, measured here). In at
        most three features the candidates then lie in a state's own cube of side the
        threshold or its neighbours, and whole blocks of states are answered from those
        cubes' points (:meth:`_Cubes.nearest_d2_many`) where that is faster than the tree.
        """
        X = np.atleast_2d(np.asarray(X, dtype=np.float64))
        if self._tree is None:
            return np.full(X.shape[0], np.inf)
        # cKDTree keeps neighbours strictly closer than the bound: nudge it past the threshold
        # so a distance equal to the threshold (not novel) is still returned exactly, and keep
        # it where its square is not 0 (a threshold of 0: duplicated states only).
        bound = np.inf if exact else np.nextafter(max(self.threshold, _MIN_BOUND), np.inf)
        out = np.empty(X.shape[0])
        cubes = None if exact else self._batch_cubes()
        done = 0 if cubes is None else self._distance_from_cubes(X, cubes, out)
        # The rest from the tree, _QUERY_ROWS states a query.
        for i in range(done, X.shape[0], _QUERY_ROWS):
            block = X[i : i + _QUERY_ROWS]
            dist, _ = self._tree.query(block, k=1, distance_upper_bound=bound)
            out[i : i + block.shape[0]] = dist
        if not exact:
            out[out > self.threshold] = np.inf
        return out

    def nearest(
        self, x: NDArray[np.float64], k: int = 1
    ) -> tuple[NDArray[np.float64], NDArray[np.intp]]:
        """The ``k`` nearest demonstrated states to one state ``x``: distances and indices.

        Distances come sorted and are the KD-tree's to the bit (the scan computes them in the
        tree's order of operations, :mod:`choicelfd._distances`); the indices are the tree's
        set. Where the ``k``-th nearest ties with the next one, which of them is returned is
        the tree's choice, so the tree is asked. Among equally distant neighbours inside the
        ``k`` the order may differ from the tree's.
        """
        return self.query(x, k).nearest()

    def query(self, x: NDArray[np.float64], k: int = 1, *, eager: bool = False) -> NearestQuery:
        """One state's nearest demonstrations, for the distance and up to ``k`` neighbours.

        ``eager`` says the ``k`` neighbours will be read: a test that would answer the distance
        first (from the cube index, or a tree query for one neighbour) asks the tree for the
        ``k`` at once, and reads the distance from them.

        For few points one ``cKDTree.query`` is mostly call overhead, so while
        ``n_samples * (n_features + 4) <= 10,000`` the points are scanned (feature by feature,
        once: :attr:`NearestQuery.distance` is the scan's minimum and
        :meth:`NearestQuery.nearest` partitions the same distances); beyond
        ``n_samples * n_features = 4,000,000`` the tree is asked once for ``k`` neighbours; in
        between, whichever of the two was faster on a few demonstrations when the test was
        built (measurements at ``_SCAN_BUDGET``; ``make bench``). The answer is the same.
        """
        return NearestQuery(self, x, min(int(k), self.n_samples), eager=eager)

    def is_novel(self, distance: ArrayLike) -> NDArray[np.bool_]:
        """Whether each distance exceeds the threshold."""
        return np.asarray(distance, dtype=np.float64) > self.threshold


class NearestQuery:
    """The nearest demonstrations of one state, from one scan or one tree query.

    Made by :meth:`NoveltyTest.query`. :attr:`distance` is the nearest one's distance;
    :meth:`nearest` the ``k`` nearest, sorted, partitioned from the same scan or read from the
    same tree query. The tree is asked for the nearest first and for ``k`` only if
    :meth:`nearest` is called (a novel state), so most decisions pay for one neighbour (in
    16-32 features on the obstacle states a search for twelve cost 3-6x one for the nearest); a
    query made ``eager`` (a state in an option class whose rule reads neighbours) asks for the
    ``k`` at once.
    """

    __slots__ = ("_d2", "_k", "_result", "_test", "_x", "distance")

    def __init__(
        self, test: NoveltyTest, x: NDArray[np.float64], k: int, *, eager: bool = False
    ) -> None:
        self._test, self._x, self._k = test, x, k
        self._result: tuple[NDArray[np.float64], NDArray[np.intp]] | None = None
        self._d2: NDArray[np.float64] | None = None
        if test._cols is not None and k >= 1:
            self._d2 = squared_distances_cols(test._cols, x)
            self.distance = float(np.sqrt(self._d2.min()))
            return
        if eager and k > 1 and test._tree is not None:  # the k neighbours will be read
            self._result = self._tree_query(k)
            self.distance = float(self._result[0][0])
            return
        if test._cubes is not None and k >= 1:
            # The nearest distance from the cubes when it is within the threshold (the k
            # nearest, if asked for, from the tree); beyond it, the tree as below.
            distance = float(np.sqrt(test._cubes.nearest_d2(x)))
            if distance <= test.threshold:
                self.distance = distance
                return
        if test._tree is None:
            self.distance = float("inf")
            self._result = (np.full(1, np.inf), np.zeros(1, dtype=np.intp))
        elif test._nearest_first and k > 1:  # the k neighbours only when asked for
            self.distance = float(test._tree.query(x, k=1)[0])
        else:
            self._result = self._tree_query(k)
            self.distance = float(self._result[0][0])

    def _tree_query(self, k: int) -> tuple[NDArray[np.float64], NDArray[np.intp]]:
        dist, idx = self._test._tree.query(self._x, k=k)  # type: ignore[union-attr]
        return np.atleast_1d(dist), np.atleast_1d(np.asarray(idx, dtype=np.intp))

    def nearest(self, k: int | None = None) -> tuple[NDArray[np.float64], NDArray[np.intp]]:
        """The ``k`` nearest demonstrations (default: the ``k`` of the query), sorted distances
        and indices (see :meth:`NoveltyTest.nearest`).

        Another ``k`` than the query's is answered from the same scan where there is one, else
        by one more tree search.
        """
        if k is not None and min(int(k), self._test.n_samples) != self._k:
            k = min(int(k), self._test.n_samples)
            if self._test._tree is None or k < 1:
                return np.full(1, np.inf), np.zeros(1, dtype=np.intp)
            return self._from_scan(k) if self._d2 is not None else self._tree_query(k)
        if self._result is None:
            k = self._k
            self._result = self._from_scan(k) if self._d2 is not None else self._tree_query(k)
        return self._result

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
        # A tie at the k-th neighbour: the tree decides which one is returned.
        return self._tree_query(k)
