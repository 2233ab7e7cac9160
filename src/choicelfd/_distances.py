"""Squared Euclidean distances computed exactly as ``scipy.spatial.cKDTree`` computes them.

cKDTree sums the squared coordinate differences of a pair of points in four interleaved lanes
(coordinates ``0, 4, 8, ...`` in the first, ``1, 5, 9, ...`` in the second, ...), adds the lanes
as ``((s0 + s1) + s2) + s3`` and then the remaining ``n_features % 4`` coordinates one by one.
:func:`squared_distances` does the same arithmetic on whole arrays, so a scan over the points
and a tree query return the same distances to the bit at any dimension (tested), and a fast
path may answer from a scan where the reference asks the tree. (A plain left-to-right sum
agrees only below four features.)
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

__all__ = ["lane_sum", "squared_distances", "squared_distances_cols"]


def lane_sum(sq: NDArray[np.float64]) -> NDArray[np.float64]:
    """Row sums of squared differences ``sq`` (n, n_features) in cKDTree's order."""
    d = sq.shape[1]
    n4 = d - d % 4
    if n4:
        lanes = []
        for lane in range(4):
            acc = sq[:, lane].copy()
            for j in range(lane + 4, n4, 4):
                acc += sq[:, j]
            lanes.append(acc)
        s = lanes[0] + lanes[1]
        s += lanes[2]
        s += lanes[3]
    else:
        s = sq[:, 0].copy()
    for j in range(max(n4, 1), d):
        s += sq[:, j]
    return s


def squared_distances(P: NDArray[np.float64], x: NDArray[np.float64]) -> NDArray[np.float64]:
    """Squared distances from ``x`` (n_features,) to every row of ``P`` (n, n_features).

    Bit for bit the squared distances cKDTree compares (its square root is what a query
    returns).
    """
    diff = P - x
    diff *= diff
    return lane_sum(diff)


def squared_distances_cols(
    cols: NDArray[np.float64], x: NDArray[np.float64]
) -> NDArray[np.float64]:
    """:func:`squared_distances` from points stored feature by feature, ``cols`` (d, n).

    For a few features and one state this column layout is faster (no ``(n, d)`` temporary).
    """
    d = cols.shape[0]
    n4 = d - d % 4
    if n4:
        lanes = []
        for lane in range(4):
            acc = cols[lane] - x[lane]
            acc *= acc
            for j in range(lane + 4, n4, 4):
                step = cols[j] - x[j]
                step *= step
                acc += step
            lanes.append(acc)
        s = lanes[0] + lanes[1]
        s += lanes[2]
        s += lanes[3]
    else:
        s = cols[0] - x[0]
        s *= s
    for j in range(max(n4, 1), d):
        step = cols[j] - x[j]
        step *= step
        s += step
    return s
