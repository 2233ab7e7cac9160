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
(``tests/accel/test_compiled_forest.py``).

A larger batch goes a block of rows at a time (:data:`BLOCK_ROWS`), blocks spread over threads:
each tree gives every row of a block its leaf, and the leaf's row of the tree's values is added
to the row's sum, tree after tree, so each row's sum is the same whatever the blocks or the
threads. The leaves come from the trees' cell tables (:class:`~choicelfd.accel.tree_grid.TreeGrid`)
where those are small, on forests of few features, else from each tree's compiled
``tree_.apply``; both release the GIL, so threads share the work. The working memory is a few
blocks of rows per thread, whatever the batch.

States with NaN or with values beyond float32's range are refused with a ``ValueError``, as
scikit-learn refuses the latter. scikit-learn's trees would send a NaN down the side
``tree_.missing_go_to_left`` names; the policy and ``ProbabilisticClassifier`` refuse NaN
states before they get here, so the walk does not carry that test.
"""

# Hand-written because it beats the library by far on one state (scikit-learn's predict_proba
# validates its input, dispatches through joblib and validates each tree's call; the figures are
# in the docs, Performance, and make bench's forest and forest_batch cases).

from __future__ import annotations

import math
from collections.abc import Callable, Iterator
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from functools import cached_property
from typing import Any

import numpy as np
from joblib import cpu_count, effective_n_jobs
from numpy.typing import NDArray
from sklearn.ensemble import ExtraTreesClassifier, RandomForestClassifier
from sklearn.tree import DecisionTreeClassifier, ExtraTreeClassifier

from choicelfd.accel.tree_grid import MAX_ENTRIES, TreeGrid

__all__ = ["CompiledForest", "compilable", "threads"]

#: Estimator types whose ``predict_proba`` the view reproduces (exact types: a subclass may
#: override ``predict_proba``).
_FORESTS = (RandomForestClassifier, ExtraTreesClassifier)
_TREES = (DecisionTreeClassifier, ExtraTreeClassifier)

_ROUTES = ("auto", "grid", "apply")

#: Up to this many (state, tree) pairs a batch is walked in numpy; beyond, each tree's compiled
#: ``apply`` is cheaper than numpy's per-level calls.
_WALK_MAX_PAIRS = 512

_NOT_FINITE = (
    "X must hold finite values within float32's range (about 3.4e38) for a tree classifier, "
    "got NaN, infinity or a value too large"
)

#: The walk checks whether every tree has reached its leaf once in this many levels.
_EXIT_EVERY = 4

#: Rows per block of a large batch: each block's working arrays stay in the cache, and the
#: working memory stays near a block per thread whatever the batch.
BLOCK_ROWS = 8192


def threads(n_jobs: int | None) -> int:
    """The number of threads for a batch, from a scikit-learn style ``n_jobs``.

    ``None``: every CPU this process may run on; otherwise joblib's count
    (:func:`joblib.effective_n_jobs`: ``-1`` every CPU, ``k < -1`` all but ``-k - 1``).
    """
    return cpu_count() if n_jobs is None else effective_n_jobs(n_jobs)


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
    depth : int
        The deepest tree's depth: the walk's number of levels at most.
    average : bool
        A forest (the trees' mean); else a single tree.
    estimators : tuple
        The fitted trees, whose ``apply`` classifies large blocks.
    tree_values : tuple of ndarray
        Each tree's class fractions by its own node numbers (those ``apply`` gives).
    n_features : int
        The number of features.
    route : {"auto", "grid", "apply"}
        How large blocks find their leaves: by the cell tables ("grid"), by each tree's
        ``apply`` ("apply"), or by the tables where they hold at most
        :data:`~choicelfd.accel.tree_grid.MAX_ENTRIES` entries ("auto").
    """

    left: NDArray[np.intp]
    feature: NDArray[np.intp]
    threshold: NDArray[np.float64]
    value: NDArray[np.float64]
    roots: NDArray[np.intp]
    depth: int
    average: bool
    estimators: tuple[Any, ...]
    tree_values: tuple[NDArray[np.float64], ...]
    n_features: int
    route: str = "auto"

    @classmethod
    def build(cls, estimator: Any, *, route: str = "auto") -> CompiledForest:
        """Lay out a fitted tree or forest classifier (see :func:`compilable`).

        ``route`` picks how large blocks find their leaves (see the class); the result is the
        same.
        """
        if route not in _ROUTES:
            raise ValueError(f"route must be one of {_ROUTES}, got {route!r}")
        if not compilable(estimator):
            raise TypeError(
                "estimator must be a fitted single-output RandomForestClassifier, "
                "ExtraTreesClassifier, DecisionTreeClassifier or ExtraTreeClassifier, got "
                f"{type(estimator).__name__}"
            )
        average = type(estimator) in _FORESTS
        trees = tuple(estimator.estimators_) if average else (estimator,)
        n_classes = int(estimator.n_classes_)
        lefts, features, thresholds, values, roots = [], [], [], [], []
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
            start += tree.node_count
        return cls(
            left=np.concatenate(lefts).astype(np.intp),
            feature=np.concatenate(features).astype(np.intp),
            threshold=np.concatenate(thresholds).astype(np.float64),
            value=np.ascontiguousarray(np.concatenate(values), dtype=np.float64),
            roots=np.asarray(roots, dtype=np.intp),
            depth=max(int(est.tree_.max_depth) for est in trees),
            average=average,
            estimators=trees,
            tree_values=tuple(
                np.ascontiguousarray(est.tree_.value[:, 0, :n_classes], dtype=np.float64)
                for est in trees
            ),
            n_features=int(estimator.n_features_in_),
            route=route,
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

    @cached_property
    def grid(self) -> TreeGrid | None:
        """The trees' cell tables, built on first use; ``None`` on the route by ``apply``."""
        if self.route == "apply":
            return None
        limit = None if self.route == "grid" else MAX_ENTRIES
        return TreeGrid.build(
            tuple(est.tree_ for est in self.estimators), self.n_features, max_entries=limit
        )

    def predict_proba(
        self, X: NDArray[np.float64], *, n_threads: int = 1, block_rows: int = BLOCK_ROWS
    ) -> NDArray[np.float64]:
        """Class probabilities of states of shape (n_samples, n_features), as scikit-learn's.

        A batch of more than ``block_rows`` states is classified a block of rows at a time, by
        up to ``n_threads`` threads; each state's probabilities do not depend on either.
        """
        X = np.asarray(X)
        n = X.shape[0]
        if n * self.n_trees <= _WALK_MAX_PAIRS:
            return self._small_or_block(X)
        proba = np.empty((n, self.value.shape[1]))

        def rows(start: int, stop: int) -> None:
            proba[start:stop] = self._small_or_block(X[start:stop])

        _by_blocks(n, rows, n_threads, block_rows)
        return proba

    def classify(
        self, X: NDArray[np.float64], *, n_threads: int = 1, block_rows: int = BLOCK_ROWS
    ) -> tuple[NDArray[np.intp], NDArray[np.float64]]:
        """Each state's most probable class (its column) and that class's probability.

        The same as the arg-max of :meth:`predict_proba` and its value, without forming the
        probabilities of the whole batch: the working memory is a few blocks of rows.
        """
        X = np.asarray(X)
        n = X.shape[0]
        pred = np.empty(n, dtype=np.intp)
        conf = np.empty(n)

        def rows(start: int, stop: int) -> None:
            proba = self._small_or_block(X[start:stop])
            best = proba.argmax(axis=1)
            pred[start:stop] = best
            conf[start:stop] = np.take_along_axis(proba, best[:, None], axis=1)[:, 0]

        _by_blocks(n, rows, n_threads, block_rows)
        return pred, conf

    def _small_or_block(self, X: NDArray[np.float64]) -> NDArray[np.float64]:
        """Probabilities of one block of rows: walked in numpy while it is a few (state, tree)
        pairs, else by :meth:`_block_proba`."""
        if X.shape[0] * self.n_trees <= _WALK_MAX_PAIRS:
            return self._mean(self.value[self._walk_block(_as_float32(X))])
        return self._block_proba(X)

    def _block_proba(self, X: NDArray[np.float64]) -> NDArray[np.float64]:
        """Probabilities of one block of rows, tree by tree, summed in ``estimators_`` order."""
        X32 = _as_float32(X)
        grid = self.grid
        leaves: Iterator[NDArray[np.intp]]
        if grid is None:
            leaves = (est.tree_.apply(X32) for est in self.estimators)
        else:
            leaves = _grid_leaves(grid, X32)
        proba = np.zeros((X32.shape[0], self.value.shape[1]))
        part = np.empty_like(proba)
        for values, leaf in zip(self.tree_values, leaves, strict=True):
            np.take(values, leaf, axis=0, out=part)
            proba += part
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


def _by_blocks(n: int, rows: Callable[[int, int], None], n_threads: int, block_rows: int) -> None:
    """Call ``rows(start, stop)`` on each block of ``block_rows`` rows, in up to ``n_threads``
    threads; an error in one is raised here."""
    if block_rows < 1 or n_threads < 1:
        raise ValueError(f"block_rows and n_threads must be >= 1, got {block_rows}, {n_threads}")
    spans = [(s, min(s + block_rows, n)) for s in range(0, n, block_rows)]
    if n_threads == 1 or len(spans) <= 1:
        for start, stop in spans:
            rows(start, stop)
        return
    with ThreadPoolExecutor(max_workers=min(n_threads, len(spans))) as pool:
        for done in [pool.submit(rows, start, stop) for start, stop in spans]:
            done.result()


def _grid_leaves(grid: TreeGrid, X32: NDArray[np.float32]) -> Iterator[NDArray[np.intp]]:
    """Each tree's leaf of every row of ``X32``, tree after tree, by its cell table."""
    bins = grid.bins(np.ascontiguousarray(X32.T, dtype=np.float64))
    cell = np.empty(X32.shape[0], dtype=np.intp)
    part = np.empty_like(cell)
    leaf = np.empty_like(cell)
    for tree in grid.trees:
        if not tree.features:
            leaf.fill(tree.leaves[0])
            yield leaf
            continue
        np.take(tree.strides[0], bins[tree.features[0]], out=cell)
        for j, stride in zip(tree.features[1:], tree.strides[1:], strict=True):
            np.take(stride, bins[j], out=part)
            cell += part
        np.take(tree.leaves, cell, out=leaf)
        yield leaf


def _as_float32(X: NDArray[np.float64]) -> NDArray[np.float32]:
    """``X`` cast to float32, as the trees compare it; refuses NaN and values beyond float32."""
    X32 = np.asarray(X, dtype=np.float32)
    if not np.isfinite(X32).all():
        raise ValueError(_NOT_FINITE)
    return X32
