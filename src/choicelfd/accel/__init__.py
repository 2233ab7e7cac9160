"""The acceleration wing: the fast kernels the policy calls, each beside what it replaces.

Nothing here is the paper's algorithm; each part computes what a straightforward version
computes, faster, and imports nothing of the package outside this wing. The straightforward
twin of each is in the tests (``tests/twins.py``), which compare the two.

- :mod:`~choicelfd.accel.neighbours`: one nearest-neighbour index
  (:class:`~choicelfd.accel.neighbours.NearestIndex`), its route (brute force, KD-tree, cube
  index of :mod:`~choicelfd.accel.cubes`) chosen by a fixed rule on the data's shape;
- :mod:`~choicelfd.accel.table`: the demonstrations' nearest-neighbour table, updated from one
  retrain to the next;
- :mod:`~choicelfd.accel.allpoints`: every point against every other by blocks of a matrix
  product (the table's brute-force route);
- :mod:`~choicelfd.accel.em`: a vectorised EM for full-covariance Gaussian mixtures, as
  scikit-learn's ``GaussianMixture`` fits them;
- :mod:`~choicelfd.accel.components`: a fitted mixture classifier's components laid out to
  classify in a few matrix products;
- :mod:`~choicelfd.accel.forest`: a fitted tree or forest's nodes in flat arrays, for one state,
  and large batches by blocks of rows over threads;
- :mod:`~choicelfd.accel.tree_grid`: each tree of a forest on few features as a table of cells;
- :mod:`~choicelfd.accel.cache`: a cache of per-label mixture fits and of what a retrain reuses;
- :mod:`~choicelfd.accel.columns`: per-feature reductions of the states.

What each saves, measured, is in the docs (Performance).
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

#: Each public name and the module it comes from (imported on first use, as the package's).
_EXPORTS: dict[str, str] = {
    "CompiledForest": "choicelfd.accel.forest",
    "ComponentTable": "choicelfd.accel.components",
    "FitCache": "choicelfd.accel.cache",
    "NearestIndex": "choicelfd.accel.neighbours",
    "NearestQuery": "choicelfd.accel.neighbours",
}

__all__ = ["CompiledForest", "ComponentTable", "FitCache", "NearestIndex", "NearestQuery"]

if TYPE_CHECKING:
    from choicelfd.accel.cache import FitCache
    from choicelfd.accel.components import ComponentTable
    from choicelfd.accel.forest import CompiledForest
    from choicelfd.accel.neighbours import NearestIndex, NearestQuery


def __getattr__(name: str) -> Any:
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'choicelfd.accel' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted({*globals(), *_EXPORTS})
