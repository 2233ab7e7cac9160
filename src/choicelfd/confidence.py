"""Confidence thresholds and the label compatibility rule.

Pure functions over any policy classifier's output ``(label, confidence, boundary)``:

- :func:`boundary_thresholds`: one threshold per decision boundary, the mean confidence of the
  training points that boundary misclassified, 0 when it misclassified none (paper, section IV-A;
  ALGORITHM.md, section 2).
- :func:`compatible`: labels are sets of actions; a point is not misclassified by a label that
  contains its own, or that its own contains (paper, section V, the option-class rule).

The novelty (distance) test is :mod:`choicelfd.novelty`.
"""

from __future__ import annotations

from collections.abc import Hashable, Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "boundary_thresholds",
    "compatibility_matrix",
    "compatible",
    "is_confident",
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
