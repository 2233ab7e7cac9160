"""Per-feature sums, means, variances and ranges of the states, an array (n_samples, n_features).

numpy reduces a C-ordered ``(n, d)`` array over axis 0 row by row, with an inner loop ``d``
long: for the few features of a policy's states that is far slower than one BLAS product with
a vector of ones, or than one strided pass per feature (measured: docs/performance.md). A
retrain takes such reductions a few dozen times (k-means, the mixtures' scales and priors, the
cube index). The product sums in another order than numpy's, which differs by rounding only.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

__all__ = ["column_max", "column_mean", "column_min", "column_sum", "column_var"]

#: Features up to which a minimum or maximum is taken feature by feature (beyond, numpy's
#: reduction over axis 0 is the faster; measured: docs/performance.md).
_BY_FEATURE_UP_TO = 16


def column_sum(X: NDArray[np.float64]) -> NDArray[np.float64]:
    """``X.sum(axis=0)``, as one matrix-vector product."""
    return np.ones(X.shape[0]) @ X


def column_mean(X: NDArray[np.float64]) -> NDArray[np.float64]:
    """``X.mean(axis=0)`` (NaN for no states, as numpy gives without its warning)."""
    n = X.shape[0]
    return column_sum(X) / n if n else np.full(X.shape[1], np.nan)


def column_var(X: NDArray[np.float64]) -> NDArray[np.float64]:
    """``X.var(axis=0)``: the mean squared deviation from the mean, in two passes."""
    n = X.shape[0]
    if not n:
        return np.full(X.shape[1], np.nan)
    centred = X - column_sum(X) / n
    centred *= centred
    return column_sum(centred) / n


def column_min(X: NDArray) -> NDArray:
    """``X.min(axis=0)`` (at least one state)."""
    if X.shape[1] > _BY_FEATURE_UP_TO:
        return X.min(axis=0)
    return np.array([X[:, j].min() for j in range(X.shape[1])], dtype=X.dtype)


def column_max(X: NDArray) -> NDArray:
    """``X.max(axis=0)`` (at least one state)."""
    if X.shape[1] > _BY_FEATURE_UP_TO:
        return X.max(axis=0)
    return np.array([X[:, j].max() for j in range(X.shape[1])], dtype=X.dtype)
