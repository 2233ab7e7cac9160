"""A compiled, read-only view of a fitted scikit-learn tree or forest classifier.

:class:`CompiledForest` lays the nodes of every tree of a fitted ``RandomForestClassifier``,
``ExtraTreesClassifier``, ``DecisionTreeClassifier`` or ``ExtraTreeClassifier`` out in flat
arrays, and classifies a few states by walking all the trees at once, one level per numpy step:
``node = left[node] + (x[feature[node]] > threshold[node])``. Each tree is renumbered breadth
first so that a node's two children sit side by side (the right one is ``left + 1``), and a leaf
points to itself with an infinite threshold, so a walk that reached its leaf stays there.

It computes scikit-learn's numbers exactly, not approximately: the state is cast to float32 and
compared with the float64 thresholds as ``Tree.apply`` does, each tree's probabilities are its
leaf's ``tree_.value`` (already class fractions), and a forest's are their sum, tree by tree in
the order of ``estimators_`` starting from zero, divided by the number of trees, as
``ForestClassifier.predict_proba`` does with ``n_jobs=1``. The results are bitwise identical
(``tests/classifiers/test_forest.py``). Blocks of many states go through each tree's
``tree_.apply`` (compiled, without the estimators' per-call validation and joblib dispatch), with
the same summation.

States with NaN or with values beyond float32's range are refused with a ``ValueError``, as
scikit-learn refuses the latter. scikit-learn's trees would send a NaN down the side
``tree_.missing_go_to_left`` names; the policy and ``ProbabilisticClassifier`` refuse NaN
states before they get here, so the walk does not carry that test.
"""

# Hand-written because it beats the library by far on one state (scikit-learn's predict_proba
# validates its input, dispatches through joblib and validates each tree's call; the figures are
# in the docs, Performance, and make bench's forest case). Blocks beyond a few states use
# scikit-learn's own compiled tree_.apply.

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray
from sklearn.ensemble import ExtraTreesClassifier, RandomForestClassifier
from sklearn.tree import DecisionTreeClassifier, ExtraTreeClassifier

__all__ = ["CompiledForest", "compilable"]

#: Estimator types whose ``predict_proba`` the view reproduces (exact types: a subclass may
#: override ``predict_proba``).
_FORESTS = (RandomForestClassifier, ExtraTreesClassifier)
_TREES = (DecisionTreeClassifier, ExtraTreeClassifier)

#: Up to this many (state, tree) pairs a batch is walked in numpy; beyond, each tree's compiled
#: ``apply`` is cheaper than numpy's per-level calls.
_WALK_MAX_PAIRS = 512

_NOT_FINITE = (
    "X must hold finite values within float32's range (about 3.4e38) for a tree classifier, "
    "got NaN, infinity or a value too large"
)

#: The walk checks whether every tree has reached its leaf once in this many levels.
_EXIT_EVERY = 4


def compilable(estimator: Any) -> bool:
    """Whether ``estimator`` is a fitted single-output tree or forest the view reproduces."""
    if type(estimator) not in _FORESTS + _TREES:
        return False
    return hasattr(estimator, "n_outputs_") and estimator.n_outputs_ == 1


def _breadth_first(tree: Any) -> tuple[NDArray[np.intp], NDArray[np.intp]]:
    """The nodes of a ``tree_`` in breadth-first order, children side by side.

    Returns ``order`` (the original node at each new position) and ``new`` (the new position of
    each original node).
    """
    left, right = tree.children_left, tree.children_right
    order = [np.zeros(1, dtype=np.intp)]
    frontier = order[0]
    while True:
        inner = frontier[left[frontier] >= 0]
        if inner.size == 0:
            break
        frontier = np.empty(2 * inner.size, dtype=np.intp)
        frontier[0::2] = left[inner]
        frontier[1::2] = right[inner]
        order.append(frontier)
    flat = np.concatenate(order)
    new = np.empty(tree.node_count, dtype=np.intp)
    new[flat] = np.arange(flat.size)
    return flat, new


