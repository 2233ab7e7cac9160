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


def _entry_bytes(value: Any) -> int:
    """The bytes of a cached value's arrays (a candidate mixture's), and a fixed overhead."""
    arrays = vars(value).values() if hasattr(value, "__dict__") else ()
    return _ENTRY_OVERHEAD + sum(a.nbytes for a in arrays if isinstance(a, np.ndarray))


#: The bytes an entry is counted beyond its arrays (its key and the objects around them).
_ENTRY_OVERHEAD = 512
#: The default bound of the bytes kept.
_MAX_BYTES = 64 * 2**20


class FitCache:
    """A bounded least-recently-used map from fit keys to fitted candidates.

    Parameters
    ----------
    max_entries : int, default=16384
        Entries kept; the least recently used is dropped beyond it.
    max_bytes : int, default=64 MiB
        Bytes kept, counting each entry's arrays (one candidate mixture: its weights, means and
        covariances) and a fixed overhead; the least recently used entries are dropped beyond
        it. A label's candidates take ``k d^2`` floats each, so the bound holds tens of
        thousands of entries on few features and about two thousand at 32 features. The held-out
        folds of the calibrated thresholds and the warm starts' checkpoints each multiply the
        entries a retrain reads; a cache smaller than that refits what it just dropped.

    Attributes
    ----------
    hits, misses : int
        Lookups answered from the cache and lookups that had to fit.

    Notes
    -----
    The cache pickles (and deep-copies) as an empty cache: its contents are only a speed-up, and a
    policy sent to a worker process should not carry them along.
    """

    def __init__(self, max_entries: int = 16384, max_bytes: int = _MAX_BYTES) -> None:
        if max_entries < 1:
            raise ValueError(f"max_entries must be at least 1; got {max_entries!r}")
        if max_bytes < 1:
            raise ValueError(f"max_bytes must be at least 1; got {max_bytes!r}")
        self.max_entries = int(max_entries)
        self.max_bytes = int(max_bytes)
        self._entries: OrderedDict[Hashable, tuple[Any, int]] = OrderedDict()
        self._bytes = 0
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
            value, _ = self._entries[key]
        except KeyError:
            self.misses += 1
            return False, None
        self._entries.move_to_end(key)
        self.hits += 1
        return True, value

    def put(self, key: Hashable, value: Any) -> None:
        """Store ``value`` under ``key``, dropping the least recently used entries when full."""
        old = self._entries.pop(key, None)
        if old is not None:
            self._bytes -= old[1]
        size = _entry_bytes(value)
        self._entries[key] = (value, size)
        self._bytes += size
        while len(self._entries) > 1 and (
            len(self._entries) > self.max_entries or self._bytes > self.max_bytes
        ):
            self._bytes -= self._entries.popitem(last=False)[1][1]

    @property
    def nbytes(self) -> int:
        """The bytes the entries are counted at (see ``max_bytes``)."""
        return self._bytes

    def clear(self) -> None:
        """Drop every entry and reset the counters."""
        self._entries.clear()
        self._bytes = 0
        self.hits = self.misses = 0

    def __getstate__(self) -> dict[str, Any]:
        return {"max_entries": self.max_entries, "max_bytes": self.max_bytes}

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__init__(state["max_entries"], state.get("max_bytes", _MAX_BYTES))  # type: ignore[misc]

    def __repr__(self) -> str:
        return (
            f"FitCache({len(self)}/{self.max_entries} entries, hits={self.hits}, "
            f"misses={self.misses})"
        )
