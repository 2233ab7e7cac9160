"""Helpers of the library tests."""

from __future__ import annotations

import random
from pathlib import Path

from choicelfd.data import TrialLibrary


def flip_bits(path: Path, data: bytes, n: int = 400, seed: int = 0) -> dict[str, int]:
    """Write ``data`` with one bit flipped to ``path``, ``n`` times, and load it each time.

    Return how many flips loaded the same library as ``data`` and how many were refused; a flip
    that loads different data fails at once.
    """
    path.write_bytes(data)
    good = TrialLibrary.load(path)
    rng = random.Random(seed)
    outcomes = {"same": 0, "refused": 0}
    for _ in range(n):
        bit = rng.randrange(len(data) * 8)
        flipped = bytearray(data)
        flipped[bit // 8] ^= 1 << (bit % 8)
        path.write_bytes(bytes(flipped))
        try:
            lib = TrialLibrary.load(path)
        except ValueError:
            outcomes["refused"] += 1
            continue
        assert lib == good, f"bit {bit} loaded different data silently"
        outcomes["same"] += 1
    return outcomes
