"""Every point against every other, by blocks of a BLAS product: the ``"brute"`` route of the
all-points questions (each point's nearest points, every pair within a radius).

In many features a KD-tree prunes little and its queries approach a scan each, point by point.
These kernels form the squared distances of a block of rows to all points from the squared
norms and one matrix product (memory bounded by the block), pick the candidates from them with a
margin for the product's rounding, and compute each candidate's squared distance again from its
differences, as the KD-tree's answers are checked against. A row where two of the distances it
returns are equal to within :data:`TIE_RTOL`, or where the margin leaves the choice open, is
reported, so that the caller asks the KD-tree for it (its choice among tied points).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

__all__ = ["TIE_RTOL", "brute_kneighbors", "brute_pairs"]

#: Two squared distances this close (relative) count as tied: their order is the KD-tree's.
TIE_RTOL = 1e-12
# Entries of one block of the (rows, points) matrix of squared distances (8 MiB).
_BLOCK = 1 << 20
# Candidates per row beyond those asked for, so the margin rarely leaves a row open.
_EXTRA = 2


def _centred(X: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """``X`` centred on its mean (smaller norms, a smaller rounding of the product) and each
    row's squared norm."""
    C = X - X.mean(axis=0)
    return C, np.einsum("ij,ij->i", C, C)


def _block_sq(
    C: NDArray[np.float64], sq: NDArray[np.float64], a: int, b: int, start: int = 0
) -> NDArray[np.float64]:
    """Squared distances of rows ``a:b`` of the centred points ``C`` to the points from
    ``start`` on, from their norms ``sq`` and one matrix product (rounded: see :func:`_margin`)."""
    d2 = C[a:b] @ C[start:].T
    d2 *= -2.0
    d2 += sq[a:b, None]
    d2 += sq[None, start:]
    return d2


def _margin(sq: NDArray[np.float64], top: float, d: int) -> NDArray[np.float64]:
    """A bound on the rounding of ``|a|^2 + |b|^2 - 2 a.b`` for rows of squared norm ``sq``
    against points of squared norm at most ``top``, in ``d`` features."""
    return (16.0 * (d + 4) * np.finfo(np.float64).eps) * (sq + top)


def _exact_sq(
    X: NDArray[np.float64], rows: NDArray[np.intp], cols: NDArray[np.intp]
) -> NDArray[np.float64]:
    """Squared distances of ``X[rows]`` to ``X[cols]`` from their differences."""
    diff = X[cols] - (X[rows][:, None, :] if cols.ndim == 2 else X[rows])
    return np.einsum("...j,...j->...", diff, diff)


def brute_kneighbors(
    X: NDArray[np.float64], kk: int
) -> tuple[NDArray[np.intp], NDArray[np.float64], NDArray[np.intp]]:
    """Each point's ``kk`` nearest points (itself included), sorted: ``(neighbours, distances,
    open_rows)``.

    ``open_rows`` are the rows where two of the ``kk + 1`` nearest distances tie (to
    :data:`TIE_RTOL`) or the margin could not settle which are nearest: their neighbours here
    may differ from the KD-tree's choice, and the caller replaces them by the tree's.
    """
    n, d = X.shape
    want = min(kk + 1, n)  # one more than asked: whether the kk-th ties with the next
    take = min(want + _EXTRA, n)
    C, sq = _centred(X)
    top = float(sq.max())
    nb = np.empty((n, kk), dtype=np.intp)
    dist = np.empty((n, kk))
    open_rows: list[NDArray[np.intp]] = []
    rows = max(1, _BLOCK // n)
    for a in range(0, n, rows):
        b = min(n, a + rows)
        d2 = _block_sq(C, sq, a, b)
        idx = np.arange(a, b)
        if take < n:
            cand = np.argpartition(d2, take, axis=1)
            beyond = d2[np.arange(b - a), cand[:, take]]
            cand = cand[:, :take]
        else:
            cand = np.broadcast_to(np.arange(n), (b - a, n))
            beyond = np.full(b - a, np.inf)
        approx = np.take_along_axis(d2, cand, axis=1)
        approx.sort(axis=1)
        margin = _margin(sq[a:b], top, d)
        unsettled = approx[:, want - 1] + 2.0 * margin >= beyond
        exact = _exact_sq(X, idx, cand)
        order = np.argsort(exact, axis=1, kind="stable")[:, :want]
        cand = np.take_along_axis(cand, order, axis=1)
        exact = np.take_along_axis(exact, order, axis=1)
        tied = (exact[:, 1:] - exact[:, :-1] <= TIE_RTOL * exact[:, 1:]).any(axis=1)
        nb[a:b], dist[a:b] = cand[:, :kk], np.sqrt(exact[:, :kk])
        open_rows.append(idx[tied | unsettled])
    return nb, dist, np.concatenate(open_rows)


def brute_pairs(
    X: NDArray[np.float64], radius: float
) -> tuple[NDArray[np.intp], NDArray[np.intp], NDArray[np.float64]]:
    """Every pair ``i < j`` of points with squared distance (from their differences) at most
    ``radius**2``: ``(i, j, squared distance)``, ordered by ``i`` then ``j``."""
    n, d = X.shape
    r2 = float(radius) ** 2
    C, sq = _centred(X)
    top = float(sq.max())
    out_i, out_j, out_sq = [], [], []
    rows = max(1, _BLOCK // max(n, 1))
    for a in range(0, n, rows):
        b = min(n, a + rows)
        d2 = _block_sq(C, sq, a, b, start=a)  # against the points from its first row on
        d2 -= _margin(sq[a:b], top, d)[:, None]
        r, c = np.nonzero(d2 <= r2)
        i, j = r + a, c + a
        keep = j > i
        i, j = i[keep], j[keep]
        s = _exact_sq(X, i, j)
        close = s <= r2
        out_i.append(i[close])
        out_j.append(j[close])
        out_sq.append(s[close])
    if not out_i:
        empty = np.empty(0, dtype=np.intp)
        return empty, empty, np.empty(0)
    return (
        np.concatenate(out_i).astype(np.intp),
        np.concatenate(out_j).astype(np.intp),
        np.concatenate(out_sq),
    )
