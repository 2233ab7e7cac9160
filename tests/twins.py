"""Straightforward twins of the acceleration wing (:mod:`choicelfd.accel`), for the tests.

Each twin computes what a part of the wing computes, the plain way: every distance and a full
sort for the nearest neighbours, scikit-learn's ``GaussianMixture`` for the mixtures' EM, the
estimators' own ``predict_proba`` for the compiled forest, ``einsum`` and ``logsumexp`` for the
component table. The wing's tests compare the two.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray


def all_distances(X: NDArray[np.float64], x: NDArray[np.float64]) -> NDArray[np.float64]:
    """The distance from one state ``x`` to every point of ``X``."""
    return np.sqrt(((X - x) ** 2).sum(axis=1))


def kneighbors(
    X: NDArray[np.float64], x: NDArray[np.float64], k: int
) -> tuple[NDArray[np.float64], NDArray[np.intp]]:
    """The ``k`` nearest points of ``X`` to ``x`` by a full sort: distances and indices."""
    dist = all_distances(X, x)
    order = np.argsort(dist, kind="stable")[:k]
    return dist[order], order


def ties_at_k(X: NDArray[np.float64], x: NDArray[np.float64], k: int) -> bool:
    """Whether the ``k``-th nearest point to ``x`` ties with the next one (which of them is
    returned is then the KD-tree's choice)."""
    dist = np.sort(all_distances(X, x))
    return k < dist.size and bool(np.isclose(dist[k - 1], dist[k], rtol=1e-12, atol=0))


def nearest_distances(
    X: NDArray[np.float64], Q: NDArray[np.float64], bound: float | None = None
) -> NDArray[np.float64]:
    """Each row of ``Q``'s distance to its nearest point of ``X``; beyond ``bound``, inf."""
    out = (
        np.array([all_distances(X, q).min() for q in Q]) if X.shape[0] else np.full(len(Q), np.inf)
    )
    if bound is not None:
        out[out > bound] = np.inf
    return out
