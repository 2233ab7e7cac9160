"""The cube index: points of few features binned in cubes, for nearest distances within a side.

The novelty test asks of a state the distance to its nearest demonstration, and needs it exactly
only within its threshold (beyond, the state is novel whatever the distance). Binned in cubes of
side the threshold, the demonstrations within it of a state lie in the state's own cube or one
of its ``3^d - 1`` neighbours, so in few features a lookup reads a handful of points.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from choicelfd.accel.columns import column_max, column_min

__all__ = ["MAX_FEATURES", "Cubes"]

#: The most features a cube index serves (a state's neighbouring cubes number ``3^d``).
MAX_FEATURES = 3
# The cubes' side is the asked side widened by this much: a point within the side then lies,
# whatever the rounding of the divisions, in the state's own cube or a neighbour.
_WIDEN = 1e-6
# nearest_d2_many lists at most _BATCH_CUBES cubes or 8 a point (the list of where each cube's
# points start, 8 bytes a cube), and answers a block only while its states have at most
# _BATCH_PAIRS candidate points each on average (beyond, the KD-tree is the faster; docs,
# Performance).
_BATCH_CUBES = 1 << 20
_BATCH_PAIRS = 8


class Cubes:
    """Points of at most three features binned in cubes of side ``h``, sorted by cube.

    A point within ``h`` of a state lies in the state's cube or one of its neighbours; in
    row-major order the three neighbours along the last feature are consecutive, so the
    candidates are ``3^(d-1)`` runs of the sorted points. :meth:`nearest_d2` answers one state
    in plain Python on those few points, :meth:`nearest_d2_many` a block of states in
    whole-array operations (the cost against the KD-tree: docs, Performance).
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
        self._h = h * (1.0 + _WIDEN)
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
        array of (state, point) pairs; their squared distances are reduced to each state's
        smallest.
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
        for j in range(d):
            diff = columns[j].take(pos)
            diff -= np.ascontiguousarray(X[:, j]).take(state)
            diff *= diff
            d2 += diff  # 0 + s is s: the first feature's square as it is
        out = np.full(m, np.inf)
        np.minimum.at(out, state, d2)
        return out

    @staticmethod
    def fits(X: NDArray[np.float64], h: float) -> bool:
        """Whether cubes of side ``h`` can index ``X``: at most :data:`MAX_FEATURES` features,
        at least one point, a finite positive side and cube numbers that fit in 62 bits."""
        n, d = X.shape
        if not (1 <= d <= MAX_FEATURES and n >= 1 and np.isfinite(h) and h > 0):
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


# The smallest squared distance from a state to the points of some runs, per number of features
# (unrolled: a generic loop over the features costs several times more per point).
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