@dataclass(frozen=True, eq=False)
class CompiledForest:
    """The trees of a fitted tree or forest classifier in flat arrays (see the module).

    Attributes
    ----------
    left : ndarray of shape (n_nodes,)
        A node's left child (its right child is the next node); a leaf's own index.
    feature : ndarray of shape (n_nodes,)
        The feature a node tests (0 at a leaf).
    threshold : ndarray of shape (n_nodes,)
        A node goes right when ``float32(x[feature]) > threshold``; ``inf`` at a leaf.
    value : ndarray of shape (n_nodes, n_classes)
        Each node's class fractions, ``tree_.value[:, 0, :]``.
    roots : ndarray of shape (n_trees,)
        The root of each tree.
    positions : tuple of ndarray
        Each tree's map from its own node numbers to the flat arrays.
    depth : int
        The deepest tree's depth: the walk's number of levels at most.
    average : bool
        A forest (the trees' mean); else a single tree.
    estimators : tuple
        The fitted trees, whose ``apply`` classifies large blocks.
    """

    left: NDArray[np.intp]
    feature: NDArray[np.intp]
    threshold: NDArray[np.float64]
    value: NDArray[np.float64]
    roots: NDArray[np.intp]
    positions: tuple[NDArray[np.intp], ...]
    depth: int
    average: bool
    estimators: tuple[Any, ...]

    @classmethod
    def build(cls, estimator: Any) -> CompiledForest:
        """Lay out a fitted tree or forest classifier (see :func:`compilable`)."""
        if not compilable(estimator):
            raise TypeError(
                "estimator must be a fitted single-output RandomForestClassifier, "
                "ExtraTreesClassifier, DecisionTreeClassifier or ExtraTreeClassifier, got "
                f"{type(estimator).__name__}"
            )
        average = type(estimator) in _FORESTS
        trees = tuple(estimator.estimators_) if average else (estimator,)
        n_classes = int(estimator.n_classes_)
        lefts, features, thresholds, values, roots, positions = [], [], [], [], [], []
        start = 0
        for est in trees:
            tree = est.tree_
            order, new = _breadth_first(tree)
            leaf = tree.children_left[order] < 0
            own = np.arange(start, start + tree.node_count)
            child = new[np.maximum(tree.children_left[order], 0)] + start
            lefts.append(np.where(leaf, own, child))
            features.append(np.where(leaf, 0, tree.feature[order]))
            thresholds.append(np.where(leaf, np.inf, tree.threshold[order]))
            values.append(tree.value[order, 0, :n_classes])
            roots.append(start)
            positions.append(new + start)
            start += tree.node_count
        return cls(
            left=np.concatenate(lefts).astype(np.intp),
            feature=np.concatenate(features).astype(np.intp),
            threshold=np.concatenate(thresholds).astype(np.float64),
            value=np.ascontiguousarray(np.concatenate(values), dtype=np.float64),
            roots=np.asarray(roots, dtype=np.intp),
            positions=tuple(positions),
            depth=max(int(est.tree_.max_depth) for est in trees),
            average=average,
            estimators=trees,
        )

    @property
    def n_trees(self) -> int:
        """The number of trees."""
        return int(self.roots.size)

    def predict_proba_one(self, x: NDArray[np.float64]) -> NDArray[np.float64]:
        """Class probabilities of one state of shape (n_features,), as scikit-learn gives them."""
        x32 = np.asarray(x, dtype=np.float32)
        if not all(map(math.isfinite, x32.tolist())):  # cheaper than numpy on a few values
            raise ValueError(_NOT_FINITE)
        # The float32 values held in float64 (exactly): comparing them with the float64
        # thresholds is the trees' comparison, without a mixed-type ufunc at every level.
        x64 = x32.astype(np.float64)
        left, feature, threshold = self.left, self.feature, self.threshold
        node = self.roots
        for level in range(self.depth):
            t = threshold[node]
            if level % _EXIT_EVERY == _EXIT_EVERY - 1 and not np.count_nonzero(np.isfinite(t)):
                break  # every tree is at its leaf
            node = left[node] + (x64[feature[node]] > t)
        return self._mean(self.value[node][None])[0]

    def predict_proba(self, X: NDArray[np.float64]) -> NDArray[np.float64]:
        """Class probabilities of states of shape (n_samples, n_features), as scikit-learn's."""
        X32 = _as_float32(X)
        n = X32.shape[0]
        if n * self.n_trees <= _WALK_MAX_PAIRS:
            return self._mean(self.value[self._walk_block(X32)])
        # Tree by tree through the compiled apply, summed in estimators_ order from zero.
        proba = np.zeros((n, self.value.shape[1]))
        for est, pos in zip(self.estimators, self.positions, strict=True):
            proba += self.value.take(pos.take(est.tree_.apply(X32)), axis=0)
        if self.average:
            proba /= self.n_trees
        return proba

    def _walk_block(self, X32: NDArray[np.float32]) -> NDArray[np.intp]:
        """The leaf of every (state, tree) pair of a small block, shape (n_samples, n_trees)."""
        n, d = X32.shape
        flat = X32.astype(np.float64).ravel()
        row = np.repeat(np.arange(n, dtype=np.intp) * d, self.n_trees)
        left, feature, threshold = self.left, self.feature, self.threshold
        node = np.tile(self.roots, n)
        for level in range(self.depth):
            t = threshold[node]
            if level % _EXIT_EVERY == _EXIT_EVERY - 1 and not np.count_nonzero(np.isfinite(t)):
                break
            node = left[node] + (flat[feature[node] + row] > t)
        return node.reshape(n, self.n_trees)

    def _mean(self, leaf_values: NDArray[np.float64]) -> NDArray[np.float64]:
        """Probabilities from the leaves' values, shape (n_samples, n_trees, n_classes).

        A forest sums its trees one after the other from zero, then divides by their number;
        ``cumsum`` adds in exactly that order (a ``sum`` may add pairwise).
        """
        if not self.average:
            return leaf_values[:, 0, :].copy()
        total = np.cumsum(leaf_values, axis=1)[:, -1, :]
        out: NDArray[np.float64] = total / self.n_trees
        return out


def _as_float32(X: NDArray[np.float64]) -> NDArray[np.float32]:
    """``X`` cast to float32, as the trees compare it; refuses NaN and values beyond float32."""
    X32 = np.asarray(X, dtype=np.float32)
    if not np.isfinite(X32).all():
        raise ValueError(_NOT_FINITE)
    return X32
