"""Seeded legacy random streams without numpy's cost of making one.

``np.random.RandomState(seed)`` first seeds a new ``MT19937`` from the operating system's
entropy and then reseeds it from ``seed``, and the first step is most of its cost. A retrain
makes about thirty (one per tree of the confirmation's forest and two more per tree for its
bootstrap and splitter, one per mixture fit; measured: docs/performance.md). :func:`seeded`
reseeds one stream kept per thread and slot instead: ``RandomState.seed(seed)`` is the same
state as ``RandomState(seed)``, so every draw is the same.
"""

from __future__ import annotations

import threading
from collections.abc import Hashable

import numpy as np
from sklearn.utils import check_random_state

__all__ = ["random_state", "seeded"]

_LOCAL = threading.local()


def seeded(seed: int, slot: Hashable = 0) -> np.random.RandomState:
    """``np.random.RandomState(seed)``: this thread's stream of ``slot``, reseeded.

    The next call with the same slot in the same thread reseeds the same object, so a caller
    must be done with it by then (each slot serves one use at a time).
    """
    pool: dict[Hashable, np.random.RandomState] | None = getattr(_LOCAL, "pool", None)
    if pool is None:
        pool = _LOCAL.pool = {}
    stream = pool.get(slot)
    if stream is None:
        stream = pool[slot] = np.random.RandomState()
    stream.seed(seed)
    return stream


def random_state(seed: object, slot: Hashable = 0) -> np.random.RandomState:
    """``sklearn.utils.check_random_state(seed)``, by :func:`seeded` for an int seed."""
    if isinstance(seed, int):
        return seeded(seed, slot)
    return check_random_state(seed)
