"""A cache of per-label mixture fits, so a retrain refits only the labels whose points changed.

Confidence-Based Autonomy retrains after every demonstration (paper, section IV), and with option
classes it fits the classifier twice per retrain (Algorithm 1). A new demonstration changes the
points of one action label; the labels it did not touch, and in the relabelled fit every class
Algorithm 1 formed the same way as last time, have exactly the points they had before. A mixture
fit is a pure function of its points, its settings and its seed (:func:`fit_label_mixture`), so it
can be looked up instead of recomputed.

What is cached is each candidate with two or more components (the EM fits, which are the cost);
the one-component candidate depends on the prior covariance, which every new point moves, and is
recomputed in closed form at every fit. Keys are a BLAKE2b digest of the points' bytes (order
included), their shape, the number of components and every setting of the fit; the result is the
same object the fit would return, so a cache hit changes nothing but the time (how many fits a
retrain saves: docs, Performance).
"""

from __future__ import annotations

import hashlib
from collections import OrderedDict
from collections.abc import Hashable
from typing import Any

import numpy as np
from numpy.typing import NDArray

__all__ = ["FitCache", "points_key"]


def points_key(X: NDArray[np.float64]) -> tuple[bytes, tuple[int, ...]]:
    """A key for the exact contents of ``X``: a 16-byte BLAKE2b digest of its bytes, its shape."""
    data = np.ascontiguousarray(X)
    return hashlib.blake2b(data.tobytes(), digest_size=16).digest(), data.shape


class FitCache:
    """A bounded least-recently-used map from fit keys to fitted candidates.

    Parameters
    ----------
    max_entries : int, default=1024
        Entries kept; the least recently used is dropped beyond it. An entry is a few small
        arrays (one candidate mixture), so the default holds well under a megabyte.

    Attributes
    ----------
    hits, misses : int
        Lookups answered from the cache and lookups that had to fit.

    Notes
    -----
    The cache pickles (and deep-copies) as an empty cache: its contents are only a speed-up, and a
    policy sent to a worker process should not carry them along.
    """

    def __init__(self, max_entries: int = 1024) -> None:
        if max_entries < 1:
            raise ValueError(f"max_entries must be at least 1; got {max_entries!r}")
        self.max_entries = int(max_entries)
        self._entries: OrderedDict[Hashable, Any] = OrderedDict()
        self.hits = 0
        self.misses = 0
        #: The neighbourhoods of the last fit's demonstrations (one slot, not an LRU entry:
        #: a retrain after one more demonstration updates them; see
        #: :func:`choicelfd.separability.neighbour_geometry`).
        self.geometry: Any = None
        #: The nearest-neighbour table of the last fit's demonstrations (one slot, updated the
        #: same way; see :func:`choicelfd.accel.table.nearest_neighbours`).
        self.neighbours: Any = None
        #: Whether the last fit read the option finder's out-of-bag votes, and the votes a
        #: finder's ``prepare`` started for this fit (see
        #: :meth:`choicelfd.options.InseparableOptions.prepare`).
        self.read_votes = False
        self.pending_votes: Any = None
        #: The last fit's region splits (a :class:`~choicelfd.separability.SplitMemo`).
        self.split_memo: Any = None

    def __len__(self) -> int:
        return len(self._entries)

    def get(self, key: Hashable) -> tuple[bool, Any]:
        """``(True, value)`` for a cached key (marking it recently used), else ``(False, None)``."""
        try:
            value = self._entries[key]
        except KeyError:
            self.misses += 1
            return False, None
        self._entries.move_to_end(key)
        self.hits += 1
        return True, value

    def put(self, key: Hashable, value: Any) -> None:
        """Store ``value`` under ``key``, dropping the least recently used entry when full."""
        self._entries[key] = value
        self._entries.move_to_end(key)
        while len(self._entries) > self.max_entries:
            self._entries.popitem(last=False)

    def clear(self) -> None:
        """Drop every entry and reset the counters."""
        self._entries.clear()
        self.hits = self.misses = 0

    def __getstate__(self) -> dict[str, Any]:
        return {"max_entries": self.max_entries}

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__init__(state["max_entries"])  # type: ignore[misc]

    def __repr__(self) -> str:
        return (
            f"FitCache({len(self)}/{self.max_entries} entries, hits={self.hits}, "
            f"misses={self.misses})"
        )
