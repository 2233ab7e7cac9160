"""Each tree of a forest on few features as a table of the cells its thresholds cut.

A tree's splits on feature ``j`` use a few distinct thresholds ``u_0 < u_1 < ...``; a state's
*bin* on that feature is the number of them below its value, and the bins on every feature
name one cell of the tree's grid, which lies inside one leaf. :class:`TreeGrid` holds, for each
tree, the leaf of every cell, and finds a block of states' leaves with a few array lookups in
place of a walk down the tree:

- once per block, each state's bin among the thresholds of *all* the trees on each feature
  (``searchsorted``; the forest's bins refine every tree's);
- per tree, a lookup from that global bin to the tree's own bin, already multiplied by the
  cell table's stride, summed over the features the tree splits on, then the cell's leaf.

The comparison is the trees': a state goes right at a node when ``float32(x) > threshold``,
which is ``x``'s bin above the threshold's. Each cell's leaf is found by the tree's own
``apply`` on one float32 state inside the cell, so the leaves are scikit-learn's. A cell no
float32 value falls into is never looked up.

A grid has the product of the trees' bins per feature as cells, so it fits forests on few
features only; :meth:`TreeGrid.build` returns ``None`` beyond a fixed budget of entries.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

__all__ = ["TreeGrid"]

#: At most this many table entries (cells and bin lookups, 8 bytes each: 32 MiB) in a grid.
MAX_ENTRIES = 1 << 22


@dataclass(frozen=True, eq=False)
class _Tree:
    """One tree's grid: the features it splits on, their bin lookups and its cells' leaves."""

    features: tuple[int, ...]
    #: Per feature in ``features``: global bin -> the tree's own bin times the cell stride.
    strides: tuple[NDArray[np.intp], ...]
    #: The leaf (the tree's own node number) of every cell, cells in C order.
    leaves: NDArray[np.intp]


@dataclass(frozen=True, eq=False)
class TreeGrid:
    """The cells of every tree of a forest (see the module).

    Attributes
    ----------
    edges : tuple of ndarray
        Per feature, the sorted distinct thresholds of all the trees' splits on it.
    trees : tuple
        Per tree, its features, bin lookups and cells' leaves.
    """

    edges: tuple[NDArray[np.float64], ...]
    trees: tuple[_Tree, ...]

    @classmethod
    def build(
        cls, trees: tuple[Any, ...], n_features: int, *, max_entries: int | None = MAX_ENTRIES
    ) -> TreeGrid | None:
        """The grid of the fitted ``tree_`` objects ``trees``; ``None`` over ``max_entries``."""
        inner = [t.children_left >= 0 for t in trees]
        own = [
            [np.unique(t.threshold[i & (t.feature == j)]) for j in range(n_features)]
            for t, i in zip(trees, inner, strict=True)
        ]
        edges = tuple(
            np.unique(np.concatenate([u[j] for u in own])) if own else np.empty(0)
            for j in range(n_features)
        )
        entries = sum(
            math.prod(v.size + 1 for v in u)
            + sum(edges[j].size + 1 for j, v in enumerate(u) if v.size)
            for u in own
        )
        if max_entries is not None and entries > max_entries:
            return None
        return cls(
            edges=edges, trees=tuple(_tree(t, u, edges) for t, u in zip(trees, own, strict=True))
        )

    def bins(self, x64: NDArray[np.float64]) -> list[NDArray[np.intp]]:
        """Each state's global bin per feature; ``x64`` of shape (n_features, n_samples)."""
        return [
            np.searchsorted(e, row, side="left") for e, row in zip(self.edges, x64, strict=True)
        ]


def _tree(
    tree: Any, own: list[NDArray[np.float64]], edges: tuple[NDArray[np.float64], ...]
) -> _Tree:
    """One tree's grid from its distinct thresholds per feature ``own``."""
    used = tuple(j for j, u in enumerate(own) if u.size)
    sizes = [own[j].size + 1 for j in used]
    stride = [math.prod(sizes[k + 1 :]) for k in range(len(used))]
    # The tree's bin of each global bin g (states in (edges[g-1], edges[g]]): its thresholds
    # at or below edges[g-1].
    strides = tuple(
        np.concatenate([[0], np.searchsorted(own[j], edges[j], side="right")]).astype(np.intp) * s
        for j, s in zip(used, stride, strict=True)
    )
    if not used:  # a single leaf
        return _Tree(features=(), strides=(), leaves=np.zeros(1, dtype=np.intp))
    n_features = len(own)
    axes = [_inside(own[j]) for j in used]
    mesh = np.zeros((math.prod(sizes), n_features), dtype=np.float32)
    for k, grid in enumerate(np.meshgrid(*axes, indexing="ij")):
        mesh[:, used[k]] = grid.ravel()
    leaves = np.asarray(tree.apply(mesh), dtype=np.intp)
    return _Tree(features=used, strides=strides, leaves=leaves)


def _inside(u: NDArray[np.float64]) -> NDArray[np.float32]:
    """A float32 value in each bin of the sorted thresholds ``u``: bin k is (u[k-1], u[k]].

    The largest float32 at or below ``u[k]``, and for the last bin the smallest above ``u[-1]``.
    A bin with no float32 value gets one outside it; no state can fall there.
    """
    below = u.astype(np.float32)
    below = np.where(below > u, np.nextafter(below, np.float32(-np.inf)), below)
    last = np.float32(u[-1])
    if last <= u[-1]:
        last = np.nextafter(last, np.float32(np.inf))
    return np.append(below, last).astype(np.float32)
