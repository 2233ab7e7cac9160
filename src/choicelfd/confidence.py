"""Confidence thresholds, the label compatibility rule and the novelty (distance) test.

Pure functions over any policy classifier's output ``(label, confidence, boundary)``:

- :func:`boundary_thresholds`: one threshold per decision boundary, the mean confidence of the
  training points that boundary misclassified, 0 when it misclassified none (paper, section IV-A;
  ALGORITHM.md, section 2).
- :func:`compatible`: labels are sets of actions; a point is not misclassified by a label that
  contains its own, or that its own contains (paper, section V, the option-class rule).
- :func:`mean_nearest_neighbor_distance` and :class:`NoveltyTest`: a state far from every
  demonstration asks for help however confident the classifier is (ALGORITHM.md, section 3).
"""

from __future__ import annotations

from collections.abc import Hashable, Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial import cKDTree

__all__ = [
    "NoveltyTest",
    "boundary_thresholds",
    "compatibility_matrix",
    "compatible",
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


class NoveltyTest:
    """Request a demonstration for states far from all data: ``distance > multiplier * d_mean``.

    Parameters
    ----------
    X : array-like of shape (n_samples, n_features)
        The demonstrated states.
    multiplier : float
        Scale of the threshold in units of the mean nearest-neighbour distance.
    tree : cKDTree, optional
        A tree already built over ``X``.

    Attributes
    ----------
    threshold : float
        ``multiplier`` times the mean nearest-neighbour distance; with no data, every state is
        novel (the first states always ask).
    """

    def __init__(self, X: ArrayLike, multiplier: float, tree: cKDTree | None = None) -> None:
        X = np.asarray(X, dtype=np.float64)
        self._tree = cKDTree(X) if tree is None and X.shape[0] else tree
        self.mean_distance = mean_nearest_neighbor_distance(X, self._tree)
        self.threshold = multiplier * self.mean_distance
        self.n_samples = X.shape[0]

    def distance(self, X: ArrayLike, *, exact: bool = True) -> NDArray[np.float64]:
        """Distance from each row of ``X`` to its nearest demonstrated state.

        With ``exact=False`` a distance beyond the threshold comes back as ``inf``: all the
        novelty test needs, and a bounded KD-tree search prunes most of the tree (0.69 s ->
        0.39 s for 10^6 states against the 954-point obstacle library, measured here).
        """
        X = np.atleast_2d(np.asarray(X, dtype=np.float64))
        if self._tree is None:
            return np.full(X.shape[0], np.inf)
        if exact:
            return self._tree.query(X, k=1)[0]
        # cKDTree keeps neighbours strictly closer than the bound: nudge it past the threshold
        # so a distance equal to the threshold (not novel) is still returned exactly.
        bound = np.nextafter(self.threshold, np.inf)
        return self._tree.query(X, k=1, distance_upper_bound=bound)[0]

    def is_novel(self, distance: ArrayLike) -> NDArray[np.bool_]:
        """Whether each distance exceeds the threshold."""
        return np.asarray(distance, dtype=np.float64) > self.threshold
